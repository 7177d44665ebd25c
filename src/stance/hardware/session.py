"""What every robot command does first: the robot file, the bus settings, the port.

Order (issue 10): the robot file and every option are checked before the port
is opened, and the port is opened before anything is read; nothing is written
to a servo by this module.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from stance.errors import DescriptionError
from stance.hardware import options as o
from stance.hardware.bus import Bus
from stance.hardware.servo_map import ServoMap
from stance.model.description import RobotDescription, load_description, parse_description
from stance.tomlfile import read_toml

EXIT_CODES = (
    "exit codes: 0 done; 1 the run failed (a servo fault or unfit servo, a servo that does not "
    "answer, the bus too slow); 2 the input or the command line is wrong (robot file, "
    "trajectory, pose or motion file, an option, a port that does not exist); 130 interrupted "
    "(Ctrl-C), 143 terminated (SIGTERM), 129 hung up (SIGHUP): the stop policy runs and the "
    "log is written"
)


def servo_description(path) -> RobotDescription:
    """The robot file of a robot with servos: a GRyMA table with its servo map. A robot file
    that points to a URDF has none, and says so in one line (before its URDF is read)."""
    if path is None:
        return load_description(None)
    data = read_toml(Path(path), DescriptionError, "robot file", "a path to a .toml robot file")
    table = data.get("robot")
    if isinstance(table, dict) and "urdf" in table:
        raise DescriptionError(
            f"{path}: robot.urdf: a URDF robot file has no servo map; the servo "
            "commands (robot play, emulate, scan, ...) need a GRyMA robot file with "
            "[servo_bus] and [[servo]] tables (valid: e.g. the shipped robots/bioloid.toml)"
        )
    return parse_description(data, source=str(path))


def robot(args: argparse.Namespace) -> tuple[RobotDescription, ServoMap]:
    """The robot file and its servo map, on the bus at ``--baudrate`` where it is given;
    the file's baud rate must be one the SDK can set."""
    desc = servo_description(args.robot)
    smap = ServoMap.from_description(desc)
    if smap.baudrate not in o.p.SDK_BAUDRATES:
        raise DescriptionError(
            f"{desc.source}: servo_bus.baudrate: {smap.baudrate} is not a rate the SDK can "
            f"set (valid: {', '.join(str(b) for b in o.p.SDK_BAUDRATES)})"
        )
    baudrate = getattr(args, "baudrate", None)
    if baudrate is not None:  # every cost and check on the bus at the rate it will run at
        smap = smap.at_baudrate(o.check_baudrate(baudrate))
    return desc, smap


def check_bus_options(args: argparse.Namespace) -> None:
    """``--baudrate`` and ``--reply-timeout-ms``, before any port is opened."""
    if getattr(args, "baudrate", None) is not None:
        o.check_baudrate(args.baudrate)
    o.check_reply_timeout_ms(getattr(args, "reply_timeout_ms", None))


def open_bus(args: argparse.Namespace, smap: ServoMap) -> Bus:
    """Open ``--port`` (a missing port is a PortError, exit 2); warnings go to stderr."""
    timeout = args.reply_timeout_ms / 1000.0 if args.reply_timeout_ms is not None else None
    bus = Bus(
        args.port, args.baudrate or smap.baudrate, names=smap.names_by_id(), reply_timeout=timeout
    )
    bus.open()
    for w in bus.warnings:
        print(w, file=sys.stderr)
    return bus


def add_robot(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--robot", default=None, help="robot file (TOML); default: embedded Bioloid"
    )


def add_bus(parser: argparse.ArgumentParser, required: bool = True) -> None:
    if required:
        parser.add_argument("--port", required=True, help="serial port, e.g. /dev/ttyUSB0")
    else:
        parser.add_argument("--port", default=None, help="serial port (optional with --dry-run)")
    parser.add_argument(
        "--baudrate",
        type=int,
        default=None,
        help="[bit/s] one the SDK can set (default: the robot file's, AX factory 1000000)",
    )
    parser.add_argument(
        "--reply-timeout-ms",
        type=float,
        default=None,
        help=f"fixed wait for a reply (0, {o.MAX_REPLY_TIMEOUT_MS:g}] ms (default: return "
        "delay + adapter latency + margin)",
    )
