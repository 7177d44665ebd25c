"""Dynamixel Protocol 1.0 and the AX-12A control table, as data.

Shared by the bus driver (:mod:`stance.hardware.bus`) and the emulator
(:mod:`stance.hardware.emulator`), so both read the same table. Source: ROBOTIS
e-manual, ``docs/en/dxl/ax/ax-12a.md`` and ``docs/en/dxl/protocol1``; summary in
``shared/data/bioloid.md``.

Packets (all bytes, little-endian words)::

    instruction: FF FF ID LEN INST P1..PN CHK     LEN = N + 2
    status:      FF FF ID LEN ERR  P1..PN CHK     LEN = N + 2
    CHK = ~(ID + LEN + INST/ERR + sum(P)) & 0xFF
"""

from __future__ import annotations

from dataclasses import dataclass

BROADCAST_ID = 0xFE
MAX_ID = 253

# Instructions
PING = 0x01
READ = 0x02
WRITE = 0x03
REG_WRITE = 0x04
ACTION = 0x05
RESET = 0x06
SYNC_WRITE = 0x83

INSTRUCTION_NAMES = {
    PING: "PING",
    READ: "READ",
    WRITE: "WRITE",
    REG_WRITE: "REG_WRITE",
    ACTION: "ACTION",
    RESET: "RESET",
    SYNC_WRITE: "SYNC_WRITE",
}

# Error bits of a status packet
ERR_VOLTAGE = 0x01
ERR_ANGLE_LIMIT = 0x02
ERR_OVERHEATING = 0x04
ERR_RANGE = 0x08
ERR_CHECKSUM = 0x10
ERR_OVERLOAD = 0x20
ERR_INSTRUCTION = 0x40

ERROR_NAMES = {
    ERR_VOLTAGE: "input voltage",
    ERR_ANGLE_LIMIT: "angle limit",
    ERR_OVERHEATING: "overheating",
    ERR_RANGE: "range",
    ERR_CHECKSUM: "checksum",
    ERR_OVERLOAD: "overload",
    ERR_INSTRUCTION: "instruction",
}

# Model numbers (address 0) of the servos a robot file may name
MODEL_NUMBERS = {"AX-12": 12, "AX-12+": 12, "AX-12A": 12, "AX-18A": 18, "AX-12W": 300}


def decode_error(error: int) -> list[str]:
    """Names of the error bits set in a status packet's error byte, lowest bit first."""
    return [name for bit, name in ERROR_NAMES.items() if error & bit]


def describe_error(error: int) -> str:
    """``'overload, overheating (error 0x24)'`` for a status error byte."""
    return f"{', '.join(decode_error(error)) or 'unknown'} (error 0x{error:02X})"


@dataclass(frozen=True)
class Field:
    """One entry of the control table."""

    name: str
    address: int
    size: int  # [bytes] 1 or 2
    writable: bool
    default: int
    lo: int = 0  # valid range of a written value
    hi: int = 255
    eeprom: bool = False


def _f(name: str, address: int, size: int, rw: bool, default: int, lo: int, hi: int) -> Field:
    return Field(name, address, size, rw, default, lo, hi, eeprom=address < 24)


# The AX-12A control table (50 bytes). Defaults are the factory values; fields
# written at power-up from the motor state (goal = present position) are set by
# the emulator. Ranges are those of the e-manual.
CONTROL_TABLE: tuple[Field, ...] = (
    _f("model_number", 0, 2, False, 12, 0, 65535),
    _f("firmware_version", 2, 1, False, 24, 0, 255),
    _f("id", 3, 1, True, 1, 0, 253),
    _f("baud_rate", 4, 1, True, 1, 0, 254),
    _f("return_delay_time", 5, 1, True, 250, 0, 254),
    _f("cw_angle_limit", 6, 2, True, 0, 0, 1023),
    _f("ccw_angle_limit", 8, 2, True, 1023, 0, 1023),
    _f("temperature_limit", 11, 1, True, 70, 0, 150),
    _f("min_voltage_limit", 12, 1, True, 60, 50, 250),
    _f("max_voltage_limit", 13, 1, True, 140, 50, 250),
    _f("max_torque", 14, 2, True, 1023, 0, 1023),
    _f("status_return_level", 16, 1, True, 2, 0, 2),
    _f("alarm_led", 17, 1, True, 36, 0, 127),
    _f("shutdown", 18, 1, True, 36, 0, 127),
    _f("torque_enable", 24, 1, True, 0, 0, 1),
    _f("led", 25, 1, True, 0, 0, 1),
    _f("cw_compliance_margin", 26, 1, True, 1, 0, 255),
    _f("ccw_compliance_margin", 27, 1, True, 1, 0, 255),
    _f("cw_compliance_slope", 28, 1, True, 32, 0, 254),
    _f("ccw_compliance_slope", 29, 1, True, 32, 0, 254),
    _f("goal_position", 30, 2, True, 512, 0, 1023),
    _f("moving_speed", 32, 2, True, 0, 0, 2047),
    _f("torque_limit", 34, 2, True, 1023, 0, 1023),
    _f("present_position", 36, 2, False, 512, 0, 1023),
    _f("present_speed", 38, 2, False, 0, 0, 2047),
    _f("present_load", 40, 2, False, 0, 0, 2047),
    _f("present_voltage", 42, 1, False, 120, 0, 255),
    _f("present_temperature", 43, 1, False, 32, 0, 255),
    _f("registered", 44, 1, False, 0, 0, 1),
    _f("moving", 46, 1, False, 0, 0, 1),
    _f("lock", 47, 1, True, 0, 0, 1),
    _f("punch", 48, 2, True, 32, 0, 1023),
)
TABLE_SIZE = 50
FIELDS = {f.name: f for f in CONTROL_TABLE}
FIELD_AT = {f.address: f for f in CONTROL_TABLE}

# Addresses the driver uses
ADDR_MODEL = FIELDS["model_number"].address
ADDR_RETURN_DELAY = FIELDS["return_delay_time"].address
ADDR_TORQUE_ENABLE = FIELDS["torque_enable"].address
ADDR_GOAL = FIELDS["goal_position"].address
ADDR_SPEED = FIELDS["moving_speed"].address
ADDR_PRESENT = FIELDS["present_position"].address
ADDR_VOLTAGE = FIELDS["present_voltage"].address
ADDR_TEMPERATURE = FIELDS["present_temperature"].address
ADDR_CW_LIMIT = FIELDS["cw_angle_limit"].address
ADDR_CCW_LIMIT = FIELDS["ccw_angle_limit"].address
ADDR_MAX_TORQUE = FIELDS["max_torque"].address
ADDR_STATUS_LEVEL = FIELDS["status_return_level"].address
ADDR_SHUTDOWN = FIELDS["shutdown"].address
ADDR_TORQUE_LIMIT = FIELDS["torque_limit"].address
ADDR_LOAD = FIELDS["present_load"].address

# The watch read of a play cycle: Moving Speed .. Present Temperature (32..43). Moving
# Speed and Torque Limit (32..35, 4 bytes = 0.04 ms at 1 Mbps) show a reset (Moving
# Speed back to its power-on 0, which a play never sends) and a lost torque (Torque
# Limit 0 after an Alarm Shutdown) in the same READ as the position.
WATCH_ADDRESS = ADDR_SPEED
WATCH_LENGTH = ADDR_TEMPERATURE - ADDR_SPEED + 1  # 12 bytes

# Baud rates dynamixel-sdk's PortHandler.setBaudRate accepts (its getCFlagBaud list)
SDK_BAUDRATES = (
    9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600,
    1000000, 1152000, 2000000, 2500000, 3000000, 3500000, 4000000,
)  # fmt: skip

RETURN_DELAY_UNIT = 2e-6  # [s] per unit of return_delay_time


def word(data: bytes, address: int, start: int = 0) -> int:
    """The little-endian word at control-table ``address`` of ``data`` read from ``start``."""
    k = address - start
    return data[k] | (data[k + 1] << 8)


def signed_load(raw: int) -> float:
    """Present Load / Present Speed word -> signed fraction of full scale (+ = CCW).

    Bits 0-9 are the magnitude (1023 = 100 %), bit 10 the direction (1 = CW).
    """
    magnitude = (raw & 0x3FF) / 1023.0
    return -magnitude if raw & 0x400 else magnitude


def checksum(body: bytes | list[int]) -> int:
    """Protocol 1.0 checksum of ``ID LEN INST/ERR P...`` (everything after FF FF)."""
    return (~sum(body)) & 0xFF


def packet(ident: int, code: int, params: bytes | list[int] = b"") -> bytes:
    """An instruction (code = instruction) or status (code = error byte) packet."""
    body = bytes([ident, len(params) + 2, code]) + bytes(params)
    return b"\xff\xff" + body + bytes([checksum(body)])


def byte_time(baudrate: int) -> float:
    """Time one byte takes on the wire: 10 bits (start, 8 data, stop) [s]."""
    return 10.0 / baudrate


def sync_write_length(n_servos: int, data_length: int) -> int:
    """Bytes of a SYNC_WRITE packet to ``n_servos`` servos of ``data_length`` bytes each."""
    return 8 + n_servos * (1 + data_length)


def read_lengths(data_length: int) -> tuple[int, int]:
    """Bytes of a READ instruction and of its status reply carrying ``data_length`` bytes."""
    return 8, 6 + data_length
