"""``stance robot emulate --physics``: the command, and the run folder of the physics twin (:mod:`stance.hardware.physics_twin`): ``log.npz`` in
the simulator's RunLog format and ``summary.json``, so that ``stance compare`` and
``stance view`` read it beside a planned run of ``stance walk`` or ``stance simulate``.

The log's rows are every ``log_every`` simulation steps (meta ``dt`` is their spacing).
What the twin has no counterpart for is NaN: the controller's foot errors, sigma_min and
damping, the contact errors (no contact is imposed). Measured instead of planned:

* ``contact_active``: a foot whose sole carries more than :data:`CONTACT_FORCE` of the
  weight; the phases (meta ``phases``) and the support polygon change when that set does,
  so ``zmp_margin`` is the ZMP's margin in the support the robot really has;
* ``torso_ref``: the torso's start (the twin follows no torso plan);
* ``joint_ref`` and ``servo_goal``: the goals the host wrote [rad].

The summary is :func:`stance.run.summary.summarize`'s, plus the walk's headline entries
computed the walk's way (:func:`stance.walk.metrics.fall_time`,
:func:`~stance.walk.metrics.limits_exceeded`): ``fell``, ``fall_time``, ``fall_reason``,
``distance_m`` (the torso's travel in the floor plane until the fall or the end),
``speed_mps`` (that over the time from the first goal written to the fall or the end),
``zmp_min_margin_m_per_phase`` (single, double support by the measured contacts, before
any fall), and ``twin``: the lockstep's measured rate and lag.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from stance.errors import OptionError, Terminated, clear_signals
from stance.hardware.physics_twin import IDLE_WAKE, PhysicsBusModel, Twin, twin_setup
from stance.hardware.servo_map import ServoMap
from stance.hardware.twin_options import check_pushes
from stance.legs import leg_extension_placed
from stance.outputs import atomic_folder, check_output_folder
from stance.report.run_folder import LOG, SUMMARY, load_log, load_summary
from stance.rotations import matrix_to_rpy
from stance.run.events import Event, derive_events
from stance.run.recorder import Recorder
from stance.run.summary import summarize
from stance.runlog import RunLog
from stance.scenario import load_scenario
from stance.walk.metrics import fall_time, limits_exceeded, walk_metrics
from stance.zmp import signed_margin, sole_corners_placed, zmp_from_contacts

CONTACT_FORCE = 0.02  # of the weight: a sole carrying more is on the floor
FELL = "a part other than a sole touches the floor (fell)"
KIND = "emulate"  # the command a twin's run folder is marked with
NAN_KEYS = ("foot_err", "contact_err", "contact_vel", "sigma_min", "damping", "ref_sigma_min")


def twin_log(twin: Twin, shift: float = 0.0) -> RunLog:
    """The twin's rows as a RunLog (see the module docstring), its times ``shift`` [s]
    earlier than the twin's (``--align``: t = 0 at the play's first row)."""
    setup, rows, robot = twin.setup, twin.rows, twin.robot
    n_rows = len(rows["t"])
    spacing = twin.dt * twin.log_every
    s = replace(setup.scenario, dt=spacing, duration=float(rows["t"][-1] - shift))
    rec = Recorder(replace(setup, scenario=s), n_rows)
    A, feet, floor_z = rec.A, setup.feet, s.floor_z
    for key in NAN_KEYS:
        A[key][:] = np.nan
    threshold = CONTACT_FORCE * robot.total_mass * 9.81
    active: tuple[str, ...] = ()
    for k in range(n_rows):
        t, q, W = rows["t"][k] - shift, rows["q"][k], rows["W"][k]
        now = tuple(f for i, f in enumerate(feet) if W[i, 2] > threshold)
        if (now and now != active) or k == 0:
            rec.start_phase(t, now or feet, q)  # none down at t = 0: the start posture's
            for f in now:
                if f not in active and k > 0:
                    rec.touch_down(f, q)
            active = now
        A["t"][k], A["q"][k], A["v"][k], A["tau"][k] = t, q, rows["v"][k], rows["tau"][k]
        A["q_paper"][k] = robot.q_to_paper(q)
        A["wrenches"][k] = W
        pin.framesForwardKinematics(robot.model, robot.data, q)
        pts = np.array([robot.data.oMf[robot.feet[f].contact_frame].translation for f in feet])
        zmp = zmp_from_contacts(pts, W, floor_z)
        A["zmp"][k] = zmp
        A["com"][k] = pin.centerOfMass(robot.model, robot.data, q, False)
        A["zmp_margin"][k] = signed_margin(zmp, rec.polygon, rec.edges) if now else np.nan
        A["torso_pos"][k] = q[:3]
        A["torso_rpy"][k] = matrix_to_rpy(pin.Quaternion(q[3:7]).toRotationMatrix())
        A["torso_ref"][k] = rec.torso_start
        corners = sole_corners_placed(robot, rec.sole_local)
        for i, f in enumerate(feet):
            A["contact_active"][k, i] = f in now
            A["leg_extension"][k, i] = leg_extension_placed(robot, setup.geoms[f])
            A["sole_height"][k, i] = corners[f][:, 2] - floor_z
            d = corners[f][:, :2] - rec.corners_ref[f][:, :2]
            A["sole_slip"][k, i] = np.linalg.norm(d, axis=1).max()
        A["phase"][k] = len(rec.phases) - 1
        A["joint_ref"][k] = A["servo_goal"][k] = rows["goal"][k]
        A["servo_saturated"][k] = rows["sat"][k]
    rec.goals_recorded = True
    rec.finish(n_rows)
    meta: dict[str, Any] = {
        "motion": "played on the physics twin",
        "law": "none: AX-12A servos tracking the goals written on the bus",
        "engine_settings": twin.engine.settings(),
        "servo_max_torque": float(twin.params.max_torque),
        "twin": twin.timing(),
    }
    return rec.log(n_rows, meta)


def _until(log: RunLog, touch: float | None) -> RunLog:
    """The log's rows before a part other than a sole touched the floor at ``touch``."""
    if touch is None:
        return log
    cut = int(np.searchsorted(log["t"], touch + 1e-12))
    return RunLog({key: x[:cut] for key, x in log.arrays.items()}, log.meta)


def walk_entries(
    log: RunLog, twin: Twin, shift: float = 0.0, plan: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The walk's entries of the summary (see the module docstring); with ``plan`` (the
    steps and duration of ``--plan``, their times already at the play's speed) and the log
    aligned to the play, :func:`stance.walk.metrics.walk_metrics` itself on the play's
    rows."""
    touch = None if twin.touch_other is None else twin.touch_other - shift
    failure = FELL if touch is not None else None
    if plan is not None and (touch is None or touch > 0) and log["t"][-1] > 0:
        played = log["t"] >= -1e-9
        rows = RunLog({key: x[played] for key, x in log.arrays.items()}, log.meta)
        return walk_metrics(_until(rows, touch), twin.robot, plan, failure, plan["duration"])
    t = log["t"]
    t_fall, why = fall_time(_until(log, touch), twin.robot, failure)
    t_ok = float(t[-1]) if t_fall is None else t_fall
    end = min(int(np.searchsorted(t, t_ok - 1e-12)), len(t) - 1)
    distance = float(np.linalg.norm(log["torso_pos"][end, :2] - log["torso_pos"][0, :2]))
    start = twin.first_write - shift if twin.first_write is not None else float(t[0])
    speed = distance / (t_ok - start) if t_ok > start else 0.0
    n_active = log["contact_active"].sum(axis=1)
    margins: dict[str, float | None] = {}
    for kind, mask in (("single", n_active == 1), ("double", n_active >= 2)):
        m = mask & (t <= t_ok) & np.isfinite(log["zmp_margin"])
        margins[kind] = float(log["zmp_margin"][m].min()) if m.any() else None
    exceeded = limits_exceeded(log, twin.robot, t_ok)
    return {
        "fell": t_fall is not None,
        "fall_time": t_fall,
        "fall_reason": why,
        "distance_m": distance,
        "speed_mps": speed,
        "zmp_min_margin_m_per_phase": margins,
        "within_limits": not exceeded,
        "limits_exceeded": exceeded,
    }


def twin_run(
    twin: Twin, ended_by: str, wall: float, align: dict[str, Any] | None = None
) -> tuple[RunLog, dict[str, Any]]:
    """The log and summary.json of the twin's run; ``align``: :func:`alignment`'s."""
    align = align or {}
    shift = float(align.get("time_shift_s", 0.0))
    log = twin_log(twin, shift)
    walk = walk_entries(log, twin, shift, align.get("plan"))
    ending = None
    if walk["fell"]:
        ending = Event(walk["fall_time"], "fall", f"t = {walk['fall_time']:.4f} s: {FELL}")
    events = derive_events(log, ending)
    s = replace(twin.setup.scenario, dt=float(log.meta["dt"]), duration=float(log["t"][-1]))
    extra = {
        "ended_by": ended_by,
        "initial_posture": twin.setup.posture,
        "settle": twin.settle,
        "twin": twin.timing(),
        "mujoco": twin.engine.settings(),
        "align": {k: v for k, v in align.items() if k != "plan"},
        **walk,
    }
    failure = walk["fall_reason"] if walk["fell"] else twin.failure
    stats = summarize(log, s, events, failure is None, failure, wall, "physics twin",
                      twin.setup.projection, extra)  # fmt: skip
    summary = stats.to_dict()
    summary["law"] = log.meta["law"]  # not the scenario's: no law runs
    return log, summary


def start_of_run(run_dir: str, joint_names: Sequence[str]) -> tuple[np.ndarray, tuple]:
    """``--start-pose RUN_DIR``: the joints (n,) and the base's x, y of a planned run's
    first row (its posture, not its servo goals, which carry the compliance feedforward)."""
    log = load_log(Path(run_dir) / LOG)
    names = tuple(log.meta.get("joint_names") or ())
    if names != tuple(joint_names):
        raise OptionError(f"--start-pose {run_dir}: its joints {list(names)[:3]}... are not "
                          "this robot file's; valid: a run of the same robot")  # fmt: skip
    q = log["q"][0]
    return q[7:].copy(), (float(q[0]), float(q[1]))


def load_plan(run_dir: str) -> dict[str, Any]:
    """``--plan``: the steps and duration of a walk's run folder (``stance walk``)."""
    summary = load_summary(Path(run_dir) / SUMMARY)
    steps = (summary.get("plan") or {}).get("steps")
    keys = ("foot", "land", "t_lift", "t_land")
    if not (isinstance(steps, list) and steps and all(
        isinstance(st, dict) and all(k in st for k in keys) for st in steps
    )) or not isinstance(summary.get("duration"), int | float):  # fmt: skip
        raise OptionError(f"--plan {run_dir}: not a walk's run folder (its {SUMMARY} has no "
                          "plan.steps); valid: a folder written by stance walk")  # fmt: skip
    return {"steps": steps, "duration": float(summary["duration"])}


def alignment(play_log: str | None, twin: Twin, plan: dict[str, Any] | None) -> dict[str, Any]:
    """``--align PLAY.json`` (the player's log summary, written when the play ended): the
    shift that puts t = 0 at its first row (its ``t0`` and the twin's start are both
    ``time.monotonic()`` of this machine), and the plan's times at its ``speed_scale``."""
    if play_log is None:
        return {}
    try:
        play = json.loads(Path(play_log).read_text())
        t0, scale = float(play["t0"]), float(play.get("speed_scale", 1.0))
        if not (math.isfinite(t0) and t0 > 0 and scale > 0):
            raise ValueError(f"t0 {t0}, speed_scale {scale}")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        return {"note": f"--align {play_log}: not read ({exc}); times from the twin's start"}
    out: dict[str, Any] = {"play_log": str(play_log), "time_shift_s": t0 - twin.t0}
    if plan is not None:
        steps = [{**st, "t_lift": st["t_lift"] / scale, "t_land": st["t_land"] / scale}
                 for st in plan["steps"]]  # fmt: skip
        out["plan"] = {"steps": steps, "duration": plan["duration"] / scale}
        out["speed_scale"] = scale
    return out


def write_twin_run(
    twin: Twin,
    out: str | Path,
    ended_by: str,
    wall0: float,
    align: dict[str, Any] | None = None,
    overwrite: bool = False,
) -> dict[str, Any]:
    """Write ``out``/log.npz and summary.json (atomically, :func:`atomic_folder`); returns
    the summary."""
    log, summary = twin_run(twin, ended_by, time.monotonic() - wall0, align)
    with atomic_folder(out, KIND, overwrite=overwrite) as tmp:
        log.save(tmp / "log.npz")
        with open(tmp / "summary.json", "w") as fh:
            json.dump(summary, fh, indent=2, default=_json_default)
            fh.write("\n")
    return summary


def _json_default(x: Any) -> Any:
    if isinstance(x, np.floating | np.integer | np.bool_):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(type(x))


def describe(summary: dict[str, Any]) -> str:
    """A few lines for the terminal."""
    tw = summary["twin"]
    fell = (
        f"fell at t = {summary['fall_time']:.3f} s ({summary['fall_reason']})"
        if summary["fell"]
        else "did not fall"
    )
    return (
        f"twin: {tw['simulated_s']:.2f} s simulated, {fell}; distance "
        f"{summary['distance_m']:.3f} m, speed {summary['speed_mps']:.3f} m/s\n"
        f"twin: physics at {tw['rate_x_real_time']:.1f} x real time, lag max "
        f"{tw['lag_max_s'] * 1e3:.1f} ms ({tw['catch_ups_lagging']} of {tw['catch_ups']} "
        "catch-ups more than 5 steps behind)"
    )


# ----------------------------------------------------------------------------- the command


def check_twin_arguments(args: argparse.Namespace) -> None:
    """Bad options, one line each (exit 2), before anything starts."""
    if not (math.isfinite(args.linger) and args.linger >= 0):
        raise OptionError(f"--linger {args.linger:g}: valid: a time >= 0 [s]")
    if args.plan is not None and args.align is None:
        raise OptionError("--plan: needs --align PLAY.json (the walk's times count from the "
                          "play's first row)")  # fmt: skip


def run_twin(args: argparse.Namespace, server_module: Any) -> int:
    """Serve the twin's bus until the host leaves (``--linger``), Ctrl-C, SIGTERM or a
    control ``stop``; then write the run folder. ``server_module``:
    :mod:`stance.hardware.emulator_server` (its PtyServer, ControlChannel, parse_fault),
    passed in by it: it imports this module."""
    from stance.hardware.session import servo_description
    from stance.hardware.trajectory_file import load_joint_trajectory

    wall0 = time.monotonic()
    check_twin_arguments(args)
    desc = servo_description(args.robot)
    smap = ServoMap.from_description(desc)
    assert desc.servo_bus is not None
    volts = args.supply_voltage if args.supply_voltage else desc.servo_bus.supply_voltage
    faults = [server_module.parse_fault(s) for s in args.fault]
    pushes = check_pushes(args)
    check_output_folder(args.out, KIND, overwrite=args.overwrite)
    plan = load_plan(args.plan) if args.plan is not None else None
    s = load_scenario(args.scenario)
    if args.robot is not None:
        s = s.with_overrides(robot=args.robot)
    start = None
    xy, what = (0.0, 0.0), ""
    if args.start_pose is not None and Path(args.start_pose).is_dir():  # a planned run
        start, xy = start_of_run(args.start_pose, desc.joint_names)
        what = f"the planned run's start ({args.start_pose})"
    elif args.start_pose is not None:
        start = load_joint_trajectory(args.start_pose, desc.joint_names).q[0]
    setup = twin_setup(s, start, xy, what)
    model = PhysicsBusModel(setup, smap, volts, now=time.monotonic())
    for f in faults:
        try:
            model.inject(f, time.monotonic())
        except KeyError:
            raise OptionError(f"--fault: no servo with ID {f.servo_id} on this robot") from None
    model.refresh()
    assert model.twin is not None
    model.twin.after_goal = [(t, d, np.array(f)) for t, d, f in pushes]
    server = server_module.PtyServer(model, spin=args.spin_ms / 1000.0)
    server.idle = IDLE_WAKE
    control = None
    if args.control:
        control = server_module.ControlChannel(sys.stdin.fileno(), sys.stdout.fileno())
    say = sys.stderr if control is not None else sys.stdout
    if control is not None:
        control.send({"port": server.port})
    print(f"physics twin: {len(model.servos)} emulated {smap.model} servos driving "
          f"{desc.name} in MuJoCo ({setup.posture}) on {server.port}", file=say, flush=True)  # fmt: skip
    if control is None:
        print(f"use: stance robot play FILE --port {server.port}   (Ctrl-C to stop)", flush=True)
    left: list[float] = []  # when the host that wrote closed the port

    def stop() -> bool:
        if control is not None and control.stopped:
            return True
        if args.stay or not model.wrote or server.attached:
            left.clear()
            return False
        now = time.monotonic()
        left[:] = left or [now]
        return now - left[0] >= args.linger

    ended_by = "stop"
    try:
        server.serve(stop, control)
        if not server.stop_requested and not (control is not None and control.stopped):
            ended_by = "the host closed the port"
    except KeyboardInterrupt as exc:
        ended_by = "SIGTERM" if isinstance(exc, Terminated) else "SIGINT"
    finally:
        server.close()
    clear_signals()  # the run folder is written because of the signal
    assert model.twin is not None
    model.catch_up(time.monotonic())  # every command the host sent, simulated
    align = alignment(args.align, model.twin, plan)
    if "note" in align:
        print(f"twin: {align['note']}", file=say, flush=True)
    summary = write_twin_run(model.twin, args.out, ended_by, wall0, align, args.overwrite)
    print(describe(summary), file=say, flush=True)
    print(f"twin: results in {args.out}", file=say, flush=True)
    return 0
