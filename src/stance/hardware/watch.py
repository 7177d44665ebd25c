"""Watching the servos during play: one READ of 32..43 per servo per cycle.

Each cycle, after the SYNC_WRITE of the goals, the servos of the cycle's
:class:`~stance.hardware.budget.WatchPlan` (all of them when the bus budget
allows) are read from Moving Speed to Present Temperature (12 bytes). A
missing or corrupt reply is retried once (worn Bioloid cables produce single
corrupt packets); two in a row are a fault. An error bit in a status packet
is a fault at once, and so, at the first read that shows it, is

* a reset: Moving Speed reads 0, its power-on value, after a nonzero one was
  sent (a play never sends 0): the servo rebooted (a brown-out, a loose
  supply lead) and came back with Torque Enable 0, limp;
* a lost torque: Torque Limit below ``servo_safety.min_torque_fraction`` x 1023
  (an Alarm Shutdown sets it to 0 while Torque Enable still reads 1).

A servo stops the play, named with the quantity and the
limit, when for ``WATCH_CYCLES`` consecutive reads of it:

* its present position is more than ``servo_safety.tracking_bound`` [rad]
  from every goal sent to it in the last ``TRACKING_LAG`` seconds (the
  servo may lag its goal by that much; a limp, blocked or slipped joint does
  not follow at all);
* ``|Present Load|`` exceeds ``servo_safety.max_load_fraction`` of the servo's
  Torque Limit as read (a blocked servo reads its whole Torque Limit, which may be
  below full torque);
* Present Temperature >= ``servo_safety.max_temperature``;
* Present Voltage < ``servo_safety.min_voltage``.

A fault is therefore seen within ``WATCH_CYCLES x every`` cycles of its onset
(60 ms at 50 Hz with every servo read every cycle), plus the time the
tracking error takes to grow past the bound.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from stance.hardware import protocol as p
from stance.hardware.budget import WatchPlan
from stance.hardware.bus import Bus, ServoFault
from stance.hardware.servo_map import ServoMap
from stance.model.description import ServoSafety

WATCH_CYCLES = 3  # consecutive reads past a bound before a servo stops the play
TRACKING_LAG = 0.1  # [s] a servo may lag its goals by this much


@dataclass(frozen=True)
class Sample:
    """What one READ 32+12 returned."""

    id: int
    position: int  # [tick]
    speed: float  # signed fraction of the full speed scale (+ = CCW)
    load: float  # signed fraction of full torque (+ = CCW)
    voltage: float  # [V]
    temperature: int  # [deg C]
    moving_speed: int = -1  # Moving Speed as read [units]; -1: not read
    torque_limit: int = 1023  # Torque Limit as read [of 1023]

    @classmethod
    def parse(cls, servo_id: int, data: bytes) -> Sample:
        a = p.WATCH_ADDRESS
        return cls(
            servo_id,
            p.word(data, p.ADDR_PRESENT, a),
            p.signed_load(p.word(data, p.FIELDS["present_speed"].address, a)),
            p.signed_load(p.word(data, p.ADDR_LOAD, a)),
            data[p.ADDR_VOLTAGE - a] / 10.0,
            data[p.ADDR_TEMPERATURE - a],
            p.word(data, p.ADDR_SPEED, a),
            p.word(data, p.ADDR_TORQUE_LIMIT, a),
        )


class WatchFault(ServoFault):
    """A servo went past a watched bound (tracking, load, temperature, voltage), was reset,
    or lost its torque."""


class Watcher:
    """Reads the servos of each cycle, retries once, and checks the bounds."""

    def __init__(self, bus: Bus, smap: ServoMap, safety: ServoSafety, plan: WatchPlan):
        self.bus, self.smap, self.safety, self.plan = bus, smap, safety, plan
        window = max(round(TRACKING_LAG * plan.rate), plan.every) + 1
        self.goals: deque[np.ndarray] = deque(maxlen=window)  # recent goals [rad], (m,) each
        self.index = {c.id: j for j, c in enumerate(smap.channels)}
        self.counts: dict[tuple[int, str], int] = {}
        self.tracking = False  # checked from the ramp to the end of the hold
        self.allowance = np.zeros(len(smap.channels))  # [rad] added to the bound (ramp)
        self.retried: list[str] = []  # the replies that needed their retry
        self.speeds: dict[int, int] = {}  # the last Moving Speed sent to each servo
        self.timing: dict[int, float] = {}  # [s] each servo's READ time in the last read()
        self.retries = 0  # reads retried in the last read()

    def note_goals(self, q: np.ndarray | None, speeds: dict[int, int] | None = None) -> None:
        """The goals [rad] just sent (servo map order), and the Moving Speeds with them."""
        if q is not None:
            self.goals.append(np.asarray(q, dtype=float))
        self.speeds.update(speeds or {})

    def reset_tracking(self, on: bool, allowance: np.ndarray | None = None) -> None:
        """Tracking on or off, the recent goals forgotten; ``allowance`` [rad] per joint is
        added to the bound (a ramp from a pose outside the limits starts that far off)."""
        self.tracking = on
        self.allowance = np.zeros(len(self.smap.channels)) if allowance is None else allowance
        self.goals.clear()
        self.counts = {k: v for k, v in self.counts.items() if k[1] != "tracking"}

    def read(
        self,
        cycle: int | None,
        into: dict[int, Sample],
        skip: frozenset[int] = frozenset(),
        check: bool = True,
    ) -> None:
        """The reads of ``cycle`` (every servo for None) into ``into``.

        Raises ServoFault (no valid answer twice, an error bit) or WatchFault
        (a bound, with ``check``); what was read before stays in ``into``.
        """
        ids = self.smap.ids if cycle is None else self.plan.ids(cycle, self.smap.ids)
        self.timing, self.retries = {}, 0
        for sid in ids:
            if sid not in skip:
                start = time.monotonic()
                try:
                    into[sid] = Sample.parse(sid, self._read(sid))
                finally:
                    self.timing[sid] = time.monotonic() - start
        if check:
            for sample in into.values():
                self.check(sample)

    def _read(self, sid: int) -> bytes:
        what = f"READ {p.WATCH_ADDRESS}+{p.WATCH_LENGTH}"
        try:
            data, error = self._read_once(sid, what)
        except ServoFault as exc:
            if exc.kind not in ("silent", "corrupt"):
                raise
            self.retried.append(str(exc))
            self.retries += 1
            try:
                data, error = self._read_once(sid, what)
            except ServoFault as again:
                if again.kind not in ("silent", "corrupt"):
                    raise
                raise ServoFault(sid, again.kind, f"{again}, twice in a row") from None
        if error:
            self.bus.check_status(sid, error, what)  # raises the named ServoFault
        return data

    def _read_once(self, sid: int, what: str) -> tuple[bytes, int]:
        """One READ; a status with the checksum bit alone (the servo got our instruction
        corrupted: the same worn cable) counts as a corrupt reply, retried once."""
        try:
            data, error = self.bus.read_raw(sid, p.WATCH_ADDRESS, p.WATCH_LENGTH)
        except ServoFault as exc:  # a status without data: its error bits
            if exc.kind != "error" or exc.error != p.ERR_CHECKSUM:
                raise
            data, error = b"", p.ERR_CHECKSUM
        if error == p.ERR_CHECKSUM:
            raise ServoFault(
                sid,
                "corrupt",
                f"{self.smap.label(sid)} received a corrupted instruction ({what}; it answered "
                "with the checksum error bit)",
            )
        return data, error

    def _count(self, sid: int, kind: str, bad: bool) -> bool:
        """Whether ``kind`` has now been past its bound for WATCH_CYCLES reads of ``sid``."""
        n = self.counts.get((sid, kind), 0) + 1 if bad else 0
        self.counts[(sid, kind)] = n
        return n >= WATCH_CYCLES

    def tracking_error(self, sid: int, position: int) -> float:
        """Distance [rad] from the present position to the range of the recent goals."""
        if not self.goals:
            return 0.0
        j = self.index[sid]
        recent = np.array([g[j] for g in self.goals])
        q = self.smap.angle(sid, position)
        return float(max(0.0, recent.min() - q, q - recent.max()))

    def check(self, s: Sample) -> None:
        sf, label, n = self.safety, self.smap.label(s.id), WATCH_CYCLES
        sent = self.speeds.get(s.id, 0)
        if s.moving_speed == 0 and sent != 0:
            raise WatchFault(
                s.id,
                "reset",
                f"{label} was reset: Moving Speed reads 0, its power-on value, not the {sent} "
                "sent (a servo that reboots comes back with Torque Enable 0, limp): check its "
                "supply and cable",
            )
        min_torque = int(np.ceil(sf.min_torque_fraction * 1023))
        if s.torque_limit < min_torque:
            raise WatchFault(
                s.id,
                "torque",
                f"{label} lost its torque: Torque Limit reads {s.torque_limit} (at least "
                f"{min_torque}, servo_safety.min_torque_fraction; an Alarm Shutdown sets it to 0)",
            )
        if self._count(s.id, "temperature", s.temperature >= sf.max_temperature):
            raise WatchFault(
                s.id,
                "temperature",
                f"{label} is at {s.temperature} deg C for {n} reads (limit "
                f"{sf.max_temperature:g} deg C, servo_safety.max_temperature)",
            )
        if self._count(s.id, "voltage", s.voltage < sf.min_voltage):
            raise WatchFault(
                s.id,
                "voltage",
                f"{label} reads a {s.voltage:.1f} V supply for {n} reads (minimum "
                f"{sf.min_voltage:g} V, servo_safety.min_voltage)",
            )
        limit = s.torque_limit / 1023.0
        if self._count(s.id, "load", abs(s.load) > sf.max_load_fraction * limit):
            raise WatchFault(
                s.id,
                "load",
                f"{label} carries {abs(s.load):.0%} of full torque for {n} reads = "
                f"{abs(s.load) / max(limit, 1e-9):.0%} of its Torque Limit {s.torque_limit} "
                f"(limit {sf.max_load_fraction:.0%} of it, servo_safety.max_load_fraction): "
                "blocked or overloaded",
            )
        err = self.tracking_error(s.id, s.position) if self.tracking else 0.0
        err -= float(self.allowance[self.index[s.id]])
        if self._count(s.id, "tracking", err > sf.tracking_bound):
            raise WatchFault(
                s.id,
                "tracking",
                f"{label} is {err:.3f} rad from its goals for {n} reads (bound "
                f"{sf.tracking_bound:g} rad, servo_safety.tracking_bound): limp, blocked or "
                "slipped",
            )


@dataclass
class CycleTime:
    """When one cycle was due, ran and ended, and what its reads cost (for a late row)."""

    deadline: float  # [s] time.monotonic()
    start: float
    end: float
    retries: int = 0
    reads: dict[int, float] = field(default_factory=dict)  # [s] per servo


def late_cause(
    cycles: list[CycleTime],
    period: float,
    reply_wait: float,
    smap: ServoMap,
    continued: float | None = None,
) -> str:
    """Why rows came late, from the cycles since the last one on time (the late row last,
    its end = its start): the process did not
    run (suspended, starved), retried reads (lost or corrupt replies), one slow servo, or a
    bus too slow for the rate. ``continued``: when a SIGCONT came (time.monotonic())."""
    if not cycles:
        return "the process started late"
    if continued is not None and continued >= cycles[0].deadline - period:
        return "the process was suspended (Ctrl-Z or SIGSTOP) and continued (SIGCONT)"
    pairs = zip(cycles, cycles[1:], strict=False)
    idle = sum(max(0.0, b.start - max(b.deadline, a.end)) for a, b in pairs)
    over = sum(max(0.0, c.end - c.start - period) for c in cycles)
    retries = sum(c.retries for c in cycles)
    if idle >= over:
        return (
            f"the process itself did not run for {idle * 1e3:.0f} ms between cycles "
            "(suspended, e.g. Ctrl-Z or SIGSTOP, or starved of CPU)"
        )
    if retries and retries * reply_wait >= over / 2:
        return (
            f"{retries} read(s) were retried (lost or corrupt replies, each waits the reply "
            f"timeout of {reply_wait * 1e3:.1f} ms)"
        )
    per: dict[int, float] = {}
    for c in cycles:
        for sid, dt in c.reads.items():
            per[sid] = per.get(sid, 0.0) + dt
    if per:
        sid = max(per, key=per.__getitem__)
        typical = float(np.median(list(per.values())))
        if per[sid] - typical >= over / 2:
            n = max(1, len(cycles))
            return (
                f"{smap.label(sid)} answers slowly ({per[sid] / n * 1e3:.1f} ms a READ, the "
                f"others {typical / n * 1e3:.1f} ms)"
            )
    mean = sum(c.end - c.start for c in cycles) / len(cycles)
    return (
        f"the bus is too slow for {1.0 / period:g} Hz (a cycle takes {mean * 1e3:.1f} ms of "
        f"the {period * 1e3:.1f} ms period)"
    )
