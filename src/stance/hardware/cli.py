"""``stance robot ...``: the parsers of the robot commands.

Exit codes, for every robot command (``session.EXIT_CODES``): 0 done; 1 the
run failed (a servo fault or an unfit servo, a servo that does not answer,
the bus too slow); 2 the input or the command line is wrong (robot file,
trajectory, pose or motion file, an option, a port that does not exist);
130 interrupted (Ctrl-C), 143 terminated (SIGTERM), 129 hung up (SIGHUP)
during a motion: the stop policy runs and the log is written.

The commands themselves: :mod:`~stance.hardware.commands` (scan, pose, check,
relax, return-delay, emulate), :mod:`~stance.hardware.play_cli` (play, goto),
:mod:`~stance.hardware.teach` (teach, calibrate), :mod:`~stance.hardware.mtn`
(RoboPlus motion files).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

from stance.hardware import protocol as p
from stance.hardware.options import RAMP_SPEED_CAP
from stance.hardware.session import EXIT_CODES, add_bus, add_robot
from stance.hardware.stop import POLICIES


def _lazy(module: str, name: str) -> Callable[[argparse.Namespace], int]:
    """A handler importing its module only when the command runs."""

    def run(args: argparse.Namespace) -> int:
        import importlib

        fn: Callable[[argparse.Namespace], int] = getattr(importlib.import_module(module), name)
        return fn(args)

    return run


def _motion(parser: argparse.ArgumentParser, speed_flag: str, speed_help: str) -> None:
    parser.add_argument(speed_flag, type=float, default=0.3, help=speed_help)
    parser.add_argument(
        "--force",
        action="store_true",
        help=f"allow a ramp speed above {RAMP_SPEED_CAP:g} rad/s (never above the servos' "
        "limit) and a start pose farther than 0.5 rad from the first row",
    )
    parser.add_argument(
        "--on-stop",
        default="hold",
        help=f"after a fault or signal: {POLICIES} (default hold: 0.1 s deceleration)",
    )
    parser.add_argument(
        "--max-late-ms",
        type=float,
        default=250.0,
        help="stop if a row is sent this much after its deadline [ms] (default 250)",
    )


def register(subparsers: argparse._SubParsersAction) -> None:
    robot = subparsers.add_parser(
        "robot", help="play motions on a real robot (Dynamixel bus)", epilog=EXIT_CODES
    )
    sub = robot.add_subparsers(dest="robot_command", metavar="ACTION")
    sub.required = True

    def command(name: str, help: str, module: str, fn: str) -> argparse.ArgumentParser:
        parser = sub.add_parser(name, help=help, description=help, epilog=EXIT_CODES)
        add_robot(parser)
        parser.set_defaults(func=_lazy(f"stance.hardware.{module}", fn))
        return parser

    scan = command("scan", "list the servos that answer and the expected ones missing",
                   "commands", "scan")  # fmt: skip
    add_bus(scan)
    scan.add_argument("--ids", default=f"0-{p.MAX_ID}", help="IDs to ping, e.g. 0-253 or 1,7-18")

    pose = command("pose", "print the present joint angles [rad] (and any unfit servo)",
                   "commands", "pose")  # fmt: skip
    add_bus(pose)

    check = command(
        "check",
        "health check: read every servo's control table; list what keeps it from moving",
        "commands",
        "check",
    )
    add_bus(check)
    check.add_argument(
        "--restore-torque-limit",
        action="store_true",
        help="set Torque Limit back to Max Torque where an alarm set it low (and no error "
        "bit is active now)",
    )

    play = command("play", "play a joint_trajectory.csv (from stance simulate)",
                   "play_cli", "play_command")  # fmt: skip
    play.add_argument("trajectory", help="joint trajectory CSV: time, then one column per joint")
    add_bus(play, required=False)
    play.add_argument(
        "--rate",
        type=float,
        default=None,
        help="[Hz] default: the highest rate at which the bus reads every servo every cycle "
        "(stated in the output); the file is resampled to it (a 1 kHz file down)",
    )
    play.add_argument(
        "--speed-scale",
        type=float,
        default=1.0,
        help="play S times as fast as the file (0.5: half speed); speeds are checked at S",
    )
    _motion(play, "--ramp-speed", f"[rad/s] peak speed of the ramp to row 1 (default 0.3, "
            f"at most {RAMP_SPEED_CAP:g} without --force)")  # fmt: skip
    play.add_argument("--dry-run", action="store_true", help="check everything, send nothing")
    play.add_argument("--log", default="play_log.csv", help="log CSV (a .json summary beside it)")
    play.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing file that stance did not write (never an input)",
    )

    walk = command("walk", "run the walk's QP controller live on the bus: each cycle read "
                   "the joints, estimate the base, solve, write the goals",
                   "live_walk", "walk_command")  # fmt: skip
    walk.epilog = (
        EXIT_CODES + "; for walk, 1 also: the support check (a swing sole estimated below the "
        "floor), the QP failing 3 cycles in a row, a bus too slow for 20 Hz; the robot is "
        "then left torque-off after 1 s of watched hold (catch it)"
    )
    walk.add_argument("scenario", nargs="?", default=None,
                      help="walk scenario (TOML or shipped name; default: walk)")  # fmt: skip
    add_bus(walk)
    walk.add_argument("--steps", type=int, default=None, help="footsteps (default: the "
                      "scenario's), the closing one included: 2 or more")  # fmt: skip
    walk.add_argument("--rate", type=float, default=None, help="[Hz] default: the highest "
                      "rate at which the bus reads every servo every cycle")  # fmt: skip
    _motion(walk, "--ramp-speed", f"[rad/s] peak speed of the ramp to the walk's start "
            f"(default 0.3, at most {RAMP_SPEED_CAP:g} without --force)")  # fmt: skip
    walk.add_argument("--python-law", action="store_true",
                      help="the Python QP law even where the compiled one is built")  # fmt: skip
    walk.add_argument(
        "--dry-run",
        action="store_true",
        help="health, rate, the controller's start goals checked; send nothing",
    )
    walk.add_argument("--log", default="walk_log.csv", help="log CSV (a .json summary beside it)")
    walk.add_argument("--overwrite", action="store_true",
                      help="replace an existing file that stance did not write")  # fmt: skip

    goto = command("goto", "move to a named pose (stance robot teach) at a limited speed",
                   "play_cli", "goto_command")  # fmt: skip
    goto.add_argument("name", help="pose name")
    goto.add_argument("--poses", required=True, help="pose file (TOML) written by teach")
    add_bus(goto)
    _motion(goto, "--speed", f"[rad/s] peak joint speed (default 0.3, at most "
            f"{RAMP_SPEED_CAP:g} without --force)")  # fmt: skip
    goto.add_argument("--log", default="goto_log.csv", help="log CSV (a .json summary beside it)")
    goto.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing file that stance did not write (never an input)",
    )

    teach = command("teach", "torque off one limb at a time and record poses by hand",
                    "teach", "teach_command")  # fmt: skip
    add_bus(teach)
    teach.add_argument("--poses", required=True, help="pose file to write (poses are merged)")

    cal = command(
        "calibrate",
        "guided check of each servo's zero tick and sign; writes a robot-file fragment",
        "teach",
        "calibrate_command",
    )
    add_bus(cal)
    cal.add_argument("--out", required=True, help="TOML fragment to write ([servos] table)")
    cal.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing file that stance did not write (never an input)",
    )
    cal.add_argument("--joints", default=None, help="comma-separated joints (default: all)")

    mtn = command("mtn", "RoboPlus motion files (.mtn): list, import a page, export",
                  "mtn", "mtn_command")  # fmt: skip
    mtn.add_argument("action", choices=("list", "import", "export"))
    mtn.add_argument("file", help=".mtn to list or import; a joint_trajectory.csv to export")
    mtn.add_argument("--page", default=None, help="import: page number or name")
    mtn.add_argument("--chain", action="store_true", help="import: follow the Next pages")
    mtn.add_argument("--out", default=None, help="import: CSV to write; export: .mtn to write")
    mtn.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing file that stance did not write (never an input)",
    )
    mtn.add_argument("--rate", type=float, default=100.0, help="import: CSV rows a second")
    mtn.add_argument("--max-duration", type=float, default=None,
                     help="import: [s] the longest motion imported (default 600)")  # fmt: skip
    mtn.add_argument("--step-time", type=float, default=0.2, help="export: seconds per step")

    delay = command(
        "return-delay",
        "set every servo's Return Delay Time (EEPROM; 0 us allows 100 Hz with read-back)",
        "commands",
        "return_delay",
    )
    add_bus(delay)
    delay.add_argument("--us", type=float, required=True, help="[us] 0 .. 508, in 2 us steps")

    relax = command("relax", "torque off on every servo", "commands", "relax")
    add_bus(relax)

    from stance.hardware.emulator_server import add_arguments

    emulate = sub.add_parser(
        "emulate",
        help="an emulated AX-12A bus on a pseudo-terminal (--physics: its servos drive the "
        "robot simulated in MuJoCo, the physics twin)",
        epilog=EXIT_CODES,
    )
    add_arguments(emulate)
    emulate.set_defaults(func=_lazy("stance.hardware.commands", "emulate"))
