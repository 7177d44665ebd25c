"""Joint angles [rad] <-> servo positions [tick], from the robot file.

``q = sign * (tick - zero) * resolution`` (``shared/data/bioloid.md``), with the
resolution of the robot file's ``[servo_bus]`` (AX-12A: 300/1023 deg per tick).
Ticks exist only inside :mod:`stance.hardware`; everything outside speaks radians.

The limits a motion is checked against are the joint limits of the robot file
intersected with what the servo can reach (``tick_min..tick_max``), so a file
that the joint limits allow but the servo cannot execute is rejected, not
clamped. The velocity limit is the smaller of the joint's ``velocity`` and the
servo's no-load speed scaled to the supply voltage; motions are checked
against the *loaded* limit, that speed x ``servo_safety.loaded_speed_fraction``
of the robot file (a servo carrying the robot is slower than at no load: on
its linear speed-torque line, 70 % of the no-load speed is left at 30 % of
stall torque).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from stance import servo as servo_model
from stance.errors import DescriptionError
from stance.model.description import RobotDescription


@dataclass(frozen=True)
class ServoChannel:
    """One actuated joint: where it sits on the bus and what it may do."""

    joint: str
    column: int  # index of the joint in the robot file's joint order
    id: int
    zero: int  # [tick] the tick at q = 0
    sign: int  # +1 or -1
    lower: float  # [rad] effective lower limit
    upper: float  # [rad] effective upper limit
    lower_by: str  # "joint limit" or "servo range": which bound is active
    upper_by: str
    velocity: float  # [rad/s] effective speed limit (caps Moving Speed)
    velocity_loaded: float  # [rad/s] the limit motions are checked against (derated for load)


@dataclass(frozen=True)
class ServoMap:
    """All servos of a robot, in the robot file's joint order."""

    robot: str
    source: str
    model: str
    baudrate: int  # [bit/s]
    resolution: float  # [rad/tick]
    tick_min: int
    tick_max: int
    speed_unit: float  # [rad/s] per unit of Moving Speed
    max_speed: float  # [rad/s] servo no-load speed at the supply voltage
    loaded_speed_fraction: float  # of max_speed, for the speed check
    joint_names: tuple[str, ...]  # every joint of the robot file, in order
    channels: tuple[ServoChannel, ...]
    supply_voltage: float = 12.0  # [V] the robot file's servo_bus.supply_voltage

    @classmethod
    def from_description(cls, desc: RobotDescription) -> ServoMap:
        """Build the map; a robot file without ``[servo_bus]``/``[servos]`` is an error."""
        bus = desc.servo_bus
        if bus is None or not desc.servos:
            raise DescriptionError(
                f"{desc.source}: servos: missing (the hardware commands need a [servo_bus] "
                "table and a [servos] table mapping joints to IDs)"
            )
        res = bus.resolution
        rpm = 2.0 * math.pi / 60.0  # [rad/s] per rpm
        # the one servo model's speeds (stance.servo): what plans and simulations are bounded by
        max_speed = servo_model.ServoParams.from_bus(bus).no_load_speed
        loaded = servo_model.loaded_speed(desc)
        derate = desc.servo_safety.loaded_speed_fraction
        channels = []
        for col, joint in enumerate(desc.joints):
            servo = desc.servos.get(joint.name)
            if servo is None:
                continue
            ends = sorted(servo.sign * (t - servo.zero) * res for t in (bus.tick_min, bus.tick_max))
            lower, lower_by = max((joint.lower, "joint limit"), (ends[0], "servo range"))
            upper, upper_by = min((joint.upper, "joint limit"), (ends[1], "servo range"))
            if lower >= upper:
                raise DescriptionError(
                    f"{desc.source}: servos.{joint.name}: the joint limits "
                    f"[{joint.lower}, {joint.upper}] rad lie outside the servo's range "
                    f"[{ends[0]:.4f}, {ends[1]:.4f}] rad (check zero and sign)"
                )
            channels.append(
                ServoChannel(
                    joint=joint.name,
                    column=col,
                    id=servo.id,
                    zero=servo.zero,
                    sign=servo.sign,
                    lower=lower,
                    upper=upper,
                    lower_by=lower_by,
                    upper_by=upper_by,
                    velocity=min(joint.velocity, max_speed),
                    velocity_loaded=float(loaded[col]),
                )
            )
        return cls(
            robot=desc.name,
            source=desc.source,
            model=bus.model,
            baudrate=bus.baudrate,
            resolution=res,
            tick_min=bus.tick_min,
            tick_max=bus.tick_max,
            speed_unit=bus.moving_speed_unit_rpm * rpm,
            max_speed=max_speed,
            loaded_speed_fraction=derate,
            joint_names=tuple(desc.joint_names),
            channels=tuple(channels),
            supply_voltage=bus.supply_voltage,
        )

    def at_baudrate(self, baudrate: int | None) -> ServoMap:
        """The same map on a bus at ``baudrate`` (``--baudrate``; None: the robot file's)."""
        if baudrate is None or baudrate == self.baudrate:
            return self
        return dataclasses.replace(self, baudrate=int(baudrate))

    # ------------------------------------------------------------------ lookup
    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(c.id for c in self.channels)

    @property
    def columns(self) -> np.ndarray:
        """Indices of the servo joints in the robot's joint order.  (m,)"""
        return np.array([c.column for c in self.channels], dtype=int)

    def by_id(self, servo_id: int) -> ServoChannel:
        for c in self.channels:
            if c.id == servo_id:
                return c
        raise KeyError(servo_id)

    def label(self, servo_id: int) -> str:
        """``'servo ID 13 (r_knee)'`` for messages."""
        try:
            return f"servo ID {servo_id} ({self.by_id(servo_id).joint})"
        except KeyError:
            return f"servo ID {servo_id}"

    def names_by_id(self) -> dict[int, str]:
        return {c.id: c.joint for c in self.channels}

    @property
    def lower(self) -> np.ndarray:
        """Effective lower limits [rad].  (m,)"""
        return np.array([c.lower for c in self.channels])

    @property
    def upper(self) -> np.ndarray:
        """Effective upper limits [rad].  (m,)"""
        return np.array([c.upper for c in self.channels])

    @property
    def velocity(self) -> np.ndarray:
        """Effective speed limits [rad/s].  (m,)"""
        return np.array([c.velocity for c in self.channels])

    @property
    def velocity_loaded(self) -> np.ndarray:
        """Speed limits the motions are checked against [rad/s] (derated for load).  (m,)"""
        return np.array([c.velocity_loaded for c in self.channels])

    def tick_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The lowest and highest goal tick of each servo within its effective limits.  (m,) x 2"""
        a = self.goal_ticks(self.lower)
        b = self.goal_ticks(self.upper)
        return np.minimum(a, b), np.maximum(a, b)

    # ------------------------------------------------------------------ conversions
    def to_ticks(self, q: np.ndarray) -> np.ndarray:
        """Servo joint angles [rad] -> goal ticks (rounded).  (..., m) -> (..., m) int"""
        zero = np.array([c.zero for c in self.channels])
        sign = np.array([c.sign for c in self.channels])
        ticks = np.rint(zero + sign * np.asarray(q, dtype=float) / self.resolution).astype(int)
        return ticks

    def goal_ticks(self, q: np.ndarray) -> np.ndarray:
        """Goal ticks for angles within the limits: rounded, but never outside the limits.

        Rounding may put a limit angle half a tick beyond it; such a tick moves
        one step inward.  (..., m) [rad] -> (..., m) int
        """
        ticks = self.to_ticks(q)
        sign = np.array([c.sign for c in self.channels])
        q_back = self.to_rad(ticks)
        ticks = ticks + np.where(q_back > self.upper + 1e-12, -sign, 0)
        ticks = ticks + np.where(q_back < self.lower - 1e-12, sign, 0)
        return ticks

    def to_rad(self, ticks: np.ndarray) -> np.ndarray:
        """Servo ticks -> joint angles [rad].  (..., m) -> (..., m)"""
        zero = np.array([c.zero for c in self.channels])
        sign = np.array([c.sign for c in self.channels])
        return sign * (np.asarray(ticks, dtype=float) - zero) * self.resolution

    def angle(self, servo_id: int, tick: int) -> float:
        """One servo's tick -> its joint angle [rad]."""
        c = self.by_id(servo_id)
        return c.sign * (tick - c.zero) * self.resolution

    def speed_units(self, speed: np.ndarray) -> np.ndarray:
        """Joint speeds [rad/s] -> Moving Speed units, rounded up, in 1..1023.

        Never 0: on an AX servo 0 means "no speed limit".  (..., m) -> (..., m) int
        """
        units = np.ceil(np.abs(np.asarray(speed, dtype=float)) / self.speed_unit - 1e-9)
        return np.clip(units, 1, 1023).astype(int)
