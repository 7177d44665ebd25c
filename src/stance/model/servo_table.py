"""The servo part of a robot file: the ``[servo_bus]`` table and the ``[servos]`` map.

``q [rad] = sign * (tick - zero) * resolution``; bus-wide parameters default to the AX-12A
(ROBOTIS e-manual). Every value is range-checked (:data:`stance.model.fields.RANGES`,
control-table registers by the e-manual's ranges).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from stance.model.fields import TableReader


@dataclass(frozen=True)
class Servo:
    """Where a joint's servo sits on the bus: q [rad] = sign * (tick - zero) * resolution."""

    id: int
    zero: int
    sign: int


@dataclass(frozen=True)
class ServoBus:
    """Bus-wide servo parameters (AX-12A defaults)."""

    model: str = "AX-12A"
    protocol: float = 1.0
    baudrate: int = 1_000_000  # [bit/s]
    resolution_deg: float = 300.0 / 1023.0  # [deg/tick]
    tick_min: int = 0
    tick_max: int = 1023
    stall_torque: float = 1.5  # [N m] at nominal_voltage
    nominal_voltage: float = 12.0  # [V]
    supply_voltage: float = 12.0  # [V]
    no_load_speed_rpm: float = 59.0
    moving_speed_unit_rpm: float = 0.111
    gear_ratio: float = 254.0
    # Servo actuation (stance.servo): control-table values and gearbox parameters.
    compliance_margin: int = 1  # [tick] no torque within this error (addresses 26, 27)
    compliance_slope: int = 32  # [tick] torque ramps over this error beyond the margin (28, 29)
    punch: int = 32  # [1/1023 of max torque] torque at the margin's edge (48)
    torque_limit: int = 1023  # [1/1023 of max torque] (34)
    moving_speed: int = 0  # [moving_speed_unit_rpm] 0 = no speed control (32)
    armature: float = 0.0  # [kg m^2] reflected rotor + gear inertia at the joint
    friction: float = 0.0  # [N m] Coulomb friction of the gearbox at the joint
    backlash: float = 0.0  # [rad] the gear train's play at the output (stance.servo.Backlash)
    # The bus as robot play will find it (the rate a simulated walk's goals arrive at).
    # Continuous load: "Stable motions are possible with robots designed for loads with 1/5
    # or less of the stall torque" (ROBOTIS e-manual, AX-12A); a walk reports its RMS torque
    # against this share of the stall torque at the supply voltage.
    continuous_torque_fraction: float = 0.2
    return_delay_us: float = 500.0  # [us] Return Delay Time (5) of the servos: factory 250 x 2
    latency_ms: float = 0.0  # [ms] the adapter's latency timer (0: a UART or a pseudo-terminal)

    @property
    def resolution(self) -> float:
        """[rad/tick]"""
        return math.radians(self.resolution_deg)


_BUS_RANGES = {  # [servo_bus] key -> RANGES entry
    "protocol": "protocol",
    "baudrate": "baudrate",
    "resolution_deg": "resolution_deg",
    "tick_min": "tick",
    "tick_max": "tick",
    "stall_torque": "stall_torque",
    "nominal_voltage": "voltage",
    "supply_voltage": "voltage",
    "no_load_speed_rpm": "rpm",
    "moving_speed_unit_rpm": "rpm",
    "gear_ratio": "gear_ratio",
    "armature": "armature",
    "friction": "friction",
    "backlash": "backlash",
    "continuous_torque_fraction": "fraction",
    "return_delay_us": "return_delay_us",
    "latency_ms": "latency_ms",
}
_SERVO_REGISTERS = {  # control-table values: valid range (AX-12A e-manual)
    "compliance_margin": (0, 255),
    "compliance_slope": (0, 254),
    "punch": (0, 1023),
    "torque_limit": (0, 1023),
    "moving_speed": (0, 1023),
}


def _register(r: TableReader, k: str) -> int:
    v = r.integer(k)
    lo, hi = _SERVO_REGISTERS[k]
    if not lo <= v <= hi:
        r.fail(r.key(k), f"got {v}; valid: {lo}..{hi} (control-table units)")
    return v


def parse_servos(
    top: TableReader, joint_names: list[str], source: str
) -> tuple[ServoBus | None, dict[str, Servo]]:
    servo_bus = None
    if top.has("servo_bus"):
        r = TableReader(top.get("servo_bus"), "servo_bus", source)
        fields = ServoBus.__dataclass_fields__
        r.check_keys(set(fields))
        kw: dict[str, Any] = {}
        for k in fields:
            if r.has(k):
                if k == "model":
                    kw[k] = r.name(k)
                elif k in ("baudrate", "tick_min", "tick_max"):
                    kw[k] = r.integer(k, range_=_BUS_RANGES[k])
                elif k in _SERVO_REGISTERS:
                    kw[k] = _register(r, k)
                else:
                    kw[k] = r.number(k, range_=_BUS_RANGES[k])
        servo_bus = ServoBus(**kw)
        if servo_bus.tick_min >= servo_bus.tick_max:
            r.fail("servo_bus.tick_max", "must be > tick_min")
    servos: dict[str, Servo] = {}
    table = TableReader(top.get("servos", {}), "servos", source).table
    if table and servo_bus is None:
        top.fail("servo_bus", "missing ([servos] needs a [servo_bus] table)")
    names = set(joint_names)
    ids: dict[int, str] = {}
    for jn, spec in table.items():
        r = TableReader(spec, f"servos.{jn}", source)
        if jn not in names:
            r.fail(f"servos.{jn}", "unknown joint (valid: a joint name)")
        r.check_keys({"id", "zero", "sign"})
        sid, zero, sign = r.integer("id"), r.integer("zero"), r.integer("sign")
        if not 0 <= sid <= 253:
            r.fail(r.key("id"), f"got {sid}; valid: 0..253 (254 is broadcast)")
        if sid in ids:
            r.fail(r.key("id"), f"ID {sid} already used by {ids[sid]!r}")
        ids[sid] = jn
        assert servo_bus is not None
        if not servo_bus.tick_min <= zero <= servo_bus.tick_max:
            r.fail(r.key("zero"), f"got {zero}; valid: {servo_bus.tick_min}..{servo_bus.tick_max}")
        if sign not in (-1, 1):
            r.fail(r.key("sign"), f"got {sign}; valid: -1 or 1")
        servos[jn] = Servo(sid, zero, sign)
    return servo_bus, servos


@dataclass(frozen=True)
class ServoSafety:
    """Limits the hardware commands enforce before and during play (docs/hardware.md)."""

    min_voltage: float = 7.0  # [V] supply below this is refused (the AX-12A cuts out below 6 V)
    max_temperature: float = 65.0  # [deg C] refused/stopped at or above (AX-12A shutdown: 70)
    min_torque_fraction: float = 0.5  # Max Torque (14) and Torque Limit (34) >= this x 1023
    loaded_speed_fraction: float = 0.7  # the speed check uses this x the no-load speed
    max_load_fraction: float = 0.9  # Present Load (40) above this x max torque stops a play
    tracking_bound: float = 0.2  # [rad] present position farther than this from the goals stops
    # the servo's own alarms (EEPROM), so its protection is on (AX-12A factory: 70 C, 6.0-14.0 V)
    max_temperature_limit: float = 80.0  # [deg C] Temperature Limit (11) max_temperature..this
    min_voltage_limit: float = 6.0  # [V] Min Voltage Limit (12) this..min_voltage
    max_voltage_limit: float = 14.0  # [V] Max Voltage Limit (13) supply voltage..this


def parse_servo_safety(top: TableReader, source: str) -> ServoSafety:
    """``[servo_safety]``: every key optional, positive; fractions at most 1."""
    if not top.has("servo_safety"):
        return ServoSafety()
    r = TableReader(top.get("servo_safety"), "servo_safety", source)
    fields = ServoSafety.__dataclass_fields__
    r.check_keys(set(fields))
    kw = {k: r.number(k, positive=True) for k in fields if r.has(k)}
    for k, v in kw.items():
        if k.endswith("_fraction") and v > 1.0:
            r.fail(r.key(k), f"got {v}; valid: a fraction in (0, 1]")
    out = ServoSafety(**kw)
    for low, high in (
        ("max_temperature", "max_temperature_limit"),
        ("min_voltage_limit", "min_voltage"),
        ("min_voltage", "max_voltage_limit"),
    ):
        if getattr(out, low) > getattr(out, high):
            r.fail(
                r.key(high if r.has(high) else low),
                f"{low} = {getattr(out, low):g} is above {high} = {getattr(out, high):g}; "
                f"valid: {low} <= {high}",
            )
    return out
