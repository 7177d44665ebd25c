"""The owner's kit: teach poses by hand, and check each servo's zero and sign.

``stance robot teach --port P --poses FILE`` reads commands, one a line, on
standard input (a terminal or a script)::

    free JOINT   torque off on JOINT and every joint after it in its chain
                 (``free r_hip_yaw``: the right leg), the others hold where they are
    free all     torque off everywhere (hold the robot!)
    hold         torque on everywhere, holding the present pose
    save NAME    record the present pose (every servo joint) as NAME
    show         print the present pose
    done         (or end of input) hold everything and stop

Holding never moves a joint (unless it was moved by hand beyond the robot
file's limits: it then returns to them slowly): each servo's goal is set to
where it is, with a slow Moving Speed, before its torque goes on. The health
check runs first (a servo in wheel mode would spin when held). While it waits for a command,
and after each one, every servo is watched (``watch.Watcher``, reads 32..43 every
``HOLD_WATCH_PERIOD``): an error bit, a reset or lost torque, or a load, temperature or
supply past its bound for 3 reads stops the teach in one line (exit 1) with that servo's
torque off and the others holding (release: ``stance robot relax``). Every ``save`` rewrites the pose
file at once (merged with the poses it had; a saved pose replaces one of the
same name), so an interruption loses nothing. ``stance robot goto NAME``
plays a pose back.

``stance robot calibrate --port P --out FRAGMENT.toml`` is a guided check of the
robot file's ``[servos]`` table, torque off throughout, after the health check: first the
whole robot in
its zero pose (q = 0 of the joint table) gives every zero tick; then each
joint moved by hand in its positive direction (described from the joint
table: which way the far end of the limb goes by the right-hand rule about
the joint's axis) gives its sign, measured rather than inferred from
left/right symmetry. The fragment lists the measured zero and sign of each
joint beside the robot file's, for the owner to paste in. Input that ends before the
last joint writes nothing (exit 1): a fragment of a calibration never finished is not one.
"""

from __future__ import annotations

import argparse
import select
import sys
from pathlib import Path

import numpy as np

from stance.errors import HardwareError, OptionError
from stance.hardware import budget as bb
from stance.hardware import protocol as p
from stance.hardware import session
from stance.hardware.bus import Bus, ServoFault
from stance.hardware.commands import present_pose
from stance.hardware.health import health_check
from stance.hardware.options import check_output_file
from stance.hardware.poses import NAME, Pose, load_poses, write_poses
from stance.hardware.servo_map import ServoMap
from stance.hardware.watch import Sample, Watcher
from stance.model.description import RobotDescription, ServoSafety
from stance.output_files import replacing

HOLD_SPEED = 0.3  # [rad/s] Moving Speed while holding a taught pose (a stale read moves slowly)
HOLD_WATCH_PERIOD = 0.2  # [s] every servo is read this often while teach waits (5 Hz)
MIN_CALIBRATION_MOVE = 0.17  # [rad] (10 deg) a sign test moves at least this much
TRIES = 3
DIRECTIONS = {0: ("forward", "backward"), 1: ("to the robot's left", "to the robot's right"),
              2: ("up", "down")}  # fmt: skip


def ask(prompt: str, watch: HoldWatch | None = None) -> str | None:
    """One line from standard input (None at its end); with ``watch``, the servos are
    watched before it and every ``HOLD_WATCH_PERIOD`` while it waits (a stream that cannot
    be waited on, a test's, is watched once a line)."""
    print(prompt, flush=True)
    if watch is not None:
        watch.once()
        try:
            fd = sys.stdin.fileno()
        except (AttributeError, OSError, ValueError):
            fd = None
        while fd is not None and not select.select([fd], [], [], HOLD_WATCH_PERIOD)[0]:
            watch.once()
    line = sys.stdin.readline()
    return line.strip() if line else None


class HoldWatch:
    """The watch of a teach session: every servo read (32..43), bounds as in a play, no
    tracking (a free joint is moved by hand). A fault turns that servo's torque off, leaves
    the others holding, and ends the session in one line (exit 1)."""

    def __init__(self, bus: Bus, smap: ServoMap, safety: ServoSafety):
        cost = bb.read_time(smap, p.WATCH_LENGTH, bus.return_delay, bus.info.latency or 0.0)
        plan = bb.watch_plan(smap, 1.0 / HOLD_WATCH_PERIOD, cost, measured=False)
        self.bus, self.smap = bus, smap
        self.watcher = Watcher(bus, smap, safety, plan)
        self.reads = 0

    def held(self, speeds: dict[int, int]) -> None:
        """The Moving Speeds just sent (a servo that reads 0 later was reset)."""
        self.watcher.note_goals(None, speeds)

    def once(self) -> None:
        samples: dict[int, Sample] = {}
        try:
            self.watcher.read(None, samples)
        except ServoFault as exc:
            self.stop(exc)
        self.reads += 1

    def stop(self, exc: ServoFault) -> None:
        label = self.smap.label(exc.servo_id)
        try:  # an alarm's error bit answers the WRITE too: read it back, bits aside
            try:
                self.bus.write(exc.servo_id, p.ADDR_TORQUE_ENABLE, bytes([0]))
            except ServoFault as again:
                if again.kind != "error":
                    raise
            off = self.bus.read_raw(exc.servo_id, p.ADDR_TORQUE_ENABLE, 1)[0][0] == 0
        except HardwareError:
            off = False
        if off:
            state = f"torque off on {label}, the other servos hold where they are"
        else:
            state = f"torque off could not be confirmed on {label}; the others hold"
        raise HardwareError(
            f"teach stopped: {exc}; {state} (release: stance robot relax)"
        ) from None


def subtree(desc: RobotDescription, joint: str) -> list[str]:
    """``joint`` and every joint after it in its chain."""
    return [j.name for j in desc.joints if joint in desc.chain(j.name)]


def limbs(desc: RobotDescription) -> list[str]:
    """The joints attached to the base: one limb each."""
    return [j.name for j in desc.joints if j.parent == desc.base]


def hold(bus: Bus, smap: ServoMap, ids: list[int], watch: HoldWatch | None = None) -> None:
    """Torque on ``ids`` with the goal where each servo is, clipped into the robot file's
    limits (a joint moved by hand beyond them returns at ``HOLD_SPEED``; none is ever
    commanded outside them)."""
    if not ids:
        return
    present = bus.read_positions(ids)
    lo, hi = smap.tick_bounds()
    index = {c.id: j for j, c in enumerate(smap.channels)}
    goals = {i: int(np.clip(t, lo[index[i]], hi[index[i]])) for i, t in present.items()}
    speed = int(smap.speed_units(np.array([HOLD_SPEED]))[0])
    bus.write_goals(goals, {i: speed for i in ids})
    bus.set_torque(ids, True)
    if watch is not None:
        watch.held({i: speed for i in ids})


def teach_command(args: argparse.Namespace) -> int:
    desc, smap = session.robot(args)
    session.check_bus_options(args)
    out = check_output_file(args.poses, "--poses")
    poses: dict[str, Pose] = load_poses(out, smap) if out.exists() else {}
    ids = {c.joint: c.id for c in smap.channels}
    with session.open_bus(args, smap) as bus:
        health_check(bus, smap, desc.servo_safety).raise_if_unfit(bus.path)  # holding = torque on
        watch = HoldWatch(bus, smap, desc.servo_safety)
        print(f"teach: limbs {', '.join(limbs(desc))}; commands: free JOINT|all, hold, "
              "save NAME, show, done")  # fmt: skip
        try:
            saved = _commands(bus, smap, desc, poses, out, watch)
            hold(bus, smap, list(ids.values()), watch)
            watch.once()
        except ServoFault as exc:  # a command's own read or write: stopped as the watch does
            watch.stop(exc)
    print(f"{saved} pose(s) saved in {out}; holding every joint (release: stance robot relax)")
    return 0


def _commands(
    bus: Bus,
    smap: ServoMap,
    desc: RobotDescription,
    poses: dict[str, Pose],
    out: Path,
    watch: HoldWatch,
) -> int:
    """Run the commands until ``done`` or the end of input; the number of poses saved."""
    ids = {c.joint: c.id for c in smap.channels}
    saved = 0
    while (line := ask("teach>", watch)) is not None:
        cmd, _, arg = line.partition(" ")
        arg = arg.strip()
        if cmd == "done":
            break
        if cmd == "free" and (arg == "all" or arg in ids):
            limp = list(ids) if arg == "all" else [j for j in subtree(desc, arg) if j in ids]
            hold(bus, smap, [ids[j] for j in ids if j not in limp], watch)
            bus.set_torque([ids[j] for j in limp], False)
            print(f"torque off: {', '.join(limp)}")
        elif cmd == "hold" and not arg:
            hold(bus, smap, list(ids.values()), watch)
            print("holding every joint")
        elif cmd == "show" and not arg:
            for c, q in zip(smap.channels, present_pose(bus, smap), strict=True):
                print(f"{c.joint:<18} {q + 0.0:+.4f}")
        elif cmd == "save" and NAME.fullmatch(arg):
            saved += _save(bus, smap, arg, poses, out)
        else:
            print(f"not a command: {line!r} (free JOINT|all, hold, save NAME, show, done)")
    return saved


def _save(bus: Bus, smap: ServoMap, name: str, poses: dict[str, Pose], out: Path) -> int:
    q = present_pose(bus, smap)
    outside = [
        c.joint for c, x in zip(smap.channels, q, strict=True) if not c.lower <= x <= c.upper
    ]
    if outside:
        print(f"not saved: {', '.join(outside)} outside the robot file's limits")
        return 0
    poses[name] = {c.joint: float(x) for c, x in zip(smap.channels, q, strict=True)}
    write_poses(out, poses, smap.robot)
    print(f"saved {name!r} in {out}")
    return 1


# ----------------------------------------------------------------------------- calibrate


def _origins(desc: RobotDescription) -> dict[str, np.ndarray]:
    """Joint origins at q = 0 in the base frame (GRyMA: every frame base-aligned at q = 0)."""
    out: dict[str, np.ndarray] = {desc.base: np.zeros(3)}
    for j in desc.joints:  # parents come first
        out[j.name] = out[j.parent] + np.array(j.d)
    return out


def positive_motion(desc: RobotDescription, joint: str) -> str:
    """Which way the far end of ``joint``'s limb moves when ``joint`` turns positive."""
    origins = _origins(desc)
    below = subtree(desc, joint)
    feet = [f for f in desc.feet if f.joint in below]
    if feet:
        tip, what = (
            origins[feet[0].joint] + np.array(feet[0].contact_point),
            f"the toe of foot {feet[0].name!r}",
        )
    else:
        leaf = desc.joint(below[-1])
        tip, what = origins[leaf.name] + np.array(leaf.inertial.com), f"the end of {leaf.name}"
    j = desc.joint(joint)
    v = np.cross(np.array(j.axis), tip - origins[joint])
    if not j.revolute or np.linalg.norm(v) < 1e-9:
        return f"positive along/about its axis {j.axis}"
    k = int(np.argmax(np.abs(v)))
    return f"{what} moves {DIRECTIONS[k][0 if v[k] > 0 else 1]}"


CALIBRATE_MARK = b"# stance robot calibrate"  # how --out recognises a fragment it wrote


def calibrate_command(args: argparse.Namespace) -> int:
    desc, smap = session.robot(args)
    session.check_bus_options(args)
    from stance.output_files import starts_with

    recognise = starts_with(CALIBRATE_MARK, lines=1)
    out = check_output_file(args.out, "--out", overwrite=args.overwrite, recognise=recognise)
    names = [c.joint for c in smap.channels]
    joints = names if args.joints is None else [j.strip() for j in args.joints.split(",")]
    bad = [j for j in joints if j not in names]
    if bad:
        raise OptionError(
            f"--joints: {', '.join(bad)} not servo joints (valid: {', '.join(names)})"
        )
    with session.open_bus(args, smap) as bus:
        health_check(bus, smap, desc.servo_safety).raise_if_unfit(bus.path)
        bus.broadcast_write(p.ADDR_TORQUE_ENABLE, bytes([0]))
        bus.set_torque(smap.ids, False)
        if ask("torque off. Put the robot in its zero pose (q = 0 of the joint table), "
               "then press Enter") is None:  # fmt: skip
            raise HardwareError(
                "calibrate: input ended before the zero pose was taken; nothing written, "
                "torque is off on every servo"
            )
        zero = bus.read_positions(smap.ids)
        found: dict[str, tuple[int, int | None]] = {}
        for j in joints:
            c = smap.channels[names.index(j)]
            found[j] = (zero[c.id], _sign(bus, smap, desc, c.joint, c.id, zero[c.id]))
    text = _fragment(smap, found, args.port)
    with replacing(out, "--out") as tmp:
        tmp.write_text(text, encoding="utf-8")
    changed = [line for line in text.splitlines() if "differs" in line]
    print(f"wrote {out}: {len(found)} joint(s), {len(changed)} differ from the robot file")
    for line in changed:
        print(line.split("#", 1)[1].strip())
    print("torque is off on every servo")
    return 0


def _sign(
    bus: Bus, smap: ServoMap, desc: RobotDescription, joint: str, sid: int, zero: int
) -> int | None:
    need = int(np.ceil(MIN_CALIBRATION_MOVE / smap.resolution))
    for _ in range(TRIES):
        line = ask(f"{joint} (ID {sid}): move it about 20 deg in its positive direction "
                   f"({positive_motion(desc, joint)}), hold it, press Enter (s: skip)")  # fmt: skip
        if line is None:
            raise HardwareError(
                f"calibrate: input ended at {joint} (ID {sid}) before its sign was taken; "
                "nothing written, torque is off on every servo"
            )
        if line == "s":
            return None
        delta = bus.read_positions([sid])[sid] - zero
        if abs(delta) >= need:
            return 1 if delta > 0 else -1
        print(f"moved {abs(delta)} ticks, less than {need} ({MIN_CALIBRATION_MOVE:g} rad): again")
    return None


def _fragment(smap: ServoMap, found: dict[str, tuple[int, int | None]], port: str) -> str:
    lines = [
        f"{CALIBRATE_MARK.decode()} on {port}: zero = tick in the zero pose, sign = direction",
        "# of a positive move by hand; paste into the robot file's [servos] table",
        "[servos]",
    ]
    for c in smap.channels:
        if c.joint not in found:
            continue
        zero, sign = found[c.joint]
        s = sign if sign is not None else c.sign
        note = f"file: zero {c.zero}, sign {c.sign:+d}"
        diff = []
        if zero != c.zero:
            diff.append(
                f"zero {zero - c.zero:+d} ticks ({(zero - c.zero) * smap.resolution:+.3f} rad)"
            )
        if sign is None:
            diff.append("sign not measured (kept)")
        elif sign != c.sign:
            diff.append("sign reversed")
        tail = f"  # {c.joint} differs: {', '.join(diff)}; {note}" if diff else f"  # {note}"
        lines.append(f"{c.joint} = {{ id = {c.id}, zero = {zero}, sign = {s} }}{tail}")
    return "\n".join(lines) + "\n"
