"""Play a joint trajectory on the servos: check, ramp, stream on deadlines, stop, hold.

The sequence of :func:`play` (the paper's section V-B, made safe); the file has
been checked (:func:`stance.hardware.schedule.check_trajectory`) and every
option validated before the port was opened:

1. Health check (:mod:`stance.hardware.health`): one READ of each servo's
   control table; any unfit servo stops everything before a byte is written.
   The servo settings the file says it was planned with (its ``# servo_bus:`` line:
   compliance margin, slope, punch) are written with the first goals, before torque on,
   and read back (:mod:`stance.hardware.servo_settings`).
2. Rate: ``--rate``, or the highest whole rate at which the bus reads every
   servo every cycle (:mod:`stance.hardware.budget`; the READ cost is the
   larger of the computed and a measured one): the file is resampled to it
   (the simulator's 1 kHz file down, a sparse keyframe file up). The rows
   are planned, checked again, and every goal tick checked against the servos'
   own angle limits; a start pose farther than ``START_DISTANCE`` from the
   first row is refused without ``--force``. A rate below the one the file says its goals
   were simulated at (``# simulated:``) is warned about, not refused.
3. Ramp: goals = present pose clipped into the limits, Moving Speed = the ramp
   speed, torque on (read back), then a smoothstep to the first row; wait
   until every joint is within ``settle_tolerance`` of it, else stop naming
   the farthest servo (limp, blocked or too slow).
4. Stream: row k is sent at ``t0 + k / rate`` on ``time.monotonic()``
   (deadlines, never accumulated sleeps, so no drift; a late row is sent late,
   never skipped; later than ``max_late`` is a fault). Each cycle is one
   SYNC_WRITE of goal + Moving Speed, then the watch reads
   (:mod:`stance.hardware.watch`).
5. Hold: the servos keep the last row with torque on; Moving Speed is reset
   to what each servo had before the play.

The ramp, the settle and the hold are watched like the motion (tracking
included); after the hold a joint farther than ``GOAL_TOLERANCE`` from the last
row is a fault. Any fault, watched bound, late row or signal (Ctrl-C, SIGTERM,
SIGHUP) ends the sending of the motion; the stop policy (:mod:`stance.hardware.stop`)
then brings the joints to rest along the path (the faulted servo gets
nothing more). After a signal the servos hold (or relax after S s); after a
fault the faulted servo goes torque-off at once, the others hold, watched, for
``FAULT_HOLD`` and then relax. The log is written in every case.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from stance.errors import HardwareError, HealthError, OptionError
from stance.hardware import budget as bb
from stance.hardware import protocol as p
from stance.hardware import schedule, servo_settings
from stance.hardware.bus import Bus, PortGone, ServoFault
from stance.hardware.health import HealthReport, health_check
from stance.hardware.schedule import (
    Schedule,
    check_schedule,
    check_servo_limits,
    decelerate,
    plan,
    plan_ramp,
    ramp_rows,
)
from stance.hardware.servo_map import ServoMap
from stance.hardware.stop import (
    HOLD_DECEL,
    STOP_SIGNALS,
    Interrupted,
    SignalFlag,
    StopPolicy,
    deferred_signals,
)
from stance.hardware.telemetry import PlayLog, PlayReport, stats, summary
from stance.hardware.trajectory_file import JointTrajectory
from stance.hardware.watch import CycleTime, Sample, Watcher, late_cause
from stance.model.description import ServoSafety

__all__ = ["PlayOptions", "PlayReport", "Player", "check_trajectory", "play"]

SPIN = 0.002  # [s] the last part of a wait is spent spinning, not sleeping
START_DISTANCE = 0.5  # [rad] farther from the first row needs --force
FAULT_HOLD = 1.0  # [s] after a fault, the others hold this long, watched, then torque off
GOAL_TOLERANCE = 0.1  # [rad] a joint farther from the last row after the hold is a fault
SIGNAL_NAMES = {"SIGINT": "Ctrl-C"}


@dataclass(frozen=True)
class PlayOptions:
    rate: float | None = None  # [Hz] None: what the bus sustains, at most the file's rate
    speed_scale: float = 1.0  # play the file this many times faster (0.5 = half speed)
    ramp_speed: float = 0.3  # [rad/s] peak joint speed of the ramp to the first row
    settle_timeout: float = 2.0  # [s] wait at most this long for the servos to reach row 0
    settle_tolerance: float = 0.05  # [rad]
    hold_timeout: float = 1.0  # [s] after the last row, wait this long for the servos
    goal_tolerance: float = GOAL_TOLERANCE  # [rad] after the hold, else a fault
    max_late: float = 0.25  # [s] a cycle later than this is a fault
    dry_run: bool = False
    start_distance: float | None = START_DISTANCE  # [rad] None: no limit (--force, goto)
    on_stop: StopPolicy = field(default_factory=lambda: StopPolicy("hold", HOLD_DECEL))
    measure: bool = True  # time the watch reads before choosing the rate


def check_trajectory(traj: JointTrajectory, smap: ServoMap, speed_scale: float = 1.0) -> None:
    """The file within the limits and the servos' *no-load* speed: what a servo can do at all.

    ``play`` checks more: the speed under load (``schedule.check_trajectory``).
    """
    schedule.check_trajectory(traj, smap, speed_scale, loaded=False)


def wait_until(deadline: float) -> None:
    """Sleep, then spin the last ``SPIN`` seconds, until ``time.monotonic() >= deadline``."""
    while (left := deadline - time.monotonic()) > 0:
        if left > SPIN:
            time.sleep(left - SPIN)


class Player:
    """One play of one trajectory on one bus."""

    def __init__(
        self, bus: Bus, smap: ServoMap, safety: ServoSafety, opt: PlayOptions, log: PlayLog | None
    ):
        self.bus, self.smap, self.safety, self.opt, self.log = bus, smap, safety, opt, log
        self.report = PlayReport()
        self.flag = SignalFlag()
        self.health: HealthReport | None = None
        self.watcher: Watcher | None = None
        self.current: Schedule | None = None  # the schedule being sent, and its last row sent
        self.k = -1
        self.cycle = 0
        self.moved = False
        self.faulted: set[int] = set()
        self.late: list[float] = []
        self.bus_time: list[float] = []
        self.sent: list[float] = []
        self.cycles: list[CycleTime] = []  # since the last row on time

    # ------------------------------------------------------------------ before anything moves
    def prepare(self, traj: JointTrajectory) -> tuple[Schedule, Schedule]:
        """Health, rate, the rows and their checks: (ramp, motion). Writes nothing."""
        rate = self.check_bus(traj.rate)
        slower = bb.simulated_rate_warning(traj.source, traj.simulated_rate_hz, rate)
        self.report.warnings += [slower] if slower else []
        return self.plan_rows(traj, rate)

    def check_bus(self, file_rate: float) -> float:
        """The health check (an unfit servo stops everything), then the rate and the watch
        plan (reads only); returns the rate [Hz]."""
        smap, opt = self.smap, self.opt
        self.health = health_check(self.bus, smap, self.safety)
        self.report.health = self.health.summary()
        self.health.raise_if_unfit(self.bus.path)
        choice = bb.choose_rate(
            self.bus, smap, self.health.return_delay, opt.rate, file_rate, opt.measure
        )
        self.report.rate, self.report.rate_source = choice.rate, choice.source
        self.report.watch = choice.plan.describe()
        self.report.warnings += choice.warnings
        self.watcher = Watcher(self.bus, smap, self.safety, choice.plan)
        return choice.rate

    def plan_rows(self, traj: JointTrajectory, rate: float) -> tuple[Schedule, Schedule]:
        """The rows of ``traj`` at ``rate`` and the ramp to them, checked against the limits,
        the servos' own angle limits and the start distance: (ramp, motion)."""
        smap, opt = self.smap, self.opt
        assert self.health is not None
        bb.check_play_rows(traj.duration, opt.speed_scale, rate, "--rate")
        sched = plan(traj, smap, rate, opt.speed_scale, asked=opt.rate is not None)
        check_schedule(sched, smap, f"{traj.source}: resampled at {rate:g} Hz,")
        q_now = smap.to_rad(self.health.present(smap))
        distance = np.abs(sched.q[0] - q_now)
        j = int(np.argmax(distance))
        if opt.start_distance is not None and distance[j] > opt.start_distance:
            raise HardwareError(
                f"start pose: {smap.label(smap.channels[j].id)} is {distance[j]:.3f} rad from "
                f"the first row (limit {opt.start_distance:g} rad without --force; bring the "
                "robot near it first, e.g. stance robot goto NAME); nothing was moved"
            )
        start = np.clip(q_now, smap.lower, smap.upper)
        if (
            ramp_rows(float(np.max(np.abs(sched.q[0] - start))), opt.ramp_speed, rate)
            > bb.MAX_PLAY_ROWS
        ):
            raise OptionError(
                f"--ramp-speed {opt.ramp_speed:g}: the ramp would be over {bb.MAX_PLAY_ROWS} rows"
            )
        ramp = plan_ramp(q_now, sched.q[0], smap, rate, opt.ramp_speed)
        cw, ccw = self.health.angle_limits(smap)
        check_servo_limits(ramp, cw, ccw, smap, "ramp")
        check_servo_limits(sched, cw, ccw, smap, traj.source)
        self.report.ramp_rows = len(ramp.t)
        self.report.servo_settings = traj.servo_bus
        return ramp, sched

    # ------------------------------------------------------------------ moving
    def _goals(self, ticks: np.ndarray, skip: frozenset[int] = frozenset()) -> dict[int, int]:
        return {i: int(t) for i, t in zip(self.smap.ids, ticks, strict=True) if i not in skip}

    def send(
        self, sched: Schedule, k: int, phase: str, late: float, now: float
    ) -> dict[int, Sample]:
        """One cycle: SYNC_WRITE of row k's goals and speeds, then the watch reads (returned:
        what each servo read answered)."""
        assert self.watcher is not None and self.log is not None
        skip = frozenset(self.faulted)
        goals, speeds = self._goals(sched.ticks[k], skip), self._goals(sched.speed[k], skip)
        self.bus.write_goals(goals, speeds)
        self.moved = True
        self.current, self.k = sched, k
        self.log.row(now, phase, k, late, goals)
        self.watcher.note_goals(sched.q[k], speeds)
        samples: dict[int, Sample] = {}
        try:
            self.watcher.read(self.cycle, samples, skip, check=phase != "stop")
        finally:
            self.log.read_back(samples)
            self.cycle += 1
        return samples

    def stream(self, sched: Schedule, phase: str, t0: float) -> None:
        """Send row k at ``t0 + k / rate``."""
        assert self.watcher is not None
        self.cycles = []
        for k in range(len(sched.t)):
            deadline = t0 + sched.t[k]
            wait_until(deadline)
            self.flag.check()
            start = time.monotonic()
            late = start - deadline
            if late > self.opt.max_late:
                now = [*self.cycles, CycleTime(deadline, start, start)]
                cause = late_cause(now, 1.0 / sched.rate, self.bus.reply_wait, self.smap,
                                   self.flag.continued)  # fmt: skip
                raise HardwareError(
                    f"timing: {phase} row {k} is {late * 1e3:.0f} ms late (> max "
                    f"{self.opt.max_late * 1e3:.0f} ms); stopped: {cause}"
                )
            if late <= 0.5 / sched.rate:  # on time: the cause of a lateness starts after
                self.cycles = []
            try:
                self.send(sched, k, phase, late, start)
            finally:
                w = self.watcher
                self.cycles.append(CycleTime(deadline, start, time.monotonic(), w.retries,
                                             dict(w.timing)))  # fmt: skip
            if phase == "play":
                self.late.append(late)
                self.sent.append(start)
                self.bus_time.append(time.monotonic() - start)

    def wait_near(self, goal: np.ndarray, timeout: float, phase: str) -> tuple[float, int]:
        """Read until every servo is within tolerance of ``goal`` [rad]: (max error, its index)."""
        assert self.watcher is not None and self.log is not None
        end = time.monotonic() + timeout
        skip = frozenset(self.faulted)
        while True:
            self.flag.check()
            samples: dict[int, Sample] = {}
            try:
                self.watcher.read(None, samples, skip)
            finally:
                self.log.row(time.monotonic(), phase, -1, 0.0, None)
                self.log.read_back(samples)
            idx = [j for j, c in enumerate(self.smap.channels) if c.id in samples]
            q = self.smap.to_rad(
                np.array([samples[self.smap.channels[j].id].position for j in idx])
            )
            err = np.abs(q - goal[idx])
            j = idx[int(np.argmax(err))] if len(idx) else 0
            worst = float(err.max()) if len(idx) else 0.0
            if worst <= self.opt.settle_tolerance or time.monotonic() >= end:
                return worst, j
            time.sleep(0.01)

    def run(self, traj: JointTrajectory) -> PlayReport:
        ramp, sched = self.prepare(traj)
        if self.opt.dry_run:
            return self.report
        t0 = self.begin(ramp, sched.q[0], traj.servo_bus)
        self.stream(sched, "play", t0)
        return self.hold(sched.q[-1])

    def begin(self, ramp: Schedule, first: np.ndarray, servo_bus: dict[str, int] | None) -> float:
        """Before the motion: the present pose as goals, the servo settings, torque on, the
        ramp to ``first`` [rad] (servo map order) and the settle, watched; returns the first
        row's deadline (one period from now), tracking reset."""
        assert self.log is not None and self.watcher is not None and self.health is not None
        smap, rate = self.smap, ramp.rate
        self.log.t0 = time.monotonic()
        self.flag.check()
        q_now = smap.to_rad(self.health.present(smap))
        start = self._goals(smap.goal_ticks(np.clip(q_now, smap.lower, smap.upper)))
        self.bus.write_goals(start, self._goals(ramp.speed[0]))
        self.watcher.note_goals(None, self._goals(ramp.speed[0]))
        self.moved = True
        self.log.row(time.monotonic(), "start", 0, 0.0, start)
        if servo_bus:  # the compliance the goals assume, before torque on
            servo_settings.apply(self.bus, smap, servo_bus)
        self.bus.set_torque(smap.ids, True)
        clipped = np.clip(q_now, smap.lower, smap.upper)  # a pose outside starts that far off
        self.watcher.reset_tracking(True, np.abs(q_now - clipped))  # watched from the ramp on
        self.stream(ramp, "ramp", time.monotonic())
        err, j = self.wait_near(first, self.opt.settle_timeout, "settle")
        if err > self.opt.settle_tolerance:
            sid = smap.channels[j].id
            raise ServoFault(
                sid,
                "settle",
                f"settle: after {self.opt.settle_timeout:g} s {smap.label(sid)} is still "
                f"{err:.3f} rad from the first row (tolerance {self.opt.settle_tolerance:g} rad): "
                "limp, blocked or too slow; the motion was not started",
            )
        t0 = time.monotonic() + 1.0 / rate
        self.log.t0 = self.report.t0 = t0
        self.watcher.reset_tracking(True)
        return t0

    def hold(self, last: np.ndarray) -> PlayReport:
        """After the motion: the servos hold ``last`` [rad], watched (tracking included), up
        to the hold timeout; a joint then farther than the goal tolerance is a fault."""
        err, j = self.wait_near(last, self.opt.hold_timeout, "hold")  # still tracked
        smap = self.smap
        self.report.final_error = err
        if err > self.opt.goal_tolerance:
            sid = smap.channels[j].id
            raise ServoFault(
                sid,
                "goal",
                f"goal tolerance: after the hold of {self.opt.hold_timeout:g} s "
                f"{smap.label(sid)} is {err:.3f} rad from the last row (tolerance "
                f"{self.opt.goal_tolerance:g} rad): limp, blocked or stopped short",
            )
        return self.report

    # ------------------------------------------------------------------ stopping
    def stop(self, reason: str) -> None:
        """The stop policy after a fault or signal: decelerate along the path, hold, relax."""
        pol = self.opt.on_stop
        info: dict[str, Any] = {"policy": pol.describe(), "reason": reason, "rows": 0}
        self.report.stop = info
        if not self.moved or self.watcher is None or self.log is None:
            info["note"] = "nothing had moved"
            return
        if reason == "port":
            info["note"] = (
                "the port is gone, nothing more can be sent: the servos keep their last goal "
                "while powered"
            )
            return
        rows = decelerate(self.current, self.k, self.smap, pol.decel) if self.current else None
        t0 = time.monotonic()
        try:
            for k in range(len(rows.t) if rows is not None else 0):
                assert rows is not None
                wait_until(t0 + (k + 1) / rows.rate)
                if self.flag.abandon:
                    info["note"] = "abandoned by a second signal"
                    return
                now = time.monotonic()
                try:
                    self.send(rows, k, "stop", now - t0 - (k + 1) / rows.rate, now)
                except ServoFault as exc:
                    self.faulted.add(exc.servo_id)
                info["rows"] = k + 1
            if reason not in STOP_SIGNALS:  # a fault: the safe end state of a fault
                self.fault_end(info, pol.relax_after)
            elif pol.relax_after is not None:
                end = time.monotonic() + pol.relax_after
                while time.monotonic() < end and not self.flag.abandon:
                    time.sleep(min(0.02, max(0.0, end - time.monotonic())))
                if not self.flag.abandon:
                    self.relax(info)
        except HardwareError as exc:  # the bus itself failed: nothing more can be sent
            info["note"] = f"stop incomplete: {exc}"

    def relax(self, info: dict[str, Any]) -> None:
        """Torque off on every servo (broadcast), logged."""
        assert self.log is not None
        self.bus.broadcast_write(p.ADDR_TORQUE_ENABLE, bytes([0]))
        self.log.row(time.monotonic(), "relax", -1, 0.0, None)
        info["relaxed"] = True

    def fault_end(self, info: dict[str, Any], hold: float | None) -> None:
        """After a fault: the faulted servos torque off at once; the others hold, watched,
        for ``hold`` seconds (``FAULT_HOLD`` by default), then torque off on every servo.
        A second fault in that time, or a second signal, relaxes every servo at once."""
        assert self.watcher is not None and self.log is not None
        if self.faulted:  # no reply needed: a silent servo must not stall the rest
            self.bus.sync_write(p.ADDR_TORQUE_ENABLE, {i: b"\x00" for i in self.faulted})
            info["torque_off"] = sorted(self.faulted)
        end = time.monotonic() + (FAULT_HOLD if hold is None else hold)
        while time.monotonic() < end and not self.flag.abandon:
            samples: dict[int, Sample] = {}
            try:
                self.watcher.read(None, samples, frozenset(self.faulted))
            except ServoFault as exc:
                info["second_fault"] = str(exc)
                break
            finally:
                self.log.row(time.monotonic(), "hold", -1, 0.0, None)
                self.log.read_back(samples)
            time.sleep(min(0.02, max(0.0, end - time.monotonic())))
        self.relax(info)

    def finish(self) -> PlayReport:
        """Moving Speed back to what each servo had; the timing statistics."""
        r = self.report
        gone = r.fault is not None and r.fault.get("kind") == "port"
        if self.moved and self.health is not None and not self.flag.abandon and not gone:
            speeds = {
                i: t.word("moving_speed")
                for i, t in self.health.tables.items()
                if i not in self.faulted
            }
            try:
                self.bus.write_speeds(speeds)
                r.speed_reset = True
            except HardwareError as exc:
                r.warnings.append(f"warning: Moving Speed not reset ({exc})")
        r.rows = len(self.sent)
        if len(self.sent) > 1:
            r.achieved_rate = (len(self.sent) - 1) / (self.sent[-1] - self.sent[0])
        r.late_ms = stats(self.late)
        r.cycle_ms = stats(self.bus_time)
        if self.watcher is not None:
            r.retried_reads = list(self.watcher.retried)
        return r


def play(
    bus: Bus,
    smap: ServoMap,
    safety: ServoSafety,
    traj: JointTrajectory,
    options: PlayOptions,
    log: PlayLog | None,
) -> PlayReport:
    """Health, ramp, stream and hold (see the module docstring); ``bus`` must be open.

    The trajectory and options are checked by the caller. ``log`` (None only
    for a dry run) is closed, with its summary, whatever happens. Raises
    HealthError/ServoFault/HardwareError/Interrupted after the stop policy ran.
    """
    return guarded(Player(bus, smap, safety, options, log), traj)


def guarded(player: Player, traj: JointTrajectory) -> PlayReport:
    """``player.run(traj)`` with the stop policy on any fault or signal, the report finished
    and the log closed with its summary whatever happens (:func:`play`; the live walk's
    player too)."""
    bus, smap, options, log = player.bus, player.smap, player.opt, player.log
    try:
        with deferred_signals(player.flag):
            try:
                player.run(traj)
            except KeyboardInterrupt:
                name = player.flag.signame or "SIGINT"
                exc = Interrupted(
                    name,
                    f"interrupted ({SIGNAL_NAMES.get(name, name)}) after {len(player.sent)} rows; "
                    f"stopped with {options.on_stop.describe()}",
                )
                player.report.fault = {"kind": "interrupted", "servo_id": None, "message": str(exc)}
                player.stop(name)
                exc.play_report = player.report  # type: ignore[attr-defined]
                raise exc from None
            except HardwareError as exc:
                sid = exc.servo_id if isinstance(exc, ServoFault) else None
                kind = (
                    exc.kind
                    if isinstance(exc, ServoFault)
                    else getattr(exc, "kind", None)  # a live walk's support or controller
                    or "health"
                    if isinstance(exc, HealthError)
                    else "port"
                    if isinstance(exc, PortGone)
                    else "bus"
                )
                if sid is not None:
                    player.faulted.add(sid)
                player.report.fault = {"kind": kind, "servo_id": sid, "message": str(exc)}
                player.stop(kind)
                exc.play_report = player.report  # type: ignore[attr-defined]
                raise
    finally:
        report = player.finish()
        if log is not None:
            log.close(
                summary(bus.path, smap, report, options.speed_scale, options.on_stop.describe())
            )
    return report
