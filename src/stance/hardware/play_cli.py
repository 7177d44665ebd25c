"""``stance robot play`` and ``stance robot goto``: the commands that move the robot.

Order, before the first byte that moves a servo: the robot file, every option
(rate, speed scale, ramp speed, stop policy, port settings), the trajectory or
pose file (format, limits, speeds), the budgets (rows = duration x rate), the
log (it can be created), the port (it exists), the health check, then the
planned rows and their ticks against the servos' own limits.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from stance.hardware import budget as bb
from stance.hardware import options as o
from stance.hardware import servo_settings, session
from stance.hardware.bus import port_info
from stance.hardware.dry_run import check_budget, estimated_rate
from stance.hardware.player import PlayOptions, PlayReport, play
from stance.hardware.schedule import check_trajectory, plan
from stance.hardware.servo_map import ServoMap
from stance.hardware.stop import parse_on_stop
from stance.hardware.telemetry import PlayLog, check_log_paths
from stance.hardware.trajectory_file import JointTrajectory, load_joint_trajectory


def _estimated_rate(args: argparse.Namespace, smap: ServoMap, traj: JointTrajectory) -> float:
    """The rate the play will have, before the port is opened (factory return delay)."""
    if args.rate is not None:
        return float(args.rate)
    latency = bb.ASSUMED_LATENCY
    if args.port is not None:
        info = port_info(args.port)
        latency = info.latency if info.latency is not None else bb.ASSUMED_LATENCY
    return estimated_rate(smap, latency)


def _motion_options(args: argparse.Namespace, smap: ServoMap, ramp_flag: str) -> PlayOptions:
    force = bool(getattr(args, "force", False))
    ramp = getattr(args, ramp_flag[2:].replace("-", "_"))  # --ramp-speed (play), --speed (goto)
    return PlayOptions(
        rate=o.check_rate(getattr(args, "rate", None), smap),
        speed_scale=o.check_speed_scale(getattr(args, "speed_scale", 1.0)),
        ramp_speed=o.check_ramp_speed(ramp, smap, force, ramp_flag),
        max_late=o.check_max_late_ms(args.max_late_ms) / 1000.0,
        dry_run=bool(getattr(args, "dry_run", False)),
        start_distance=None if force else PlayOptions().start_distance,
        on_stop=parse_on_stop(args.on_stop),
    )


def play_command(args: argparse.Namespace) -> int:
    desc, smap = session.robot(args)
    session.check_bus_options(args)
    opt = _motion_options(args, smap, "--ramp-speed")
    traj = load_joint_trajectory(args.trajectory, smap.joint_names)
    check_trajectory(traj, smap, opt.speed_scale)
    rate = _estimated_rate(args, smap, traj)
    check_budget(traj, opt.speed_scale, rate, args.rate is not None)
    print(
        f"{traj.source}: {len(traj.t)} rows over {traj.duration:.3f} s (file rate "
        f"{traj.rate:.1f} Hz); within limits and loaded speeds at x{opt.speed_scale:g}"
    )
    if args.port is None:
        if not opt.dry_run:
            raise o.OptionError("play: --port PORT is required (or --dry-run to check the file)")
        check_log_paths(args.log, args.overwrite, (args.trajectory,))
        sched = plan(traj, smap, rate, opt.speed_scale)
        how = "--rate" if args.rate is not None else "estimated for a USB adapter at 1 ms latency"
        slower = bb.simulated_rate_warning(traj.source, traj.simulated_rate_hz, rate)
        if slower:
            print(slower, file=sys.stderr)
        print(f"plan: {len(sched.t)} rows at {rate:g} Hz ({sched.t[-1]:.3f} s; {how})")
        return 0
    return _run(args, smap, desc.servo_safety, traj, opt)


def _run(args, smap, safety, traj, opt) -> int:  # type: ignore[no-untyped-def]
    if opt.dry_run:
        check_log_paths(args.log, args.overwrite, (args.trajectory,))
        log = None
    else:
        log = PlayLog(args.log, smap, args.overwrite, (args.trajectory,))
    try:
        bus = session.open_bus(args, smap)
    except BaseException:
        if log is not None:
            log.discard()
        raise
    reported(lambda: play(bus, smap, safety, traj, opt, log), bus, opt, log)
    return 0


def reported(
    run: Callable[[], PlayReport],
    bus: Any,
    opt: PlayOptions,
    log: PlayLog | None,
    more: Callable[[PlayReport | None], None] | None = None,
) -> PlayReport:
    """``run()``'s report, printed (``more(report)`` after play's lines); on any stop or
    fault what the stop policy did and where the log is, then the exception; the bus closed
    either way."""
    try:
        report = run()
    except BaseException as exc:
        _print_stop(getattr(exc, "play_report", None))
        if more is not None:
            more(getattr(exc, "play_report", None))
        if log is not None:
            print(f"log: {log.path} (+ {log.summary_path.name})")
        raise
    finally:
        bus.close()
    _print_report(report, opt, log)
    if more is not None:
        more(report)
    return report


def _print_stop(report: PlayReport | None) -> None:
    """What the stop policy did (stdout; the error line itself goes to stderr)."""
    if report is None or report.stop is None:
        return
    st = report.stop
    done = f"{st['rows']} stop row(s)"
    off = st.get("torque_off")
    if isinstance(off, list) and off:
        done += f", torque off at once on ID {', '.join(str(i) for i in off)}"
    done += ", torque off" if st.get("relaxed") else ", holding"
    print(f"stopped after {report.rows} rows: {st['policy']}: {done}. {st.get('note', '')}".strip())


def _print_report(report: PlayReport, opt: PlayOptions, log: PlayLog | None) -> None:
    for w in report.warnings:
        print(w, file=sys.stderr)
    print(f"rate: {report.rate:g} Hz ({report.rate_source})")
    print(report.watch)
    if report.servo_settings:
        done = "would write" if opt.dry_run else "written"
        print(f"servo settings of the file ({done}, all servos): "
              f"{servo_settings.describe(report.servo_settings)}")  # fmt: skip
    if opt.dry_run:
        print(f"dry run: every servo healthy; ramp {report.ramp_rows} rows; nothing sent")
        return
    lm, cm = report.late_ms, report.cycle_ms
    print(
        f"played {report.rows} rows: achieved {report.achieved_rate:.2f} Hz "
        f"(asked {report.rate:g}); lateness p50 {lm.get('p50', 0):.2f} ms, "
        f"p99 {lm.get('p99', 0):.2f} ms, max {lm.get('max', 0):.2f} ms; "
        f"bus {cm.get('p50', 0):.2f} ms a cycle (p50)"
    )
    if report.retried_reads:
        print(f"retried {len(report.retried_reads)} read(s): {report.retried_reads[0]}")
    print(
        f"holding the last pose (torque on; final error {report.final_error or 0:.4f} rad; "
        f"Moving Speed {'reset' if report.speed_reset else 'NOT reset'}); release with: "
        "stance robot relax"
    )
    if log is not None:
        print(f"log: {log.path} (+ {log.summary_path.name})")


def goto_command(args: argparse.Namespace) -> int:
    """Move to a named pose at a limited speed, with the same checks and stops as play."""
    from stance.hardware.commands import present_pose
    from stance.hardware.poses import load_poses, pose_vector

    desc, smap = session.robot(args)
    session.check_bus_options(args)
    opt = replace(_motion_options(args, smap, "--speed"), start_distance=None)
    poses = load_poses(args.poses, smap)
    if args.name not in poses:
        raise o.OptionError(
            f"goto {args.name!r}: no such pose in {args.poses} (valid: {', '.join(poses)})"
        )
    log = PlayLog(args.log, smap, args.overwrite, (args.poses,))
    handed_over = False  # play() closes the log from then on
    try:
        bus = session.open_bus(args, smap)
        try:
            q = pose_vector(poses[args.name], present_pose(bus, smap), smap)
            full = np.zeros((1, len(smap.joint_names)))
            full[0, smap.columns] = q
            traj = JointTrajectory(
                f"pose {args.name}", tuple(smap.joint_names), np.zeros(1), full, np.array([0])
            )
            handed_over = True
            try:
                report = play(bus, smap, desc.servo_safety, traj, opt, log)
            except BaseException as exc:
                _print_stop(getattr(exc, "play_report", None))
                raise
        finally:
            bus.close()
    finally:
        if not handed_over:
            log.discard()
    print(
        f"at pose {args.name!r} (ramp {report.ramp_rows} rows at {report.rate:g} Hz, "
        f"<= {opt.ramp_speed:g} rad/s; final error {report.final_error or 0:.4f} rad); "
        f"log: {Path(args.log)}"
    )
    return 0
