"""``stance robot walk``: the walk's controller live on the bus (issue 27 item 3).

The play's player (:class:`stance.hardware.player.Player`) with a live loop instead of a
file: every check and stop of ``robot play`` is its own code here. Order, before the
first byte that moves a servo: the robot file, every option, the scenario (a walk), the
log, the port; then, reading only, the health check, the rate (:mod:`stance.hardware.budget`:
every servo read every cycle; a rate at which the reads would rotate is refused, the
controller needs every joint every cycle), the controller made at that rate and its goals
at t = 0 checked (limits, the servos' own angle limits), and the start distance.

Then the play's start (goals = present pose, the walk's servo settings, torque on, a
smoothstep ramp to the walk's first goals at the ramp speed, the settle), and the live
loop: cycle k at ``t0 + k / rate`` (deadlines; a cycle later than ``--max-late-ms`` is a
fault, named as play names it) sends the goals computed from the reads of cycle k - 1
(one SYNC_WRITE of goal + Moving Speed, then the watch reads: the play's
:meth:`~stance.hardware.player.Player.send`), then the controller
(:class:`stance.hardware.live.LiveController`) turns those reads into the next goals,
kept within the servos' limits and loaded speeds (:class:`~stance.hardware.live.GoalGuard`).
After the walk's duration the servos hold the last goals, watched (the play's hold).

A fault (a servo's, a watched bound, a late cycle, the support check, the controller)
or a signal: the play's stop policy. The path it decelerates along is the live goals'
own, continued at the last cycle's speed (clipped into the limits), so the stop rows
slow the joints from where they were going; after a fault the faulted servo is torque-off
at once, the others hold, watched, for 1 s, then torque off on every servo.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass, field, replace

import numpy as np

from stance.errors import HardwareError, OptionError, ScenarioError
from stance.hardware import budget as bb
from stance.hardware import session
from stance.hardware.live import GoalGuard, LiveController
from stance.hardware.player import Player, PlayReport, guarded, wait_until
from stance.hardware.schedule import Schedule, speed_units
from stance.hardware.trajectory_file import JointTrajectory
from stance.hardware.watch import CycleTime, Sample, Watcher, late_cause

MIN_LIVE_RATE = 20.0  # [Hz] the lowest cycle rate the walk was seen to walk at (twin)
TAIL = 2.0  # [s] how far the stop path continues the last cycle's motion (then stands)


@dataclass
class LiveReport(PlayReport):
    """The play's report, and the controller's: ``live`` (rate held, worst cycle, ...)."""

    live: dict[str, object] = field(default_factory=dict)


class LivePlayer(Player):
    """The player whose motion is the live controller's (see the module docstring)."""

    def __init__(self, bus, smap, safety, opt, log, make_controller, servo_bus):  # type: ignore[no-untyped-def]
        super().__init__(bus, smap, safety, opt, log)
        self.report: LiveReport = LiveReport()
        self.make_controller = make_controller  # rate [Hz] -> LiveController
        self.servo_bus = servo_bus
        self.col = np.array(smap.columns)  # robot joint of each servo
        self.ctrl: LiveController | None = None
        self.cycle_s: list[float] = []  # [s] each cycle's whole time (bus and controller)
        self.skipped = 0  # cycles skipped to keep the walk on the clock

    def run(self, traj: JointTrajectory) -> PlayReport:
        """``traj`` is not played: the walk's own first goals are the start (the controller
        is made at the rate the bus sustains)."""
        ramp, first = self.prepare_live(traj)
        if self.opt.dry_run:
            return self.report
        t0 = self.begin(ramp, first, self.servo_bus)
        self.live(t0, first)
        return self.hold(self.last)

    def prepare_live(self, traj: JointTrajectory) -> tuple[Schedule, np.ndarray]:
        """Health, rate, the controller at it, its first goals checked, the ramp to them:
        (ramp, first goals (m,) [rad]). Writes nothing."""
        rate = self.check_bus(0.0)
        assert self.watcher is not None and self.health is not None
        plan, smap = self.watcher.plan, self.smap
        if not plan.full:  # only with --rate: the controller needs every joint every cycle
            every = replace(plan, per_cycle=plan.servos)  # late cycles stop it (--max-late-ms)
            self.watcher = Watcher(self.bus, smap, self.safety, every)
            self.report.watch = every.describe()
            self.report.warnings = [w for w in self.report.warnings if "servos a cycle" not in w]
            self.report.warnings.append(
                f"warning: --rate {rate:g}: reading every servo fills {every.cycle_cost * rate:.0%}"
                f" of the period (the budget keeps {1 - bb.BUS_DUTY:.0%} free for a retried "
                "read or a late wake-up): expect late cycles"
            )
        if rate < MIN_LIVE_RATE:
            error = OptionError if self.opt.rate is not None else HardwareError
            raise error(
                f"{'--rate ' if self.opt.rate is not None else 'bus too slow: '}{rate:g} Hz: "
                f"the live walk needs at least {MIN_LIVE_RATE:g} Hz (at 15 Hz the walk fell on "
                "the physics twin); lower the servos' return delay (stance robot return-delay "
                "--us 0) and the adapter's latency timer, see docs/hardware.md"
            )
        self.ctrl = ctrl = self.make_controller(rate)
        self.report.live = {"law_step": ctrl.law_step, "duration_s": ctrl.duration}
        if ctrl.rate != rate:
            self.report.rate_source += (
                f"; the controller's period {ctrl.dt * 1e3:g} ms, a whole number of the "
                f"walk's {ctrl.setup.scenario.dt * 1e3:g} ms steps: {ctrl.rate:.4g} Hz"
            )
        self.report.rate = rate = ctrl.rate
        first = ctrl.start_goals()[self.col]
        cw, ccw = self.health.angle_limits(smap)
        self.guard = GoalGuard(smap, cw, ccw, rate)
        outside = np.maximum(self.guard.lower - first, first - self.guard.upper)
        if (outside > 1e-9).any():
            j = int(np.argmax(outside))
            raise HardwareError(
                f"start pose: the walk's first goal of {smap.label(smap.channels[j].id)} "
                f"({first[j]:.3f} rad) is outside its limits [{self.guard.lower[j]:.3f}, "
                f"{self.guard.upper[j]:.3f}] rad (joint, servo range and the servo's own angle "
                "limits); nothing was moved"
            )
        full = np.zeros((1, len(smap.joint_names)))
        full[0, smap.columns] = first
        start = JointTrajectory("the walk's start", traj.joint_names, np.zeros(1), full,
                                np.array([0]))  # fmt: skip
        ramp, _ = self.plan_rows(start, rate)  # limits, servo angle limits, start distance
        self.report.servo_settings = self.servo_bus
        return ramp, first

    # ------------------------------------------------------------------ the live loop
    def _row(self, q: np.ndarray, previous: np.ndarray, rate: float) -> Schedule:
        """One row (servo map order): the goal ticks inside the servos' own angle limits and
        the Moving Speed of the step from ``previous``."""
        ticks = self.smap.goal_ticks(q)[None]
        speed = speed_units(np.vstack([previous, q]), self.smap, rate)[1:]
        return Schedule(np.zeros(1), q[None], ticks, speed, rate)

    def _tail(self, previous: np.ndarray, last: np.ndarray, rate: float) -> Schedule:
        """The stop policy's path: the last goals continued at the last cycle's speed for
        TAIL seconds, inside the limits (:func:`stance.hardware.schedule.decelerate` brings
        the joints to rest along it)."""
        n = int(math.ceil(TAIL * rate)) + 1
        q = last + np.arange(n)[:, None] * (last - previous)[None]
        q = np.clip(q, self.guard.lower, self.guard.upper)
        ticks = self.smap.goal_ticks(q)
        speed = speed_units(np.vstack([previous, q]), self.smap, rate)[1:]
        return Schedule(np.arange(n) / rate, q, ticks, speed, rate)

    def _read_joints(self, samples: dict[int, Sample]) -> tuple[np.ndarray, ...]:
        """Angles, speeds [rad, rad/s] and torques [N m] (robot joint order) from a cycle's
        reads; every servo must be in it."""
        ctrl, smap = self.ctrl, self.smap
        assert ctrl is not None
        qj = ctrl.setup.q0[7:].copy()
        vj, tau = np.zeros_like(qj), np.zeros_like(qj)
        chans = smap.channels
        ticks = np.array([samples[c.id].position for c in chans])
        sign = np.array([c.sign for c in chans], dtype=float)
        qj[self.col] = smap.to_rad(ticks)
        speed = np.array([samples[c.id].speed for c in chans])
        vj[self.col] = sign * speed * 1023 * smap.speed_unit
        load = np.array([samples[c.id].load for c in chans])
        stall = ctrl.support.stall if ctrl.support is not None else 0.0
        tau[self.col] = sign * load * stall
        return qj, vj, tau

    def live(self, t0: float, first: np.ndarray) -> None:
        """The cycles of the walk (see the module docstring). The walk's time is the clock's:
        a cycle that starts a period or more after its deadline skips to the cycle the clock
        is in (a feedback controller's reference must not fall behind the robot; play sends
        late rows late instead); a gap of more than ``max_late`` past the period between two
        cycles is a fault, named as play names a late row."""
        ctrl = self.ctrl
        assert ctrl is not None and self.watcher is not None
        rate = self.report.rate
        n = int(math.floor(ctrl.duration * rate + 1e-9)) + 1
        previous = goal = first
        self.cycles = []
        k = 0
        while k < n:
            deadline = t0 + k / rate
            wait_until(deadline)
            self.flag.check()
            start = time.monotonic()
            now_k = min(n - 1, int((start - t0) * rate + 1e-9))
            if now_k > k:  # a period or more late: to the cycle of the clock
                self.skipped += now_k - k
                k, deadline = now_k, t0 + now_k / rate
            late = start - deadline
            gap = start - self.sent[-1] - 1.0 / rate if self.sent else late
            if gap > self.opt.max_late:
                now = [*self.cycles, CycleTime(deadline, start, start)]
                cause = late_cause(now, 1.0 / rate, self.bus.reply_wait, self.smap,
                                   self.flag.continued)  # fmt: skip
                raise HardwareError(
                    f"timing: walk cycle {k} came {gap * 1e3:.0f} ms after its period (> max "
                    f"{self.opt.max_late * 1e3:.0f} ms); stopped: {cause}"
                )
            if late <= 0.5 / rate:
                self.cycles = []
            row = self._row(goal, previous, rate)
            try:
                samples = self.send(row, 0, "play", late, start)
            finally:
                self.current, self.k = self._tail(previous, goal, rate), 0
                w = self.watcher
                self.cycles.append(CycleTime(deadline, start, time.monotonic(), w.retries,
                                             dict(w.timing)))  # fmt: skip
            self.late.append(late)
            self.sent.append(start)
            self.bus_time.append(time.monotonic() - start)
            previous, self.last = goal, goal
            if k + 1 < n:
                qj, vj, tau = self._read_joints(samples)
                nxt = ctrl.step(ctrl.time(k), qj, vj, tau)[self.col]
                goal = self.guard(nxt, goal)
            self.cycle_s.append(time.monotonic() - start)
            k += 1

    def finish(self) -> PlayReport:
        r = super().finish()
        ctrl = self.ctrl
        if ctrl is None or not isinstance(r, LiveReport):
            return r
        comp = [c.compute for c in ctrl.records]
        period = 1.0 / r.rate if r.rate else math.nan
        worst = max(self.cycle_s, default=0.0)
        skipped = self.skipped
        kept = bool(self.cycle_s) and worst <= period and not skipped
        r.live |= {
            "rate_hz": r.rate,
            "rate_held_hz": r.achieved_rate,
            "period_ms": period * 1e3,
            "cycle_ms": _ms(self.cycle_s),
            "worst_cycle_ms": worst * 1e3,
            "controller_ms": _ms(comp),
            "kept_up": kept,
            "cycles_skipped": skipped,
            "qp_fallbacks": int(sum(c.status != 0 for c in ctrl.records)),
            "goals_clipped": self.guard.clipped if hasattr(self, "guard") else 0,
            "goals_speed_held": self.guard.held if hasattr(self, "guard") else 0,
            "anchor_at_end": ctrl.anchor,
            "adapter_cycles": len(ctrl.adapted),
            "support_min_cop_margin_mm": (
                ctrl.support.min_margin * 1e3
                if ctrl.support is not None and math.isfinite(ctrl.support.min_margin)
                else None
            ),
            "support_lowest_swing_sole_mm": (
                ctrl.support.lowest * 1e3
                if ctrl.support is not None and math.isfinite(ctrl.support.lowest)
                else None
            ),
            "imu": "none (no robot file names one): base tilt about a sole edge unobservable",
        }
        return r


def _ms(values: list[float]) -> dict[str, float]:
    if not values:
        return {}
    a = np.array(values) * 1e3
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}  # fmt: skip


def walk_scenario(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    """The walk to run: a walk scenario, its steps, in servo actuation (one line if not)."""
    from stance.scenario import load_scenario
    from stance.walk.plan import gait_of
    from stance.walk_cli import walk_duration

    s = load_scenario(args.scenario or "walk")
    if s.motion != "walk":
        raise ScenarioError(
            f"{s.source}: scenario.motion is {s.motion!r}; valid: a walk scenario "
            '(motion = "walk", e.g. the shipped "walk")'
        )
    if s.law != "qp":
        raise ScenarioError(f"{s.source}: control.law is {s.law!r}; valid: qp (the live "
                            "walk runs the walk's QP law)")  # fmt: skip
    s = s.with_overrides(walk_steps=args.steps, robot=args.robot, actuation="servo")
    return s.with_overrides(duration=walk_duration(gait_of(s)))


def walk_command(args: argparse.Namespace) -> int:
    from stance.hardware.play_cli import _motion_options, reported
    from stance.hardware.telemetry import PlayLog, check_log_paths
    from stance.run.setup import make_setup

    desc, smap = session.robot(args)
    session.check_bus_options(args)
    opt = _motion_options(args, smap, "--ramp-speed")
    s = walk_scenario(args)
    setup = make_setup(s)
    bus_cfg = setup.robot.description.servo_bus
    servo_bus = {"compliance_margin": bus_cfg.compliance_margin,
                 "compliance_slope": bus_cfg.compliance_slope, "punch": bus_cfg.punch}  # fmt: skip
    print(f"{s.source}: a walk of {s.walk_steps} footsteps over {s.duration:.2f} s, the QP "
          "law live on the bus")  # fmt: skip
    if opt.dry_run:
        check_log_paths(args.log, args.overwrite)
        log = None
    else:
        log = PlayLog(args.log, smap, args.overwrite)
    step = "python" if args.python_law else "auto"

    def controller(rate: float) -> LiveController:
        return LiveController(setup, rate, adapter=None, step=step)

    try:
        bus = session.open_bus(args, smap)
    except BaseException:
        if log is not None:
            log.discard()
        raise
    player = LivePlayer(bus, smap, desc.servo_safety, opt, log, controller, servo_bus)
    here = np.zeros((1, len(smap.joint_names)))
    traj = JointTrajectory("the present pose", tuple(smap.joint_names), np.zeros(1), here,
                           np.array([0]))  # fmt: skip
    reported(lambda: guarded(player, traj), bus, opt, log, _print_live)
    return 0


def _print_live(report: PlayReport | None) -> None:
    live = getattr(report, "live", None)
    if not live or not live.get("cycle_ms"):  # no cycle ran (a dry run, a stop before)
        return
    cm, comp = live["cycle_ms"], live["controller_ms"]
    assert isinstance(cm, dict) and isinstance(comp, dict)
    print(
        f"live walk ({live['law_step']} law): held {live['rate_held_hz']:.2f} Hz of "
        f"{live['rate_hz']:g} Hz; cycle p50 {cm.get('p50', 0):.2f} ms, worst "
        f"{live['worst_cycle_ms']:.2f} ms of the {live['period_ms']:.2f} ms period, "
        f"{live['cycles_skipped']} cycle(s) skipped "
        f"(controller p50 {comp.get('p50', 0):.2f} ms, max {comp.get('max', 0):.2f} ms): "
        f"the controller {'kept up with' if live['kept_up'] else 'did NOT keep up with'} "
        "the bus rate"
    )
    print(f"goals clipped into a limit {live['goals_clipped']} times, held to the loaded "
          f"speed {live['goals_speed_held']} times; QP fallbacks {live['qp_fallbacks']}",
          file=sys.stdout)  # fmt: skip
