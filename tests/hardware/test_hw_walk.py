"""A walk played on the servos (issues 13, 25): the joint_trajectory.csv of the shipped
``stance walk`` (the QP's plan plus the servos' compliance feedforward, the compliance it
assumes in its ``# servo_bus:`` line) passes ``stance robot play --dry-run`` at speed 1 and
plays through the emulated bus with no fault, goal for goal inside the limits, the file's
compliance written to every servo.

Four steps of the shipped gait (0.049 m every 0.6 s, 10 mm swing, compliance slope 16): its
goals stay within the player's loaded-speed limit (70 % of the no-load speed at 9 V,
3.24 rad/s; the QP plans the joints within 0.8 of it). The physics twin walks it
(docs/walking.md); this test checks the bus side."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stance.cli import main
from stance.hardware.trajectory_file import load_joint_trajectory

pytestmark = pytest.mark.slow(weight=2)  # minutes of simulation: scheduled first (conftest)

SHIPPED = ["--steps", "4"]


def test_a_walk_passes_the_dry_run_and_plays_through_the_emulator(
    capsys, emulator, tmp_path, desc, smap
) -> None:
    run = tmp_path / "walk"
    args = ["walk", *SHIPPED, "--engine", "mujoco", "--actuation", "servo", "--control-dt", "0.005"]
    assert main([*args, "--quiet", "--no-figures", "--out", str(run)]) == 0
    capsys.readouterr()
    csv_path = run / "joint_trajectory.csv"
    assert csv_path.read_text().startswith(
        "# servo_bus: compliance_margin = 1, compliance_slope = 16"
    )
    assert main(["robot", "play", str(csv_path), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "plan:" in out
    traj = load_joint_trajectory(csv_path, desc.joint_names)
    for c, tick in zip(smap.channels, smap.goal_ticks(traj.q[:1, smap.columns])[0], strict=True):
        emulator.set(c.id, "present_position", int(tick))  # the robot stands at the first row
    log = tmp_path / "play.csv"
    rc = main(["robot", "play", str(csv_path), "--port", emulator.port, "--log", str(log)])
    out, err = capsys.readouterr()
    assert rc == 0, err
    summary = json.loads(log.with_suffix(".json").read_text())
    assert summary["fault"] is None
    assert summary["servo_settings"] == {
        "compliance_margin": 1,
        "compliance_slope": 16,
        "punch": 32,
    }
    assert all(emulator.table(sid)[28:30] == [16, 16] for sid in smap.ids)
    records = emulator.goal_records()
    for j, c in enumerate(smap.channels):
        goals = np.array([r.goal for r in records if r.servo_id == c.id])
        q = smap.to_rad(goals[:, None].repeat(len(smap.ids), 1))[:, j]
        assert np.all(q >= c.lower - 1e-12) and np.all(q <= c.upper + 1e-12), c.joint
        last = smap.goal_ticks(traj.q[-1:, smap.columns])[0, j]
        assert goals[-1] == last, c.joint  # the walk's last row, both feet down
