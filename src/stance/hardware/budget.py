"""What a play costs on the bus, which rate the bus sustains, and how big a play may get.

Bus time (``shared/data/bioloid.md``, 10 bits a byte at the baud rate):

* a play cycle writes goal + Moving Speed to every servo in one SYNC_WRITE
  (``8 + 5 m`` bytes, no reply): 98 bytes = 0.98 ms for 18 servos at 1 Mbps;
* then watches the servos with one READ of Moving Speed .. Present Temperature
  (32..43, 12 bytes: the Moving Speed and Torque Limit show a reset or a lost torque,
  :mod:`stance.hardware.watch`) each, since AX servos have no SYNC_READ or
  BULK_READ: 8 + 18 bytes = 0.26 ms on the wire, plus the servo's Return
  Delay Time (500 us by default), the USB adapter's latency and
  ``HOST_PER_READ`` of host time (Python, the SDK, the kernel).

A cycle may fill at most ``BUS_DUTY`` of the period; the rest absorbs a late
wake-up or a retried read (a missing reply costs a whole reply timeout, 3.7 ms
on a USB adapter at 1 ms latency). The default rate of ``play`` is the highest
whole rate at which every servo is read every cycle (``sustainable_rate``);
the file is resampled to it. The cost of a READ is the larger of the computed
one (the adapter's whole latency timer on every READ: its worst case) and
the one measured on the bus before anything moves. With a higher ``--rate`` the
reads rotate: each cycle reads the ``k`` servos that fit, each servo every
``ceil(m / k)`` cycles (``WatchPlan``).

Budgets: a play (ramp or motion) is at most ``MAX_PLAY_ROWS`` rows, computed
from duration x rate before anything is allocated.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from stance.errors import HardwareError, OptionError
from stance.hardware import protocol as p
from stance.hardware.bus import Bus
from stance.hardware.servo_map import ServoMap

HOST_PER_READ = 0.2e-3  # [s] host time of one READ beyond the wire (measured on the emulator)
BUS_DUTY = 0.7  # a cycle's bus time fills at most this fraction of the period
MIN_RATE = 1.0  # [Hz] slower streams make no sense for position servos
MAX_PLAY_ROWS = 200_000  # rows of one play: 66 min at 50 Hz, 200 s at 1 kHz
FACTORY_RETURN_DELAY = 500e-6  # [s] AX-12A default (250 x 2 us), assumed before it is read
ASSUMED_LATENCY = 0.001  # [s] a USB adapter with its latency timer at 1 ms (port unknown)
MEASURE_ROUNDS = 3  # rounds of watch reads of every servo timed before the rate is chosen
WATCH_READS = 3  # = watch.WATCH_CYCLES, reads past a bound to a fault (watch imports this module)


def write_time(smap: ServoMap) -> float:
    """Wire time of one SYNC_WRITE of goal + Moving Speed to every servo [s]."""
    return p.sync_write_length(len(smap.channels), 4) * p.byte_time(smap.baudrate)


def read_time(
    smap: ServoMap, length: int, return_delay: float, latency: float, host: float = HOST_PER_READ
) -> float:
    """Bus time of one READ of ``length`` bytes: wire, return delay, adapter latency, host [s]."""
    tx, rx = p.read_lengths(length)
    return (tx + rx) * p.byte_time(smap.baudrate) + return_delay + latency + host


def max_rate(smap: ServoMap) -> float:
    """The most cycles a second the bus can carry: the goal packets alone [Hz]."""
    return 1.0 / write_time(smap)


@dataclass(frozen=True)
class WatchPlan:
    """Which servos a cycle reads (32..43), and what that costs."""

    rate: float  # [Hz]
    servos: int  # m
    per_cycle: int  # k servos read each cycle
    write_cost: float  # [s]
    read_cost: float  # [s] one READ
    measured: bool  # read_cost comes from a measurement on the bus

    @property
    def every(self) -> int:
        """Cycles between two reads of the same servo."""
        return math.ceil(self.servos / self.per_cycle)

    @property
    def full(self) -> bool:
        return self.per_cycle >= self.servos

    @property
    def cycle_cost(self) -> float:
        """Bus time of one cycle [s]."""
        return self.write_cost + self.per_cycle * self.read_cost

    def ids(self, cycle: int, ids: tuple[int, ...]) -> tuple[int, ...]:
        """The servos read in ``cycle`` (all of them, or the next ``per_cycle`` in rotation)."""
        if self.full:
            return ids
        start = (cycle * self.per_cycle) % len(ids)
        return tuple(ids[(start + k) % len(ids)] for k in range(self.per_cycle))

    def describe(self) -> str:
        how = "measured" if self.measured else "computed"
        period = 1e3 / self.rate
        who = (
            f"every servo every cycle (each at {self.rate:g} Hz)"
            if self.full
            else f"{self.per_cycle} of {self.servos} servos a cycle in turn (each every "
            f"{self.every} cycles = {self.rate / self.every:.1f} Hz)"
        )
        return (
            f"watch: READ {p.WATCH_ADDRESS}+{p.WATCH_LENGTH} of {who}; a cycle costs "
            f"{self.cycle_cost * 1e3:.2f} ms of the {period:.2f} ms period (READ "
            f"{self.read_cost * 1e3:.3f} ms {how}, SYNC_WRITE {self.write_cost * 1e3:.2f} ms)"
        )


def watch_plan(smap: ServoMap, rate: float, read_cost: float, measured: bool) -> WatchPlan:
    """As many servo reads a cycle as fit in ``BUS_DUTY`` of the period (at least one)."""
    m = len(smap.channels)
    w = write_time(smap)
    fit = int((BUS_DUTY / rate - w) // read_cost) if read_cost > 0 else m
    return WatchPlan(rate, m, max(1, min(m, fit)), w, read_cost, measured)


def sustainable_rate(smap: ServoMap, read_cost: float) -> float:
    """The highest whole rate at which every servo is read every cycle [Hz] (0 if < 1 Hz)."""
    cycle = write_time(smap) + len(smap.channels) * read_cost
    return float(math.floor(BUS_DUTY / cycle))


def play_rows(duration: float, speed_scale: float, rate: float) -> float:
    """Rows a play of ``duration`` [s] of file time has at ``rate`` (a float: may be huge)."""
    x = duration / speed_scale * rate
    return math.ceil(x - 1e-9) + 1.0 if math.isfinite(x) else math.inf


def check_play_rows(duration: float, speed_scale: float, rate: float, flag: str) -> None:
    """Refuse, naming ``flag``, a play of more than MAX_PLAY_ROWS rows (nothing allocated yet)."""
    rows = play_rows(duration, speed_scale, rate)
    if rows <= MAX_PLAY_ROWS:
        return
    wall = duration / speed_scale
    value = {"--rate": f"{rate:g}", "--speed-scale": f"{speed_scale:g}"}.get(flag, "")
    raise OptionError(
        f"{flag} {value}: the {duration:g} s motion would play {wall:.3g} s = {rows:.3g} rows "
        f"at {rate:g} Hz, above the cap of {MAX_PLAY_ROWS} rows a play may have "
        f"(valid: duration / speed scale x rate <= {MAX_PLAY_ROWS}; split a longer motion)"
    )


@dataclass(frozen=True)
class RateChoice:
    rate: float  # [Hz]
    source: str  # how it was chosen, for the output
    plan: WatchPlan
    warnings: list[str] = field(default_factory=list)


def measure_read(bus: Bus, smap: ServoMap) -> float:
    """The slowest of MEASURE_ROUNDS rounds of watch reads of every servo, per READ [s]."""
    worst = 0.0
    for _ in range(MEASURE_ROUNDS):
        start = time.perf_counter()
        for sid in smap.ids:
            bus.read_raw(sid, p.WATCH_ADDRESS, p.WATCH_LENGTH)
        worst = max(worst, (time.perf_counter() - start) / len(smap.ids))
    return worst


def choose_rate(
    bus: Bus,
    smap: ServoMap,
    return_delay: float,
    asked: float | None,
    file_rate: float,
    measure: bool = True,
) -> RateChoice:
    """``asked``, or the sustainable rate; the watch plan at it (reads only, nothing moves).

    Costed at the bus's own baud rate (``--baudrate``), not the robot file's."""
    smap = smap.at_baudrate(bus.baudrate)
    if asked is not None and asked > math.floor(max_rate(smap)):
        top = math.floor(max_rate(smap))
        raise OptionError(
            f"--rate {asked:g}: above {top} Hz, the most the bus carries (one SYNC_WRITE of "
            f"goal and speed to {len(smap.channels)} servos takes {write_time(smap) * 1e3:.2f} "
            f"ms at {smap.baudrate} bit/s); valid: [{MIN_RATE:g}, {top}] Hz at this baud rate"
        )
    latency = bus.info.latency if bus.info.latency is not None else 0.0
    computed = read_time(smap, p.WATCH_LENGTH, return_delay, latency)
    measured = measure_read(bus, smap) if measure else 0.0
    cost = max(computed, measured)
    how = "measured" if measured > computed else "computed"
    if asked is not None:
        rate, source = asked, "--rate"
    else:
        rate = sustainable_rate(smap, cost)
        if rate < MIN_RATE:
            raise HardwareError(
                f"bus too slow: one READ costs {cost * 1e3:.1f} ms, so even {MIN_RATE:g} Hz "
                "cannot read every servo (lower the adapter's latency timer and the servos' "
                "return delay, see docs/hardware.md)"
            )
        source = (
            f"the bus sustains {rate:g} Hz with every servo read each cycle (READ "
            f"{cost * 1e3:.3f} ms, {how})"
        )
        if file_rate > 0:
            source += f"; the file, at {file_rate:.4g} Hz, is resampled"
    plan = watch_plan(smap, rate, cost, measured > computed)
    warnings = []
    if plan.cycle_cost > 1.0 / rate:
        warnings.append(
            f"warning: one cycle needs {plan.cycle_cost * 1e3:.1f} ms of bus time, more than "
            f"the {1e3 / rate:.1f} ms period at {rate:g} Hz; expect late rows"
        )
    if not plan.full:
        warnings.append(watch_warning(plan, sustainable_rate(smap, cost)))
    return RateChoice(rate, source, plan, warnings)


def watch_warning(plan: WatchPlan, full_rate: float) -> str:
    """The line that says how slowly each servo is watched when the reads rotate."""
    each = plan.rate / plan.every
    return (
        f"warning: at {plan.rate:g} Hz the bus reads {plan.per_cycle} of {plan.servos} servos "
        f"a cycle: each servo is watched at {each:.1f} Hz (every {plan.every} cycles), so a "
        f"fault is found up to {WATCH_READS / each:.2f} s late ({WATCH_READS} reads); every "
        f"servo is read every cycle at up to {full_rate:g} Hz"
    )


def simulated_rate_warning(source: str, simulated: float | None, rate: float) -> str | None:
    """The line that says a play at ``rate`` [Hz] sends goals less often than the file's
    ``# simulated:`` line says they were simulated at; None when it does not (no line, 0:
    not simulated at a player's rate, or ``rate`` at least that)."""
    if not simulated or rate >= simulated:
        return None
    ratio = rate / simulated
    often = "half as often" if ratio == 0.5 else f"{ratio:.2g} times as often"
    exact = repr(float(rate)).removesuffix(".0")  # a rate that, simulated, plays silently
    return (
        f"warning: {source}: its goals were simulated at {simulated:g} Hz; played at {rate:g} "
        f"Hz they arrive {often} as simulated, so the simulated walk's numbers (falls, ZMP, "
        f"stumbles) do not hold: re-simulate with --goal-rate {exact}, or lower the bus "
        "latency / return delay"
    )
