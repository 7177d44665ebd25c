"""One emulated AX-12A: its 50-byte control table, motion, load, heat and alarms.

The bus around it (packets, timing, faults by goal count) is
:class:`stance.hardware.emulator.AxBusModel`. Behaviour follows the ROBOTIS
e-manual (``docs/en/dxl/ax/ax-12a.md``) unless marked *emulator choice*:

* Motion: with torque on and Torque Limit > 0, Present Position moves toward
  the goal at the Moving Speed (0 = the no-load speed at the supply voltage);
  no dynamics. After an alarm in the Alarm Shutdown mask, Torque Limit is 0:
  the servo still answers (and reads back Torque Enable 1) but does not move.
* Wheel mode (CW = CCW Angle Limit = 0): no position control; with torque on
  the horn turns at Moving Speed (bits 0-9, bit 10 = CW) and Present Position
  wraps around 0..1023 (*emulator choice*: the e-manual leaves the reading
  in the dead zone undefined).
* Present Load (40): the external load set on the servo (a fraction of full
  torque, signed, + = CCW), at most its Torque Limit; a blocked servo reads its
  whole Torque Limit in the direction of its goal error.
* Heat (*emulator choice*, a first-order model): the temperature relaxes with
  time constant ``THERMAL_TAU`` toward ``ambient + HEAT_RISE x load^2``, so a
  stalled servo overheats in minutes, an unloaded one stays at ambient.
* Supply: Present Voltage is the supply (the robot file's or ``--supply-voltage``);
  a fault can set one servo's reading.
* Faults on one servo: ``limp`` (no torque, no alarm: a broken motor lead or
  a slipped horn), ``block`` (the horn cannot move), ``stuck`` (the horn cannot
  pass one position: a stripped gear tooth; pushing against it reads the whole
  Torque Limit), corrupted or lost replies (the next N or all), an extra reply
  delay, alarm bits, ``reboot`` (:meth:`EmulatedServo.reboot`: RAM to its
  power-on values, Torque Enable 0, silent for a while), a supply that sags
  at a rate [V/s], extra heat [deg C/s at full load], replies from another ID.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

from stance.hardware import protocol as p
from stance.hardware.servo_map import ServoMap

_RESERVED = {10, 19, 20, 21, 22, 23, 45}
THERMAL_TAU = 120.0  # [s] time constant of the emulated servo's temperature
HEAT_RISE = 60.0  # [deg C] steady rise above ambient at full load (stall: 92 deg C)


@cache
def _fields_in(address: int, end: int) -> tuple[p.Field, ...]:
    """Control-table fields that bytes ``address .. end - 1`` touch."""
    return tuple(f for f in p.CONTROL_TABLE if f.address < end and f.address + f.size > address)


@dataclass(frozen=True)
class Motion:
    """Motion constants of the emulated servos."""

    ticks_per_speed_unit: float  # [tick/s] per unit of Moving Speed
    max_speed: float  # [tick/s] no-load speed at the supply voltage
    voltage: int  # Present Voltage [0.1 V]
    temperature: int = 32  # [deg C] ambient

    @classmethod
    def from_servo_map(cls, smap: ServoMap, supply_voltage: float) -> Motion:
        tick = smap.resolution  # [rad/tick]
        return cls(
            ticks_per_speed_unit=smap.speed_unit / tick,
            max_speed=smap.max_speed / tick,
            voltage=int(round(10 * supply_voltage)),
        )


class EmulatedServo:
    """One AX-12A: control table, motion and alarms."""

    def __init__(self, servo_id: int, position: int, motion: Motion, now: float = 0.0):
        self.motion = motion
        self.table = bytearray(p.TABLE_SIZE)
        self.temp = float(motion.temperature)  # [deg C]
        self._factory_defaults()
        self.set("id", servo_id)
        self.pos = float(position)  # [tick]
        self.set("goal_position", position)
        self.t = now
        self.alarm = 0  # injected alarm bits (overload, overheating)
        self.latched = 0  # errors of packets that had no status reply
        self.pending: tuple[int, bytes] | None = None  # REG_WRITE (address, data)
        self.silent = False
        self.corrupt = 0  # status packets still to corrupt (-1: all)
        self.drop = 0  # status packets still to lose on the wire (-1: all)
        self.extra_delay = 0.0  # [s]
        self.limp = False
        self.blocked = False
        self.load = 0.0  # external load, signed fraction of full torque
        self.quiet_until = -1.0  # [s] silent until then (booting after a reboot)
        self.stuck: float | None = None  # [tick] the horn cannot pass this position
        self.stuck_side = 1  # +1: the horn stays at or above it, -1: at or below
        self.sag = 0.0  # [V/s] the supply reading falls this fast
        self.heat = 0.0  # [deg C/s] extra heating at full load
        self.reply_id: int | None = None  # status packets carry this ID instead of its own
        self.garble = 0  # instructions to it still to arrive corrupted (-1: all)
        self.volts = motion.voltage / 10.0  # [V] the supply it measures
        self._sync_present()

    # ------------------------------------------------------------------ table access
    def _factory_defaults(self) -> None:
        for f in p.CONTROL_TABLE:
            self._store(f, f.default)
        self._store(p.FIELDS["present_voltage"], self.motion.voltage)
        self.temp = float(self.motion.temperature)
        self._store(p.FIELDS["present_temperature"], self.motion.temperature)

    def _store(self, f: p.Field, value: int) -> None:
        self.table[f.address : f.address + f.size] = int(value).to_bytes(f.size, "little")

    def get(self, name: str) -> int:
        f = p.FIELDS[name]
        return int.from_bytes(self.table[f.address : f.address + f.size], "little")

    def set(self, name: str, value: int) -> None:
        """Set a field directly (test hook; no range check)."""
        self._store(p.FIELDS[name], value)
        if name == "present_position":
            self.pos = float(value)
        if name == "present_temperature":
            self.temp = float(value)
        if name == "present_voltage":
            self.volts = value / 10.0

    @property
    def id(self) -> int:
        return self.get("id")

    # ------------------------------------------------------------------ motion, load, heat
    def wheel_mode(self) -> bool:
        return self.get("cw_angle_limit") == 0 and self.get("ccw_angle_limit") == 0

    def driving(self) -> bool:
        """Whether the motor produces torque (Torque Enable, Torque Limit > 0, not limp)."""
        return bool(self.get("torque_enable")) and self.get("torque_limit") > 0 and not self.limp

    def advance(self, now: float) -> None:
        """Move, load and heat the servo until ``now`` [s]."""
        dt, self.t = max(0.0, now - self.t), now
        speed, load = self._move(dt)
        self._store(p.FIELDS["present_speed"], speed)
        self._store(p.FIELDS["present_load"], load)
        if self.sag:
            self.volts = max(0.0, self.volts - self.sag * dt)
            self._store(p.FIELDS["present_voltage"], int(round(10 * self.volts)))
        self._heat(dt)
        if self._conditions() & self.get("shutdown"):  # Alarm Shutdown: torque off, and stays
            self._store(p.FIELDS["torque_limit"], 0)
        self._sync_present()

    def _move(self, dt: float) -> tuple[int, int]:
        """The horn's motion over ``dt`` [s] (kinematic): (Present Speed, Present Load) words.
        The physics twin (:mod:`stance.hardware.physics_twin`) replaces it."""
        goal = self.get("goal_position")
        err = goal - self.pos
        active = self.driving()
        units = self.get("moving_speed") & 0x3FF
        speed = 0
        if active and self.wheel_mode() and not self.blocked:
            v = min(units * self.motion.ticks_per_speed_unit, self.motion.max_speed)
            cw = self.get("moving_speed") & 0x400
            self.pos = (self.pos + (-v if cw else v) * dt) % 1024.0
            speed = self.get("moving_speed") & 0x7FF
        elif active and not self.blocked:
            v = self.motion.max_speed if units == 0 else units * self.motion.ticks_per_speed_unit
            v = min(v, self.motion.max_speed)
            new = float(goal) if abs(err) <= v * dt else self.pos + math.copysign(v * dt, err)
            if self.stuck is not None:  # a stripped gear: the horn stops there
                new = min(new, self.stuck) if self.stuck_side < 0 else max(new, self.stuck)
            if new != self.pos:
                speed = min(1023, int(round(v / self.motion.ticks_per_speed_unit)))
                speed |= 0x400 if err < 0 else 0  # bit 10: CW (decreasing position)
            self.pos = new
        return speed, self._load_word(goal - self.pos)

    def _load_word(self, err: float) -> int:
        if not self.driving():
            return 0
        limit = self.get("torque_limit") / 1023.0
        if (self.blocked or self._against_stuck(err)) and abs(err) > 0.5:
            frac = math.copysign(limit, err)
        else:
            frac = math.copysign(min(abs(self.load), limit), self.load)
        magnitude = min(1023, int(round(abs(frac) * 1023)))
        return magnitude | (0x400 if frac < 0 else 0)

    def _against_stuck(self, err: float) -> bool:
        """Whether the goal lies beyond the stuck position, which the horn has reached."""
        if self.stuck is None or abs(self.pos - self.stuck) > 0.5:
            return False
        return err * self.stuck_side < 0

    def _heat(self, dt: float) -> None:
        load = (self.get("present_load") & 0x3FF) / 1023.0
        target = self.motion.temperature + HEAT_RISE * load**2
        self.temp += (target - self.temp) * (1.0 - math.exp(-dt / THERMAL_TAU))
        self.temp += self.heat * load * dt
        self._store(p.FIELDS["present_temperature"], min(255, int(round(self.temp))))

    def _sync_present(self) -> None:
        pos = min(1023, max(0, int(round(self.pos))))
        self._store(p.FIELDS["present_position"], pos)
        moving = abs(self.get("goal_position") - self.pos) > 0.5 and self.get("torque_enable")
        self._store(p.FIELDS["moving"], 1 if moving else 0)
        self._store(p.FIELDS["registered"], 1 if self.pending else 0)

    def raise_alarm(self, bits: int) -> None:
        """Set alarm bits; those in the Shutdown mask zero the Torque Limit."""
        self.alarm |= bits
        if bits & p.ERR_OVERHEATING:
            self.set("present_temperature", self.get("temperature_limit") + 1)
        if bits & self.get("shutdown"):
            self._store(p.FIELDS["torque_limit"], 0)

    def _conditions(self) -> int:
        """Alarm bits of what the servo measures now (voltage, temperature)."""
        bits = 0
        v = self.get("present_voltage")
        if not self.get("min_voltage_limit") <= v <= self.get("max_voltage_limit"):
            bits |= p.ERR_VOLTAGE
        if self.get("present_temperature") > self.get("temperature_limit"):
            bits |= p.ERR_OVERHEATING
        return bits

    def alarms(self) -> int:
        """Every alarm bit a status packet carries now."""
        return self.alarm | self._conditions()

    # ------------------------------------------------------------------ instructions
    def read(self, address: int, length: int, now: float) -> tuple[bytes, int]:
        """READ: (data, error bits)."""
        if length < 1 or address + length > p.TABLE_SIZE:
            return b"", p.ERR_RANGE
        self.advance(now)
        return bytes(self.table[address : address + length]), 0

    def check_write(self, address: int, data: bytes) -> int:
        """Error bits a WRITE of ``data`` at ``address`` would cause (0 = acceptable)."""
        end = address + len(data)
        if not data or end > p.TABLE_SIZE or any(a in _RESERVED for a in range(address, end)):
            return p.ERR_RANGE
        for f in _fields_in(address, end):
            raw = bytes(
                data[a - address] if address <= a < end else self.table[a]
                for a in range(f.address, f.address + f.size)
            )
            value = int.from_bytes(raw, "little")
            if not f.writable or not f.lo <= value <= f.hi:
                return p.ERR_RANGE
            if f.eeprom and self.get("lock"):
                return p.ERR_RANGE
            if f.name == "goal_position" and not self._within_angle_limits(value):
                return p.ERR_ANGLE_LIMIT
        return 0

    def _within_angle_limits(self, goal: int) -> bool:
        cw, ccw = self.get("cw_angle_limit"), self.get("ccw_angle_limit")
        if cw == 0 and ccw == 0:  # wheel mode: no position control
            return True
        return cw <= goal <= ccw

    def write(self, address: int, data: bytes, now: float) -> int:
        """WRITE: apply ``data`` at ``address`` if valid; returns the error bits."""
        err = self.check_write(address, data)
        if err:
            return err
        self.advance(now)
        self.table[address : address + len(data)] = data
        self._sync_present()
        return 0

    def factory_reset(self) -> None:
        """RESET: every field to its factory default (ID 1); the motor stays where it is."""
        self._factory_defaults()
        self._store(p.FIELDS["goal_position"], int(round(self.pos)))
        self.alarm = self.latched = 0
        self.pending = None
        self._sync_present()

    def reboot(self, now: float, quiet: float) -> None:
        """A power glitch (*emulator choice* for the timing): the RAM area (24..49) back to
        its power-on values (Torque Enable 0, Moving Speed 0, Torque Limit = Max Torque,
        goal = where the horn is), alarms cleared, deaf and silent for ``quiet`` seconds."""
        self.advance(now)
        for f in p.CONTROL_TABLE:
            if not f.eeprom and f.writable:
                self._store(f, f.default)
        self._store(p.FIELDS["torque_limit"], self.get("max_torque"))
        self._store(p.FIELDS["goal_position"], int(round(self.pos)))
        self.alarm = self.latched = 0
        self.pending = None
        self.quiet_until = now + quiet
        self._sync_present()

    def get_stuck(self, tick: float) -> None:
        """The horn cannot pass ``tick`` from the side where it is now."""
        self.stuck = float(tick)
        self.stuck_side = 1 if self.pos >= tick else -1

    def deaf(self, now: float) -> bool:
        """Neither hears nor answers (``silent``, or booting after a reboot)."""
        return self.silent or now < self.quiet_until

    # ------------------------------------------------------------------ faults
    def clear_faults(self) -> None:
        self.silent = self.limp = self.blocked = False
        self.corrupt = self.drop = 0
        self.extra_delay = self.load = 0.0
        self.alarm = 0
        self.quiet_until = -1.0
        self.stuck = self.reply_id = None
        self.sag = self.heat = 0.0
        self.garble = 0

    def take_reply(self) -> tuple[bool, bool]:
        """Whether the next status packet is (lost, corrupted); counts the faults down."""
        lost = self.drop != 0
        if self.drop > 0:
            self.drop -= 1
        corrupt = not lost and self.corrupt != 0
        if corrupt and self.corrupt > 0:
            self.corrupt -= 1
        return lost, corrupt
