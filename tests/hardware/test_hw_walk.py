"""A walk played on the servos (issue 13): the joint_trajectory.csv of ``stance walk`` (the
QP's plan plus the servos' compliance feedforward) passes ``stance robot play --dry-run``
and plays through the emulated bus with no fault, goal for goal inside the limits.

The walk is a slow one (0.02 m strides every 1.2 s, 40 % double support): the goals of the
faster default walk (0.10 m/s) move the knees faster than the player's loaded-speed limit
(70 % of the no-load speed at 9 V, 3.24 rad/s), which it refuses at --speed-scale 1 and
names the scale that fits (README, walking)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stance.cli import main
from stance.hardware.trajectory_file import load_joint_trajectory

pytestmark = pytest.mark.slow(weight=2)  # minutes of simulation: scheduled first (conftest)

SLOW = ["--steps", "4", "--stride", "0.02", "--step-time", "1.2", "--dsp-ratio", "0.4"]


def test_a_walk_passes_the_dry_run_and_plays_through_the_emulator(
    capsys, emulator, tmp_path, desc, smap
) -> None:
    run = tmp_path / "walk"
    args = ["walk", *SLOW, "--engine", "mujoco", "--actuation", "servo", "--control-dt", "0.005"]
    assert main([*args, "--quiet", "--no-figures", "--out", str(run)]) == 0
    capsys.readouterr()
    csv_path = run / "joint_trajectory.csv"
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
    records = emulator.goal_records()
    for j, c in enumerate(smap.channels):
        goals = np.array([r.goal for r in records if r.servo_id == c.id])
        q = smap.to_rad(goals[:, None].repeat(len(smap.ids), 1))[:, j]
        assert np.all(q >= c.lower - 1e-12) and np.all(q <= c.upper + 1e-12), c.joint
        last = smap.goal_ticks(traj.q[-1:, smap.columns])[0, j]
        assert goals[-1] == last, c.joint  # the walk's last row, both feet down
