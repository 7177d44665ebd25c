"""AX-12A position servos: the compliance law, the motor's torque-speed line, the gearbox.

``--actuation servo`` drives every joint like an AX-12A that tracks goal positions
(the kinematic controller's joint trajectory, ``joint_trajectory.csv``). Per joint,
at the output shaft::

    e     = round(setpoint / res) - round(q / res)               error [tick]
    u(e)  = 0                                      |e| <= margin
          = sign(e) min(L, P + (L - P) (|e| - margin) / slope)   beyond the margin
    tau   = tau_s(V) u(e)  -  K_emf qdot  -  D qdot  -  friction
    tau_s(V) = stall_torque V / V_nominal,   omega_0(V) = no_load_speed V / V_nominal
    K_emf + D = stall_torque / no_load_speed     (the datasheet's torque-speed line)

* ``margin``, ``slope``, ``P = punch / 1023`` and ``L = torque_limit / 1023`` are the
  control table's compliance margin, compliance slope (the servo uses only 2, 4, ...,
  128, see :func:`representative_slope`), punch and torque limit (AX-12A e-manual:
  the torque is zero within the margin, jumps to the punch at its edge and ramps to
  the limit over the slope). Goal and present position are whole ticks.
* The motor is a voltage-driven DC motor: the drive ``u`` is a PWM fraction, the
  stall torque and no-load speed scale with the supply voltage (the paper: 9 V, so
  1.125 N m and 4.63 rad/s), and the back-EMF is a viscous torque ``K_emf qdot``.
  ``K_emf`` is chosen so that, with the joint's own viscous friction ``D`` (the
  paper's 0.1 N m s/rad), the servo's torque-speed line is the datasheet's; it does
  not depend on the voltage. Both viscous terms are integrated implicitly (they are
  joint damping in the models, see :func:`servo_description`), the drive explicitly.
  Unloaded, a servo therefore never turns faster than ``L omega_0(V)``.
* Moving Speed (non-zero) limits how fast the set-point follows the goal (a profile,
  :func:`advance_setpoint`); 0 means no speed control, as on the servo.
* The gearbox adds a reflected inertia ``armature`` and a Coulomb ``friction`` to every
  joint (robot file ``[servo_bus]``; 0 when absent; the Bioloid's friction is an estimate,
  its armature 0: docs/physics.md, "Gearbox values").
* The gear train's play (``backlash``, 0 when absent; the Bioloid's 0: not measured)
  delays the torque after each reversal of the drive (:class:`Backlash`).

Assumptions (not from ROBOTIS): the H-bridge always conducts (inside the margin the
motor is short-circuited, so the back-EMF still brakes); the compliance law runs at the
simulation step; no current limit besides the torque limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from stance.errors import DescriptionError
from stance.model.build import RobotModel
from stance.model.description import ServoBus
from stance.model.info import RobotInfo

FULL_SCALE = 1023.0  # punch and torque limit are fractions of this


def representative_slope(value: int) -> int:
    """The compliance slope the AX-12A actually uses: 0-3 -> 2, 4-7 -> 4, ..., 128-254 -> 128."""
    if value < 4:
        return 2
    return min(1 << (int(value).bit_length() - 1), 128)


@dataclass(frozen=True)
class ServoParams:
    """One bus of identical servos, in SI units at the output shaft."""

    stall_torque: float  # [N m] at the supply voltage
    no_load_speed: float  # [rad/s] at the supply voltage
    resolution: float  # [rad/tick]
    margin: int  # [tick]
    slope: int  # [tick] representative value
    punch: float  # [-] fraction of the stall torque
    torque_limit: float  # [-] fraction of the stall torque
    moving_speed: float  # [rad/s]; inf: no speed control
    armature: float  # [kg m^2]
    friction: float  # [N m]
    line_damping: float  # [N m s/rad] stall torque / no-load speed (voltage independent)
    backlash: float = 0.0  # [rad] the gear train's play at the output

    @classmethod
    def from_bus(cls, bus: ServoBus) -> ServoParams:
        volt = bus.supply_voltage / bus.nominal_voltage
        rpm = 2.0 * math.pi / 60.0  # [rad/s per rpm]
        no_load = bus.no_load_speed_rpm * rpm
        speed = bus.moving_speed * bus.moving_speed_unit_rpm * rpm
        return cls(
            stall_torque=bus.stall_torque * volt,
            no_load_speed=no_load * volt,
            resolution=bus.resolution,
            margin=bus.compliance_margin,
            slope=representative_slope(bus.compliance_slope),
            punch=bus.punch / FULL_SCALE,
            torque_limit=bus.torque_limit / FULL_SCALE,
            moving_speed=speed if speed > 0 else math.inf,
            armature=bus.armature,
            friction=bus.friction,
            line_damping=bus.stall_torque / no_load,
            backlash=bus.backlash,
        )

    @property
    def max_torque(self) -> float:
        """The drive's saturation, ``L tau_s(V)`` [N m]."""
        return self.torque_limit * self.stall_torque

    @property
    def max_speed(self) -> float:
        """Unloaded top speed ``L omega_0(V)`` [rad/s] (the drive balanced by the line)."""
        return self.torque_limit * self.no_load_speed


def params_of(desc: RobotInfo) -> ServoParams:
    """The servo parameters of a robot file; a DescriptionError if it has no ``[servo_bus]``."""
    if desc.servo_bus is None:
        raise DescriptionError(
            f"{desc.source}: servo_bus: missing (servo actuation needs a [servo_bus] table; "
            "valid: the AX-12A keys of robots/bioloid.toml)"
        )
    return ServoParams.from_bus(desc.servo_bus)


def error_ticks(setpoint: np.ndarray, q: np.ndarray, resolution: float) -> np.ndarray:
    """Goal minus present position in whole ticks, as the servo sees them.  (n,)"""
    return np.rint(np.asarray(setpoint) / resolution) - np.rint(np.asarray(q) / resolution)


def compliance_duty(error: np.ndarray, p: ServoParams) -> np.ndarray:
    """The compliance law ``u(e)`` in [-L, L] for errors [tick] (see the module docstring)."""
    e = np.asarray(error, dtype=float)
    a = np.abs(e)
    lim = p.torque_limit
    punch = min(p.punch, lim)
    ramp = punch + (lim - punch) * (a - p.margin) / p.slope
    return np.where(a <= p.margin, 0.0, np.sign(e) * np.minimum(lim, ramp))


def goal_offset(torque: np.ndarray, p: ServoParams) -> np.ndarray:
    """The goal-minus-position error [rad] at which the compliance law drives ``torque``
    [N m] (n,): ``u(e)`` inverted, ``|e| = margin + slope (|u| - P) / (L - P)`` ticks for
    ``|u| = |torque| / tau_s`` clipped to L, at least half a tick beyond the margin. Below
    the punch the law has no inverse (it jumps from 0 to P at the margin's edge): there the
    error grows in proportion, ``(margin + 1/2) |u| / P`` ticks, so that the feedforward is
    continuous in the torque (whole ticks then drive 0 or P, P on average where more of
    the error lies beyond the margin). The feedforward a position servo needs to give a
    planned torque (issue 13)."""
    lim = p.torque_limit
    punch = min(p.punch, lim)
    u = np.clip(np.asarray(torque, dtype=float) / p.stall_torque, -lim, lim)
    a = np.abs(u)
    beyond = p.slope * np.maximum(a - punch, 0.0) / max(lim - punch, 1e-12)
    low = (p.margin + 0.5) * a / max(punch, 1e-12)
    ticks = np.where(a < punch, low, p.margin + np.maximum(beyond, 0.5))
    return np.sign(u) * ticks * p.resolution


def drive_torque(error: np.ndarray, p: ServoParams) -> np.ndarray:
    """``tau_s(V) u(e)`` [N m] for errors [tick].  (n,)"""
    return p.stall_torque * compliance_duty(error, p)


def emf_damping(p: ServoParams, joint_damping: np.ndarray) -> np.ndarray:
    """``K_emf = stall / no_load - D`` per joint [N m s/rad], at least 0.  (n,)"""
    return np.maximum(p.line_damping - np.asarray(joint_damping, dtype=float), 0.0)


def advance_setpoint(
    setpoint: np.ndarray,
    goal: np.ndarray,
    p: ServoParams,
    dt: float,
    speed: np.ndarray | None = None,
) -> np.ndarray:
    """Move the set-point towards the goal by at most ``moving_speed dt`` [rad]: the robot
    file's Moving Speed, or ``speed`` (n,) [rad/s] where given (what a player writes with
    each goal; inf: no speed control).  (n,)"""
    if speed is None:
        if math.isinf(p.moving_speed):
            return np.array(goal, dtype=float)
        speed = np.full(len(setpoint), p.moving_speed)
    step = np.asarray(speed, dtype=float) * dt
    moved = setpoint + np.clip(np.asarray(goal) - setpoint, -step, step)
    return np.where(np.isinf(step), goal, moved)


def coulomb_friction(
    omega: np.ndarray, friction: float, inertia: np.ndarray, dt: float
) -> np.ndarray:
    """Dry friction ``-friction sign(omega)`` [N m], but never more than stops the joint
    within one step (``inertia |omega| / dt``), so that it cannot reverse it.  (n,)"""
    if friction <= 0:
        return np.zeros_like(np.asarray(omega, dtype=float))
    stop = np.asarray(inertia) * np.asarray(omega) / dt
    return -np.clip(stop, -friction, friction)


def servo_description(desc: Any) -> Any:
    """The robot (a frozen description of either source, :class:`~stance.model.info.RobotInfo`)
    with its servos' gearbox and back-EMF in the joints: armature + the bus' armature,
    damping + ``K_emf`` (so that both engines integrate them implicitly)."""
    p = params_of(desc)
    joints = tuple(
        replace(j, armature=j.armature + p.armature, damping=j.damping + float(k))
        for j, k in zip(
            desc.joints, emf_damping(p, np.array([j.damping for j in desc.joints])), strict=True
        )
    )
    return replace(desc, joints=joints)


def servo_robot(robot: RobotModel) -> RobotModel:
    """A RobotModel of :func:`servo_description` (same kinematics and inertias)."""
    return RobotModel(servo_description(robot.description))


class Backlash:
    """The gear train's play (``[servo_bus] backlash`` [rad] at the output): when the drive
    reverses, the motor first turns through the play, unloaded, at ``|u|`` x its no-load
    speed, and no torque reaches the joint until it has (a dead time of ``backlash / (|u|
    omega_0)``, 1.7 ms for 0.008 rad at full drive and 9 V). The first drive finds the gears
    engaged. Assumptions: the rotor's inertia is neglected while it crosses; the potentiometer
    is on the output, so the compliance law sees the joint, not the motor."""

    def __init__(self, n: int, params: ServoParams):
        self.params = params
        self.sign = np.zeros(n)  # the direction the gears are engaged in (0: not yet)
        self.gap = np.zeros(n)  # [rad] play left to cross

    def __call__(self, drive: np.ndarray, dt: float) -> np.ndarray:
        """The torque [N m] that reaches the joints for ``drive`` (n,) this step."""
        p = self.params
        if p.backlash <= 0:
            return drive
        s = np.sign(drive)
        reversed_ = (s != 0) & (s != self.sign)
        self.gap[reversed_ & (self.sign != 0)] = p.backlash
        self.sign[reversed_] = s[reversed_]
        crossing = self.gap > 0
        self.gap[crossing] -= np.abs(drive[crossing]) / p.stall_torque * p.no_load_speed * dt
        return np.where(crossing, 0.0, drive)


class ServoBank:
    """The servos of every joint: set-points and the gears' play (the state) and the
    compliance law."""

    def __init__(self, params: ServoParams, q0: np.ndarray):
        self.params = params
        self.setpoint = np.array(q0, dtype=float)  # [rad] (n,)
        self.backlash = Backlash(len(self.setpoint), params)

    def drive(
        self, goal: np.ndarray, q: np.ndarray, dt: float, speed: np.ndarray | None = None
    ) -> np.ndarray:
        """Advance the set-points towards ``goal`` [rad] (at ``speed`` (n,) [rad/s], else the
        robot file's Moving Speed) and return the drive torque ``tau_s u(e)`` [N m] at joint
        angles ``q`` [rad].  (n,)"""
        self.setpoint = advance_setpoint(self.setpoint, goal, self.params, dt, speed)
        err = error_ticks(self.setpoint, q, self.params.resolution)
        return self.backlash(drive_torque(err, self.params), dt)


def loaded_speed(desc: Any) -> np.ndarray:
    """The speed [rad/s] a servo joint may be asked for under load (n,): its velocity limit,
    or ``servo_safety.loaded_speed_fraction`` of the servo's no-load speed at the supply
    voltage (the AX-12A at 9 V: 0.7 x 4.63 = 3.24 rad/s), the smaller. What ``robot play``
    checks a file against (:class:`stance.hardware.servo_map.ServoMap`) and what a plan for
    servos is bounded by (the QP's joint speeds, less ``[qp] speed_margin``)."""
    p = params_of(desc)
    fraction = desc.servo_safety.loaded_speed_fraction
    return np.array([min(j.velocity, fraction * p.no_load_speed) for j in desc.joints])


def actuator_limits(robot: RobotModel) -> tuple[np.ndarray, np.ndarray, str]:
    """(torque (n,) [N m], speed (n,) [rad/s], where from) of the joints' actuators: the
    servos' stall torque and no-load speed at the supply voltage where the robot file has a
    ``[servo_bus]`` (the AX-12A at 9 V: 1.125 N m, 4.63 rad/s), else its effort and
    velocity limits."""
    desc = robot.description
    n = robot.n_joints
    bus = getattr(desc, "servo_bus", None)
    if bus is not None:
        p = params_of(desc)
        return (
            np.full(n, p.stall_torque),
            np.full(n, p.no_load_speed),
            f"servo stall torque and no-load speed at {bus.supply_voltage:g} V",
        )
    effort = np.array([j.effort for j in desc.joints], dtype=float)
    speed = np.array([j.velocity for j in desc.joints], dtype=float)
    return effort, speed, "the robot file's effort and velocity limits"
