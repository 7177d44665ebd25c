"""An AX-12A bus in software: servos with the 50-byte control table, Protocol 1.0.

This module is the model only (bytes in, timed bytes out); the pseudo-terminal
server and the test fixture that drive it live in
:mod:`stance.hardware.emulator_server`.

What it does (the e-manual's behaviour unless marked *emulator choice*):

* PING, READ, WRITE, REG_WRITE/ACTION, RESET (factory defaults, ID -> 1),
  SYNC_WRITE; broadcast ID 254 gets no status packet; Status Return Level
  0/1/2; Return Delay Time (2 us units) when ``realtime``.
* Error bits: checksum (a packet with a bad checksum is answered with bit 4 by
  the addressed servo), range (value out of range, read-only or reserved
  address, READ past the table, EEPROM write while Lock = 1 *emulator choice*),
  angle limit (goal outside CW..CCW; the goal is not taken), instruction
  (unknown instruction, ACTION without REG_WRITE). Errors caused by a
  broadcast or SYNC_WRITE, which have no status packet, are latched and
  reported once in the servo's next status packet (*emulator choice*).
* Alarms: voltage (present voltage outside the voltage limits), overheating,
  overload; an alarm in the Shutdown mask sets Torque Limit to 0 (the servo
  answers, reads back Torque Enable 1, and does not move).
* One servo's motion, load, heat, wheel mode: :mod:`stance.hardware.emulated_servo`.
* Faults, injected now or after the N-th goal packet (``value`` per kind):
  ``silent`` (the servo neither hears nor answers), ``corrupt`` (its next
  ``value`` status packets, or all for 0, fail the checksum), ``drop`` (its
  next ``value`` replies, or all, are lost on the wire), ``overload``,
  ``overheating`` (alarm bits), ``delay`` (extra reply delay [s]), ``limp``
  (no torque, no alarm), ``block`` (the horn cannot move; full load),
  ``load`` (external load, signed fraction of full torque), ``temperature``
  [deg C], ``voltage`` [V] (that servo's reading), ``reboot`` (RAM to
  power-on values, Torque Enable 0, deaf for ``delay`` [s], default
  ``REBOOT_QUIET``), ``unplug`` (the adapter vanishes: the server closes the
  pseudo-terminal, and the host's port errors), ``stuck`` (the horn cannot pass
  tick ``value``, 0: where it is), ``sag`` (the supply reading falls ``value``
  V/s), ``heat`` (``value`` deg C/s more at full load), ``wrong_id`` (replies
  carry ID ``value``, 0: ID + 1), ``late`` (replies ``delay`` [s] late, default
  ``LATE_REPLY``: after any timeout the host waits), ``garble`` (its next
  ``value`` instructions, or all, arrive with a bad checksum).
* Two servos with the same ID answer at once; their bytes collide
  (bitwise AND, as on an open-drain line).
* With ``realtime``, the half-duplex wire is modelled: each packet occupies it
  for 10 bits a byte at the baud rate, a reply starts after the Return Delay
  Time and is delivered when its last byte has been sent.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from stance.hardware import protocol as p
from stance.hardware.emulated_servo import EmulatedServo, Motion
from stance.hardware.servo_map import ServoMap

FAULT_KINDS = (
    "silent", "corrupt", "drop", "overload", "overheating", "delay",
    "limp", "block", "load", "temperature", "voltage",
    "reboot", "unplug", "stuck", "sag", "heat", "wrong_id", "late", "garble",
)  # fmt: skip
REBOOT_QUIET = 0.02  # [s] a rebooted servo is deaf this long (emulator choice)
LATE_REPLY = 0.2  # [s] default delay of a ``late`` reply: beyond the pty's 50 ms margin


@dataclass(frozen=True)
class Fault:
    """A fault to inject into one servo."""

    kind: str  # one of FAULT_KINDS
    servo_id: int
    after_goals: int = 0  # becomes active when this many goal packets have arrived
    delay: float = 0.0  # [s] extra reply delay (delay, late), deaf time (reboot)
    value: float = 0.0  # count (corrupt, drop; 0 = all), fraction (load), deg C, V

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"fault kind {self.kind!r}; valid: {', '.join(FAULT_KINDS)}")


@dataclass(frozen=True)
class GoalRecord:
    """One goal position a servo took."""

    packet: int  # 1-based index of the goal packet (WRITE or SYNC_WRITE touching Goal Position)
    t: float  # [s] time.monotonic() when the packet arrived
    servo_id: int
    goal: int  # [tick]
    speed: int  # Moving Speed written in the same packet, -1 if none


@dataclass(frozen=True)
class FaultRecord:
    """When a fault became active."""

    fault: Fault
    t: float  # [s] time.monotonic()
    packet: int  # goal packets received at that moment


@dataclass
class BusStats:
    """Counters of what the bus received."""

    packets: dict[str, int] = field(default_factory=dict)
    goal_packets: int = 0
    checksum_errors: int = 0
    bytes_in: int = 0
    bytes_out: int = 0


class AxBusModel:
    """The servos on one bus, fed with bytes, answering with timed status packets."""

    servo_type: type[EmulatedServo] = EmulatedServo  # the physics twin's servos are others
    behind = False  # the physics twin's simulation lags the bus time: serve without waiting

    def __init__(
        self,
        positions: dict[int, int],
        motion: Motion,
        *,
        baudrate: int = 1_000_000,
        realtime: bool = False,
        now: float = 0.0,
    ):
        self.motion = motion
        self.baudrate = baudrate
        self.realtime = realtime
        self.initial = dict(positions)
        self.servos: list[EmulatedServo] = []
        self.reset(now)

    @classmethod
    def from_servo_map(
        cls, smap: ServoMap, supply_voltage: float, *, realtime: bool = False, now: float = 0.0
    ) -> AxBusModel:
        """One servo per ID of the robot file, each standing at its zero tick (q = 0)."""
        positions = {c.id: c.zero for c in smap.channels}
        motion = Motion.from_servo_map(smap, supply_voltage)
        return cls(positions, motion, baudrate=smap.baudrate, realtime=realtime, now=now)

    def reset(self, now: float = 0.0) -> None:
        """Power-cycle: fresh servos at their initial positions, logs and faults cleared."""
        self.servos = [self.servo_type(i, pos, self.motion, now) for i, pos in self.initial.items()]
        self.buffer = bytearray()
        self.buffer_t = now
        self.wire = now  # [s] when the emulated wire is free again
        self.stats = BusStats()
        self.goal_log: list[GoalRecord] = []
        self.fault_log: list[FaultRecord] = []
        self.pending_faults: list[Fault] = []
        self._goal_taken = False
        self.unplugged = False  # an "unplug" fault: the server closes the port

    def advance_to(self, now: float) -> None:
        """Bring the servos' world up to ``now`` [s] between packets (the physics twin steps
        its simulation here); the kinematic servos move when they are read or written."""

    def servo(self, servo_id: int) -> EmulatedServo:
        for s in self.servos:
            if s.id == servo_id:
                return s
        raise KeyError(servo_id)

    # ------------------------------------------------------------------ faults
    def inject(self, fault: Fault, now: float) -> None:
        self.servo(fault.servo_id)  # KeyError for an unknown ID
        self.pending_faults.append(fault)
        self._activate_faults(now)

    def clear_faults(self) -> None:
        self.pending_faults.clear()
        for s in self.servos:
            s.clear_faults()

    def _activate_faults(self, now: float) -> None:
        for f in [f for f in self.pending_faults if self.stats.goal_packets >= f.after_goals]:
            self.pending_faults.remove(f)
            s = self.servo(f.servo_id)
            s.advance(now)  # the state up to now under the old conditions
            self._apply(s, f, now)
            self.fault_log.append(FaultRecord(f, now, self.stats.goal_packets))

    def _apply(self, s: EmulatedServo, f: Fault, now: float) -> None:
        count = int(f.value) if f.value > 0 else -1
        if f.kind == "reboot":
            s.reboot(now, f.delay or REBOOT_QUIET)
        elif f.kind == "unplug":
            self.unplugged = True
        elif f.kind == "stuck":
            s.get_stuck(f.value or s.pos)
        elif f.kind == "sag":
            s.sag = f.value
        elif f.kind == "heat":
            s.heat = f.value
        elif f.kind == "wrong_id":
            s.reply_id = int(f.value) or (s.id + 1) % 254
        elif f.kind == "garble":
            s.garble = count
        elif f.kind == "late":
            s.extra_delay = f.delay or LATE_REPLY
        elif f.kind == "silent":
            s.silent = True
        elif f.kind == "corrupt":
            s.corrupt = count
        elif f.kind == "drop":
            s.drop = count
        elif f.kind == "overload":
            s.raise_alarm(p.ERR_OVERLOAD)
        elif f.kind == "overheating":
            s.raise_alarm(p.ERR_OVERHEATING)
        elif f.kind == "limp":
            s.limp = True
        elif f.kind == "block":
            s.blocked = True
        elif f.kind == "load":
            s.load = f.value
        elif f.kind == "temperature":
            s.set("present_temperature", int(round(f.value)))
        elif f.kind == "voltage":
            s.set("present_voltage", int(round(10 * f.value)))
        else:
            s.extra_delay = f.delay

    # ------------------------------------------------------------------ byte stream
    def receive(self, data: bytes, now: float) -> list[tuple[float, bytes]]:
        """Feed bytes from the host; returns the status packets to send, ``(due time [s], bytes)``.

        A partial packet left for more than 100 ms is dropped (the servo's
        receive timeout, *emulator choice*).
        """
        if self.buffer and now - self.buffer_t > 0.1:
            self.buffer.clear()
        if not self.buffer:
            self.buffer_t = now
        self.buffer += data
        self.stats.bytes_in += len(data)
        out: list[tuple[float, bytes]] = []
        while (pkt := self._next_packet()) is not None:
            self.buffer_t = now
            reply, delay = self._handle(pkt, now)
            if self.realtime:
                self.wire = max(self.wire, now) + len(pkt) * p.byte_time(self.baudrate)
            if reply:
                out.append((self._schedule(reply, delay, now), reply))
        return out

    def _schedule(self, reply: bytes, delay: float, now: float) -> float:
        if not self.realtime:
            return now + delay
        start = self.wire + delay
        self.wire = start + len(reply) * p.byte_time(self.baudrate)
        return self.wire

    def _next_packet(self) -> bytes | None:
        buf = self.buffer
        while True:
            start = buf.find(b"\xff\xff")
            if start < 0:
                del buf[: max(0, len(buf) - 1)]
                return None
            del buf[:start]
            while len(buf) > 2 and buf[2] == 0xFF:  # FF FF FF ...: shift to the last header byte
                del buf[0]
            if len(buf) < 4:
                return None
            if buf[3] < 2:  # impossible length: skip this header
                del buf[:2]
                continue
            total = buf[3] + 4
            if len(buf) < total:
                return None
            pkt = bytes(buf[:total])
            del buf[:total]
            return pkt

    def _handle(self, pkt: bytes, now: float) -> tuple[bytes | None, float]:
        ident, inst, params = pkt[2], pkt[4], pkt[5:-1]
        name = p.INSTRUCTION_NAMES.get(inst, f"0x{inst:02X}")
        self.stats.packets[name] = self.stats.packets.get(name, 0) + 1
        targets = [s for s in self.servos if not s.deaf(now) and ident in (s.id, p.BROADCAST_ID)]
        garbled = [s for s in targets if s.garble and s.id == ident]
        for s in garbled:
            s.garble -= 1 if s.garble > 0 else 0
        if garbled or p.checksum(pkt[2:-1]) != pkt[-1]:
            self.stats.checksum_errors += 1
            replies = [
                (s, p.ERR_CHECKSUM, b"") for s in targets if s.get("status_return_level") == 2
            ]
            return self._reply(ident, replies, now)
        if inst == p.SYNC_WRITE:
            self._sync_write(params, now)
            return None, 0.0
        replies = []
        self._goal_taken = False
        for s in targets:
            err, data = self._execute(s, inst, params, now, ident == p.BROADCAST_ID)
            if self._answers(s, inst):
                replies.append((s, err, data))
            else:
                s.latched |= err
        if self._touches_goal(inst, params) or self._goal_taken:
            self._count_goal_packet(now)
        return self._reply(ident, replies, now)

    def _answers(self, s: EmulatedServo, inst: int) -> bool:
        level = s.get("status_return_level")
        return inst == p.PING or (inst == p.READ and level >= 1) or level == 2

    def _reply(
        self, ident: int, replies: list[tuple[EmulatedServo, int, bytes]], now: float
    ) -> tuple[bytes | None, float]:
        if ident == p.BROADCAST_ID or not replies:
            return None, 0.0
        packets = []
        delay = 0.0
        for s, err, data in replies:
            err |= s.alarms() | s.latched
            s.latched = 0
            lost, corrupt = s.take_reply()
            if lost:
                continue
            pkt = bytearray(p.packet(ident if s.reply_id is None else s.reply_id, err, data))
            if corrupt:
                pkt[-1] ^= 0xFF
            packets.append(pkt)
            rd = s.get("return_delay_time") * p.RETURN_DELAY_UNIT if self.realtime else 0.0
            delay = max(delay, rd + s.extra_delay)
        if not packets:
            return None, 0.0
        out = packets[0]
        for other in packets[1:]:  # same ID on two servos: the bytes collide
            out = bytearray(
                a & b for a, b in zip(out.ljust(len(other), b"\xff"), other, strict=False)
            )
        self.stats.bytes_out += len(out)
        return bytes(out), delay

    def _execute(
        self, s: EmulatedServo, inst: int, params: bytes, now: float, broadcast: bool
    ) -> tuple[int, bytes]:
        """Run one instruction on one servo: (error bits, status parameters)."""
        if inst == p.PING:
            return 0, b""
        if inst == p.READ and len(params) == 2:
            if broadcast:  # nobody answers a broadcast READ
                return 0, b""
            data, err = s.read(params[0], params[1], now)
            return err, data
        if inst == p.WRITE and len(params) >= 2:
            err = s.write(params[0], params[1:], now)
            if not err:
                self._log_goal(s, params[0], params[1:], now)
            return err, b""
        if inst == p.REG_WRITE and len(params) >= 2:
            err = s.check_write(params[0], params[1:])
            if not err:
                s.pending = (params[0], bytes(params[1:]))
                s._sync_present()
            return err, b""
        if inst == p.ACTION and not params:
            if s.pending is None:
                return p.ERR_INSTRUCTION, b""
            address, data = s.pending
            s.pending = None
            err = s.write(address, data, now)
            if not err:
                self._log_goal(s, address, data, now)
            return err, b""
        if inst == p.RESET and not params:
            s.factory_reset()
            return 0, b""
        return p.ERR_INSTRUCTION, b""

    @staticmethod
    def _touches_goal(inst: int, params: bytes) -> bool:
        if inst not in (p.WRITE, p.SYNC_WRITE) or len(params) < 2:
            return False
        length = params[1] if inst == p.SYNC_WRITE else len(params) - 1
        return params[0] <= p.ADDR_GOAL < params[0] + length

    def _sync_write(self, params: bytes, now: float) -> None:
        if len(params) < 2 or params[1] == 0 or (len(params) - 2) % (params[1] + 1):
            return
        address, length = params[0], params[1]
        by_id: dict[int, list[EmulatedServo]] = {}
        for s in self.servos:
            by_id.setdefault(s.id, []).append(s)
        for k in range(2, len(params), length + 1):
            ident, data = params[k], params[k + 1 : k + 1 + length]
            for s in by_id.get(ident, []):
                if not s.deaf(now):
                    err = s.write(address, data, now)
                    s.latched |= err
                    if not err:
                        self._log_goal(s, address, data, now, self.stats.goal_packets + 1)
        if self._touches_goal(p.SYNC_WRITE, params):
            self._count_goal_packet(now)

    def _count_goal_packet(self, now: float) -> None:
        self.stats.goal_packets += 1
        self._activate_faults(now)

    def _log_goal(
        self, s: EmulatedServo, address: int, data: bytes, now: float, packet: int | None = None
    ) -> None:
        end = address + len(data)
        if not address <= p.ADDR_GOAL < end - 1:
            return
        goal = s.get("goal_position")
        speed = s.get("moving_speed") if address <= p.ADDR_SPEED < end - 1 else -1
        number = packet if packet is not None else self.stats.goal_packets + 1
        self._goal_taken = True
        self.goal_log.append(GoalRecord(number, now, s.id, goal, speed))
