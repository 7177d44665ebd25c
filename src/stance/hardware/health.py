"""Health check before anything moves: one READ of each servo's whole control table.

``stance robot check`` prints it; ``play``, ``goto`` and ``pose`` run it first.
AX servos have no SYNC_READ or BULK_READ, so it is one READ of addresses 0..49
(8 + 56 bytes, 0.64 ms at 1 Mbps plus the return delay) per servo. A servo is
refused, naming it, the register and the valid range, when (thresholds from
the robot file's ``[servo_safety]``, see docs/hardware.md):

* it does not answer (all such servos are listed at once), its model number is
  not the robot file's, or its status packet has an error bit;
* Max Torque (14) or Torque Limit (34) is below ``min_torque_fraction`` x 1023
  (an Alarm Shutdown sets Torque Limit to 0 while Torque Enable still reads 1:
  the servo answers but is limp). It is never restored without
  ``--restore-torque-limit`` (which moves nothing: see ``restore_torque_limits``);
* CW = CCW Angle Limit = 0 (wheel mode: the servo would spin), or its angle
  limits (6, 8) are narrower than the robot file's limits for that joint (a
  goal beyond them is refused by the servo, silently under SYNC_WRITE);
* Present Temperature (43) >= ``max_temperature``;
* Present Voltage (42) < ``min_voltage``;
* the servo's own protection is off or too late: Temperature Limit (11) outside
  ``max_temperature`` .. ``max_temperature_limit``, Min Voltage Limit (12) outside
  ``min_voltage_limit`` .. ``min_voltage``, Max Voltage Limit (13) outside the supply
  voltage .. ``max_voltage_limit`` (Alarm LED (17) is not checked: it only lights the LED);
* Alarm Shutdown (18) lacks overload (0x20) or overheating (0x04);
* Status Return Level (16) is not 2 (a WRITE without a status packet can fail
  unnoticed).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from stance.errors import HardwareError, HealthError
from stance.hardware import protocol as p
from stance.hardware.bus import Bus, ServoFault
from stance.hardware.servo_map import ServoMap
from stance.model.description import ServoSafety

SHUTDOWN_REQUIRED = p.ERR_OVERLOAD | p.ERR_OVERHEATING  # 0x24, the factory value


@dataclass(frozen=True)
class ServoTable:
    """One servo's control table as read (50 bytes) and the status error bits of that READ."""

    id: int
    data: bytes
    error: int

    def byte(self, name: str) -> int:
        return self.data[p.FIELDS[name].address]

    def word(self, name: str) -> int:
        return p.word(self.data, p.FIELDS[name].address)

    @property
    def voltage(self) -> float:  # [V]
        return self.byte("present_voltage") / 10.0

    @property
    def temperature(self) -> int:  # [deg C]
        return self.byte("present_temperature")

    @property
    def return_delay(self) -> float:  # [s]
        return self.byte("return_delay_time") * p.RETURN_DELAY_UNIT


@dataclass(frozen=True)
class Problem:
    """Why one servo may not move."""

    servo_id: int
    label: str  # 'servo ID 13 (r_knee)'
    register: str  # 'Torque Limit (34)'
    message: str  # 'is 0; valid: 512..1023 (...)'

    def __str__(self) -> str:
        return f"{self.label}: {self.register} {self.message}"


@dataclass
class HealthReport:
    tables: dict[int, ServoTable] = field(default_factory=dict)
    problems: list[Problem] = field(default_factory=list)

    @property
    def return_delay(self) -> float:
        """The slowest servo's Return Delay Time [s]."""
        return max((t.return_delay for t in self.tables.values()), default=0.0)

    def present(self, smap: ServoMap) -> np.ndarray:
        """Present positions [tick] in the servo map's order.  (m,)"""
        return np.array([self.tables[i].word("present_position") for i in smap.ids])

    def angle_limits(self, smap: ServoMap) -> tuple[np.ndarray, np.ndarray]:
        """The servos' own CW and CCW Angle Limits [tick], in the servo map's order."""
        cw = np.array([self.tables[i].word("cw_angle_limit") for i in smap.ids])
        ccw = np.array([self.tables[i].word("ccw_angle_limit") for i in smap.ids])
        return cw, ccw

    def summary(self) -> list[dict[str, object]]:
        keys = ("torque_limit", "max_torque", "cw_angle_limit", "ccw_angle_limit", "shutdown")
        out: list[dict[str, object]] = []
        for i, t in sorted(self.tables.items()):
            row: dict[str, object] = {"id": i, "voltage": t.voltage, "temperature": t.temperature}
            row["error"] = t.error
            row.update({k: t.word(k) if p.FIELDS[k].size == 2 else t.byte(k) for k in keys})
            out.append(row)
        return out

    def raise_if_unfit(self, port: str) -> None:
        if not self.problems:
            return
        more = len(self.problems) - 1
        rest = f" (and {more} more problem(s): stance robot check --port {port})" if more else ""
        raise HealthError(f"health check: {self.problems[0]}{rest}; nothing was moved")


def read_tables(bus: Bus, smap: ServoMap) -> dict[int, ServoTable]:
    """One READ 0+50 per servo (one retry of a corrupt or missing reply); silent ones listed."""
    tables, missing = {}, []
    for c in smap.channels:
        try:
            data, error = retry_once(partial(bus.read_table, c.id))
        except ServoFault as exc:
            if exc.kind not in ("silent", "corrupt"):
                raise
            missing.append(f"{smap.label(c.id)}{'' if exc.kind == 'silent' else ' (corrupt)'}")
            continue
        tables[c.id] = ServoTable(c.id, data, error)
    if missing:
        raise HardwareError(
            f"{len(missing)} servo(s) do not answer: {', '.join(missing)}; check cables, "
            f"power and IDs (stance robot scan --port {bus.path})"
        )
    return tables


def retry_once(read: Callable[[], tuple[bytes, int]]) -> tuple[bytes, int]:
    """A READ, repeated once if its reply was missing or corrupt (worn cables do that)."""
    try:
        return read()
    except ServoFault as exc:
        if exc.kind not in ("silent", "corrupt"):
            raise
    return read()


def check_tables(
    tables: dict[int, ServoTable], smap: ServoMap, safety: ServoSafety
) -> list[Problem]:
    """Every problem of every servo, in the servo map's order."""
    out: list[Problem] = []
    expected = p.MODEL_NUMBERS.get(smap.model)
    lo_ticks, hi_ticks = smap.tick_bounds()
    min_torque = int(np.ceil(safety.min_torque_fraction * 1023))
    for j, c in enumerate(smap.channels):
        t = tables[c.id]
        label = smap.label(c.id)

        def bad(register: str, message: str, label: str = label, sid: int = c.id) -> None:
            out.append(Problem(sid, label, register, message))

        if expected is not None and t.word("model_number") != expected:
            bad(
                "Model Number (0)",
                f"is {t.word('model_number')}; valid: {expected} ({smap.model}, the robot "
                "file's servo_bus.model)",
            )
        if t.error:
            bad("status", f"reports {p.describe_error(t.error)}; valid: no error bit")
        for name, addr in (("max_torque", 14), ("torque_limit", 34)):
            if t.word(name) < min_torque:
                hint = (
                    "an Alarm Shutdown sets it to 0: find the cause, then "
                    "stance robot check --restore-torque-limit"
                    if name == "torque_limit"
                    else "an EEPROM value: set it with a Dynamixel tool"
                )
                bad(
                    f"{name.replace('_', ' ').title()} ({addr})",
                    f"is {t.word(name)}; valid: {min_torque}..1023 (servo_safety."
                    f"min_torque_fraction = {safety.min_torque_fraction:g}; {hint})",
                )
        cw, ccw = t.word("cw_angle_limit"), t.word("ccw_angle_limit")
        if cw == 0 and ccw == 0:
            bad(
                "CW/CCW Angle Limit (6/8)",
                "are 0/0: wheel mode, the servo would spin; valid: position mode with "
                f"CW <= {lo_ticks[j]} and CCW >= {hi_ticks[j]}",
            )
        else:
            if cw > lo_ticks[j]:
                bad(
                    "CW Angle Limit (6)",
                    f"is {cw}, narrower than the robot file's limits of {c.joint} (tick "
                    f"{lo_ticks[j]}); valid: 0..{lo_ticks[j]}",
                )
            if ccw < hi_ticks[j]:
                bad(
                    "CCW Angle Limit (8)",
                    f"is {ccw}, narrower than the robot file's limits of {c.joint} (tick "
                    f"{hi_ticks[j]}); valid: {hi_ticks[j]}..1023",
                )
        if t.temperature >= safety.max_temperature:
            bad(
                "Present Temperature (43)",
                f"is {t.temperature} deg C; valid: below {safety.max_temperature:g} deg C "
                "(servo_safety.max_temperature); let it cool",
            )
        if t.voltage < safety.min_voltage:
            bad(
                "Present Voltage (42)",
                f"is {t.voltage:.1f} V; valid: at least {safety.min_voltage:g} V "
                "(servo_safety.min_voltage; the AX-12A cuts out below 6 V); charge the battery",
            )
        out.extend(_own_alarm_problems(t, smap, safety, label))
        if t.byte("shutdown") & SHUTDOWN_REQUIRED != SHUTDOWN_REQUIRED:
            bad(
                "Alarm Shutdown (18)",
                f"is 0x{t.byte('shutdown'):02X}; valid: overload (0x20) and overheating (0x04) "
                "set, as the factory's 0x24 (else the servo burns instead of protecting itself)",
            )
        if t.byte("status_return_level") != 2:
            bad(
                "Status Return Level (16)",
                f"is {t.byte('status_return_level')}; valid: 2 (every instruction answered)",
            )
    return out


def _own_alarm_problems(
    t: ServoTable, smap: ServoMap, safety: ServoSafety, label: str
) -> list[Problem]:
    """The EEPROM limits at which the servo's own alarm fires, against ``[servo_safety]``.

    Temperature Limit (11) in max_temperature..max_temperature_limit: lower, the servo cuts
    out before the watch stops the play; higher (up to 150), it protects nothing. Min Voltage
    Limit (12) in min_voltage_limit..min_voltage and Max Voltage Limit (13) in the supply
    voltage..max_voltage_limit: outside, an under- or over-voltage raises no alarm.
    """
    out = []
    checks = (
        ("Temperature Limit (11)", t.byte("temperature_limit"), 1.0, "deg C",
         math.ceil(safety.max_temperature), math.floor(safety.max_temperature_limit),
         "servo_safety.max_temperature .. max_temperature_limit"),
        ("Min Voltage Limit (12)", t.byte("min_voltage_limit"), 0.1, "V",
         math.ceil(safety.min_voltage_limit * 10 - 1e-9), math.floor(safety.min_voltage * 10 + 1e-9),
         "servo_safety.min_voltage_limit .. min_voltage"),
        ("Max Voltage Limit (13)", t.byte("max_voltage_limit"), 0.1, "V",
         math.ceil(smap.supply_voltage * 10 - 1e-9),
         math.floor(safety.max_voltage_limit * 10 + 1e-9),
         "servo_bus.supply_voltage .. servo_safety.max_voltage_limit"),
    )  # fmt: skip
    for register, raw, unit, name, lo, hi, where in checks:
        if not lo <= raw <= hi:
            out.append(Problem(t.id, label, register, (
                f"is {raw * unit:g} {name} ({raw}); valid: {lo * unit:g}..{hi * unit:g} {name} "
                f"({where}; the servo's own alarm: AX-12A factory 70 deg C, 6.0..14.0 V; "
                "set it with a Dynamixel tool)"
            )))  # fmt: skip
    return out


def health_check(bus: Bus, smap: ServoMap, safety: ServoSafety) -> HealthReport:
    """Read every table and list every problem; sets the bus's reply timeout to the slowest."""
    report = HealthReport(tables=read_tables(bus, smap))
    report.problems = check_tables(report.tables, smap, safety)
    bus.set_return_delay_assumed(report.return_delay)
    return report


RESTORE_SPEED = 0.3  # [rad/s] Moving Speed left on a restored servo (teach's hold speed)


def restore_torque_limits(
    bus: Bus, report: HealthReport, smap: ServoMap, safety: ServoSafety
) -> list[str]:
    """Torque Limit = Max Torque on servos whose limit is too low and that report no error.

    Moves nothing: a servo that an alarm left limp still has Torque Enable 1 and its old
    Goal Position (and maybe Moving Speed 0, no limit), so restoring its torque alone would
    drive it there. First torque off (read back), then Goal Position = Present Position
    (clipped into the servo's own angle limits) at ``RESTORE_SPEED`` and torque off again
    (a Goal Position WRITE may turn an AX servo's torque on), and only then the Torque
    Limit. The servo stays limp where it is; ``play`` or ``goto`` ramps it from there.
    """
    done = []
    min_torque = int(np.ceil(safety.min_torque_fraction * 1023))
    speed = int(smap.speed_units(np.array([RESTORE_SPEED]))[0])
    for c in smap.channels:
        t = report.tables[c.id]
        if t.word("torque_limit") >= min_torque or t.error or t.word("max_torque") < min_torque:
            continue
        bus.set_torque([c.id], False)  # first: a limit above 0 but low still drives it
        present = bus.read_word(c.id, p.ADDR_PRESENT)
        cw, ccw = t.word("cw_angle_limit"), t.word("ccw_angle_limit")
        goal = int(np.clip(present, cw, ccw))
        how = "first torque off (wheel mode: no goal written)"
        if cw or ccw:  # not wheel mode, where Moving Speed is a spin
            data = goal.to_bytes(2, "little") + speed.to_bytes(2, "little")
            bus.write(c.id, p.ADDR_GOAL, data)
            bus.set_torque([c.id], False)  # a Goal Position WRITE may turn an AX's torque on
            how = (
                f"first torque off and Goal Position = Present Position (tick {goal}) at "
                f"{RESTORE_SPEED:g} rad/s"
            )
        value = t.word("max_torque")
        bus.write(c.id, p.ADDR_TORQUE_LIMIT, value.to_bytes(2, "little"))
        back = bus.read_word(c.id, p.ADDR_TORQUE_LIMIT)
        done.append(
            f"{smap.label(c.id)}: Torque Limit {t.word('torque_limit')} -> {back}; {how}: "
            "nothing moved, the servo stays limp where it is"
        )
    return done


def format_report(report: HealthReport, smap: ServoMap) -> str:
    """The table ``stance robot check`` prints."""
    lines = [
        f"{'ID':>3}  {'joint':<18} {'V':>5} {'C':>4} {'torque':>6} {'max':>5} "
        f"{'CW':>5} {'CCW':>5} {'shutdown':>8} {'level':>5} {'delay':>6}  status"
    ]
    for c in smap.channels:
        t = report.tables[c.id]
        shutdown = f"0x{t.byte('shutdown'):02X}"
        lines.append(
            f"{c.id:>3}  {c.joint:<18} {t.voltage:>5.1f} {t.temperature:>4d} "
            f"{t.word('torque_limit'):>6d} {t.word('max_torque'):>5d} "
            f"{t.word('cw_angle_limit'):>5d} {t.word('ccw_angle_limit'):>5d} "
            f"{shutdown:>8} {t.byte('status_return_level'):>5d} "
            f"{t.return_delay * 1e6:>5.0f}u  "
            f"{', '.join(p.decode_error(t.error)) or 'ok'}"
        )
    return "\n".join(lines)
