"""``stance robot walk`` (issue 27 item 3): the walk's QP controller live on the bus.

End to end on the physics twin (``stance robot emulate --physics``, the robot simulated in
MuJoCo behind the emulated AX-12A bus, the real SDK in between): a few steps walked and a
push taken without a fall; a servo that stops answering and an overload stop the goals and
leave every servo torque-off, said in one line. Without a bus: the base estimate, the hook
of the step adapter, the gains at the bus's period, the goal guard, bad input.

A shared 2-core machine delays the twin's replies (50 ms read timeouts): the walks run at
``--rate 20`` (the live walk's floor) with ``--max-late-ms 2000``, as the twin's play tests
do; the rate held and the worst cycle are asserted to be reported, not to be fast.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from stance.cli import main
from stance.errors import OptionError
from stance.hardware.emulator_server import EmulatorProcess
from stance.hardware.live import GoalGuard, LiveController, live_gains
from stance.hardware.live_walk import walk_scenario
from stance.hardware.twin_options import parse_push
from stance.run.setup import make_setup

SLACK = ["--rate", "20", "--max-late-ms", "2000"]  # a shared 2-core machine's spikes
STEPS = "3"  # footsteps: 3.9 s of walking


@pytest.fixture(scope="module")
def twin(tmp_path_factory: pytest.TempPathFactory) -> Iterator[EmulatorProcess]:
    out = tmp_path_factory.mktemp("live") / "twin"
    args = ["--physics", "--scenario", "walk", "--stay", "--out", str(out)]
    with EmulatorProcess(extra=args, stop_timeout=60.0) as emu:
        yield emu


@pytest.fixture(scope="module")
def setup():  # type: ignore[no-untyped-def]
    s = walk_scenario(argparse.Namespace(scenario=None, steps=3, robot=None))
    return make_setup(s)


def walk(port: str, log: Path, *more: str) -> int:
    """The twin's byte timing is off in these walks: with it a READ of the twin took 1.8 to
    3.2 ms on this loaded machine (the simulation shares the twin's process), so 18 servos
    did not fit in a cycle at 20 Hz; without it 0.9 to 1.4 ms."""
    return main(["robot", "walk", "--port", port, "--steps", STEPS, "--log", str(log),
                 *SLACK, *more])  # fmt: skip


def run_until(emu: EmulatorProcess) -> None:
    """Until the twin's simulation has caught up with the clock (at most 10 s)."""
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        tw = emu.status()["twin"]
        if time.monotonic() - tw["monotonic_t0"] - tw["simulated_s"] < 0.01:
            return
        time.sleep(0.1)


def push_when(emu: EmulatorProcess, packets: int, force: list[float], duration: float):
    """A thread that pushes the twin's torso once ``packets`` goal packets have come."""

    done = threading.Event()

    def run() -> None:
        while emu.status()["goal_packets"] < packets:
            if done.wait(0.02):
                return
        emu.request("push", force=force, duration=duration)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread, done


STARVED = 3  # cycles skipped: the machine, not the controller, held the walk's clock


def pushed_walk(emu: EmulatorProcess, log: Path) -> tuple[int, dict]:
    """One live walk of the freshly reset twin, pushed 0.05 N s sideways at its 40th goal
    packet over the control channel: (exit code, the walk's summary)."""
    emu.reset(realtime=False)
    run_until(emu)
    pusher, done = push_when(emu, 40, [0.0, 1.0, 0.0], 0.05)
    try:  # a reply may wait 0.2 s (the twin starved of CPU by others' jobs), not a fault
        rc = walk(emu.port, log, "--reply-timeout-ms", "200")
    finally:
        done.set()
        pusher.join(timeout=5)
    summary = json.loads(log.with_suffix(".json").read_text())
    return rc, summary


def test_the_live_walk_walks_on_the_twin_and_takes_a_push(
    capsys, twin: EmulatorProcess, tmp_path: Path
) -> None:
    """Once more, said in the output, when the first walk was starved (more than STARVED
    cycles skipped: the host or the twin did not run for a period or more); the walk that
    counts must complete without a fall whatever its timing."""
    log = tmp_path / "walk.csv"
    rc, summary = pushed_walk(twin, log)
    if summary["live"].get("cycles_skipped", 0) > STARVED:
        print(f"starved: {summary['live']['cycles_skipped']} cycles skipped; once more")
        rc, summary = pushed_walk(twin, log)
    out, err = capsys.readouterr()
    assert rc == 0, err
    status = twin.status()
    assert status["fell"] is None, "the twin fell"  # no part but a sole touched the floor
    (push,) = status["twin"]["pushes"]
    assert push["force"] == [0.0, 1.0, 0.0] and push["duration"] == pytest.approx(0.05)
    assert summary["fault"] is None
    live = summary["live"]
    assert live["rate_hz"] == 20.0 and 0 < live["rate_held_hz"] <= 20.5
    assert live["worst_cycle_ms"] >= live["cycle_ms"]["p50"] > 0
    assert isinstance(live["kept_up"], bool)
    assert live["controller_ms"]["max"] > 0
    assert 0 <= live["qp_fallbacks"] < summary["rows"] / 10  # never 3 in a row: that stops
    assert live["anchor_at_end"] in ("left", "right")
    assert f"held {live['rate_held_hz']:.2f} Hz of 20 Hz" in out
    assert "worst" in out and ("kept up with" in out or "did NOT keep up" in out)
    rows = list(csv.DictReader(log.open()))
    played = [r for r in rows if r["phase"] == "play"]
    cycles = math.floor(live["duration_s"] * 20 + 1e-9) + 1
    assert len(played) == summary["rows"] == cycles - live["cycles_skipped"]
    assert live["kept_up"] is (live["worst_cycle_ms"] <= 50.0 and live["cycles_skipped"] == 0)
    knee = np.array([int(r["present_r_knee"]) for r in played])
    assert np.ptp(knee) > 20  # the knee bent and stretched: it walked (ticks)


def _goals_after(records, servo_id: int, last_packet: int) -> list:
    return [r for r in records if r.servo_id == servo_id and r.packet > last_packet]


FORCE = ["--force", "--ramp-speed", "2"]  # the emulator's servos stand at q = 0: far from
# the walk's crouched start (1.1 rad at the knees); ramped there in about a second


@pytest.mark.parametrize(
    ("kind", "servo_id", "match"),
    [
        ("silent", 13, r"servo ID 13 \(r_knee\) did not answer READ 32\+12 within .*twice"),
        ("overload", 15, r"servo ID 15 \(r_ankle_pitch\) reports overload \(error 0x20\)"),
    ],
)
def test_a_fault_stops_the_goals_and_leaves_every_servo_torque_off(
    capsys, emulator: EmulatorProcess, tmp_path: Path, setup, smap, kind: str, servo_id: int,
    match: str,
) -> None:  # fmt: skip
    """On the kinematic emulator (its replies do not wait for a simulation: the fault's
    detection is timed as play's), a fault 5 cycles into the walk (still standing: on a
    robot without gravity the QP on the measured state fails in its first single support)."""
    log = tmp_path / "walk.csv"
    first = LiveController(setup, 20.0, support=False).start_goals()[list(smap.columns)]
    ramp = math.ceil(1.5 * float(np.abs(first).max()) / 2.0 * 20.0 - 1e-9)  # plan_ramp's
    emulator.inject(kind, servo_id, after_goals=1 + ramp + 5)  # the start goals, the ramp
    rc = walk(emulator.port, log, *FORCE)
    out, err = capsys.readouterr()
    assert rc == 1
    assert len(err.strip().splitlines()) == 1 and re.search(match, err), err
    assert "Traceback" not in err and "stopped after" in out
    summary = json.loads(log.with_suffix(".json").read_text())
    assert summary["fault"]["servo_id"] == servo_id
    assert summary["rows"] > 0  # it stopped in the walk, not before
    stop = summary["stop"]
    assert stop["torque_off"] == [servo_id] and stop["relaxed"] is True
    rows = list(csv.DictReader(log.open()))
    sent = sum(r["phase"] in ("start", "ramp", "play") for r in rows)
    records = emulator.goal_records()
    assert not _goals_after(records, servo_id, sent), "a goal reached the faulted servo"
    for sid in (7, 9, 16) if kind == "silent" else (servo_id, 7, 16):
        assert emulator.table(sid)[24] == 0, sid  # the stated end state: torque off
    assert "torque off" in out


def test_the_plain_emulator_is_too_far_from_the_walks_start(
    capsys, emulator: EmulatorProcess, tmp_path: Path
) -> None:
    """Every servo at its zero tick (q = 0): the crouched start is farther than 0.5 rad;
    refused after the health check, before any goal."""
    rc = main(["robot", "walk", "--port", emulator.port, "--log", str(tmp_path / "w.csv"),
               "--rate", "20"])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 1 and "start pose:" in err and "nothing was moved" in err, err
    assert emulator.status()["goal_packets"] == 0


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--steps", "1"], "walk.steps: got 1"),
        (["shift"], "valid: a walk scenario"),
        (["--on-stop", "never"], "--on-stop 'never'"),
        (["--ramp-speed", "2"], "--ramp-speed 2"),
        (["--rate", "5000"], "--rate 5000"),
    ],
)
def test_bad_input_exits_2_in_one_line(capsys, tmp_path: Path, args, says) -> None:
    rc = main(["robot", "walk", "--port", "/dev/null-nonesuch", "--log",
               str(tmp_path / "w.csv"), *args])  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert says in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "w.csv").exists()


def test_a_missing_port_exits_2(capsys, tmp_path: Path) -> None:
    rc = main(["robot", "walk", "--port", str(tmp_path / "ttyUSB9"), "--log",
               str(tmp_path / "w.csv")])  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "no such device" in err and len(err.splitlines()) == 1


# ----------------------------------------------------------------------------- no bus


class CountingAdapter:
    """A step adapter that changes nothing and remembers what it was given."""

    def __init__(self) -> None:
        self.calls: list[tuple[float, np.ndarray, np.ndarray]] = []

    def on_cycle(self, t: float, q: np.ndarray, v: np.ndarray) -> int:
        self.calls.append((t, q.copy(), v.copy()))
        return 0


def test_the_adapter_gets_the_estimated_state_each_cycle_before_the_qp(setup) -> None:
    adapter = CountingAdapter()
    ctrl = LiveController(setup, 20.0, adapter=adapter, support=False)
    ctrl.start_goals()
    qj, vj = setup.q0[7:].copy(), np.zeros(setup.robot.n_joints)
    for k in range(5):
        ctrl.step(ctrl.time(k), qj, vj)
        qj, vj = ctrl.ref.q[7:].copy(), ctrl.ref.v[6:].copy()
    assert [c[0] for c in adapter.calls] == [ctrl.time(k) for k in range(5)]
    t, q, v = adapter.calls[0]
    assert q.shape == (setup.robot.nq,) and v.shape == (setup.robot.nv,)
    np.testing.assert_allclose(q, setup.q0, atol=1e-9)  # at the start: the planned state
    assert ctrl.adapted == [0] * 5


def test_the_base_estimate_puts_the_anchor_foot_on_its_target(setup) -> None:
    """A posture with the base moved and turned: from its joints and its right foot's
    placement the estimate gives back the base; the base velocity keeps that foot still."""
    ctrl = LiveController(setup, 20.0, support=False)
    robot = setup.robot
    q = setup.q0.copy()
    q[:3] += [0.03, -0.01, 0.002]
    q[3:7] = pin.SE3ToXYZQUAT(pin.SE3(pin.rpy.rpyToMatrix(0.02, -0.03, 0.4), np.zeros(3)))[3:]
    q[7:] += np.random.default_rng(3).normal(0, 0.05, robot.n_joints)
    pin.framesForwardKinematics(robot.model, robot.data, q)
    fid = robot.feet["right"].contact_frame
    target = robot.data.oMf[fid].copy()
    vj = np.random.default_rng(4).normal(0, 0.3, robot.n_joints)
    qe, ve = ctrl.estimator.estimate(q[7:], vj, "right", target)
    np.testing.assert_allclose(pin.difference(robot.model, q, qe), 0, atol=1e-9)
    J = pin.computeFrameJacobian(robot.model, robot.data, qe, fid, pin.ReferenceFrame.LOCAL)
    np.testing.assert_allclose(J @ ve, 0, atol=1e-9)
    np.testing.assert_array_equal(ve[6:], vj)


def test_the_gains_are_held_to_the_period() -> None:
    from stance.control.operational import Gains

    g = Gains(900.0, 60.0, 900.0, 60.0, 0.008, 0.05)
    assert live_gains(g, 0.001) == g  # the walk's own 1 kHz: unchanged
    low = live_gains(g, 0.05)  # 20 Hz: sqrt(kp) = 0.5 / 0.05 = 10, critically damped
    assert (low.kp, low.kd, low.arm_kp, low.arm_kd) == pytest.approx((100, 20, 100, 20))


def test_the_goal_guard_keeps_the_limits_and_the_loaded_speed(smap) -> None:
    m = len(smap.channels)
    guard = GoalGuard(smap, np.zeros(m, dtype=int), np.full(m, 1023), 20.0)
    previous = np.zeros(m)
    wild = np.full(m, 10.0)  # far past every upper limit, and too fast
    out = guard(wild, previous)
    assert (out <= guard.upper).all() and (out >= guard.lower).all()
    assert np.all(np.abs(out - previous) <= smap.velocity_loaded / 20.0 + 1e-12)
    assert guard.clipped == m and guard.held == m


@pytest.mark.parametrize(
    "spec", ["1:2,0:0.05", "x:0,1,0:0.05", "1:0,1,0:0", "-1:0,1,0:0.1", "1:0,nan,0:0.1"]
)
def test_a_bad_push_is_one_line(spec: str) -> None:
    with pytest.raises(OptionError, match=r"--push .*valid: T:FX,FY,FZ:DURATION"):
        parse_push(spec)
    assert parse_push("1.5:0,2,0:0.05") == (1.5, 0.05, (0.0, 2.0, 0.0))
