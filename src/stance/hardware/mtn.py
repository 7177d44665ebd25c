"""RoboPlus Motion (``.mtn``) files: list pages, import one as a joint trajectory, export.

Sources:

* [RPM] ROBOTIS e-manual, "R+ Motion 1.0",
  https://emanual.robotis.com/docs/en/software/rplus1/motion/ : a motion is
  up to 255 pages of at most 7 steps; a step is a pose (a position for each
  Dynamixel ID 0..25), a *Time* (from the start to the end of the step,
  0.072 .. 2.04 s) and a *Pause* (after the step, 0 .. 2.04 s), both in
  0.008 s increments; a page has Next and Exit pages, a Repeat Time, a Speed
  Rate (playback speed of the whole page, 1.0 = normal), a Ctrl Inertial
  Force (0..127, default 32) and a Joint Softness level (1..7) per ID.
* [RS] RoboSavvy forum, "Motion File Editing Issue" (2011),
  https://forum.robosavvy.com/viewtopic.php?f=5&t=7257 : the file starts with
  the UTF-8 byte-order mark EF BB BF, then ``type=motion`` and
  ``version=1.01``, and RoboPlus checks a two-byte checksum at its end (the
  algorithm is not given there).
* The line syntax is not documented by ROBOTIS; it is plain text (seen in the
  files RoboPlus writes, e.g. ``data/mtn/bio_gp_mine.mtn`` of
  github.com/sehoonha/bioloidgp)::

      type=motion
      version=1.01
      enable=E0 .. E25               1 where an ID is used
      motor_type=M0 .. M25
      page_begin                     pages in order: page 1, 2, ...
      name=NAME
      compliance=C0 .. C25           joint softness level per ID
      play_param=NEXT EXIT REPEAT SPEED_RATE INERTIAL_FORCE
      step=P0 .. P25 PAUSE TIME      positions [tick] per ID, then [s]
      page_end

Import (``stance robot mtn import FILE --page N [--chain] --out CSV``): the
robot file's servo IDs must all be enabled, and no other; ticks become radians
through the robot file's servo map (zero and sign), each checked against the
joint's limits. The page's first pose is row 0 (``play`` ramps there slowly
and holds its Pause); every next step moves *linearly* to its pose in
Time / Speed Rate, then holds for Pause / Speed Rate; the page repeats Repeat
Time times; with ``--chain`` the Next pages follow until Next is 0 or a page
comes again (walking pages loop). ROBOTIS' player also smooths the speed at
each step by the Ctrl Inertial Force, which is not documented well enough to
reproduce: the linear path is its unsmoothed limit (never faster between two
poses than the step's mean speed; speeds jump at the steps). The CSV has a row
every 1 / ``--rate`` s plus one at every step, so ``play`` reproduces the
keyframes exactly, and checks it like any other motion.

Export (``stance robot mtn export CSV --out FILE``): keyframes every
``--step-time`` (a multiple of 0.008 s in 0.072 .. 2.04) and the last row, 7
steps a page, pages chained by Next. No checksum is written, since its
algorithm is undocumented: RoboPlus Motion may refuse the file; stance and
parsers that ignore the checksum read it.
"""

from __future__ import annotations

import argparse
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stance.errors import MotionFileError, OptionError
from stance.hardware import session
from stance.hardware.options import check_motion_duration, check_output_file
from stance.hardware.servo_map import ServoMap
from stance.hardware.trajectory_file import (
    JointTrajectory,
    load_joint_trajectory,
    write_joint_trajectory,
)
from stance.output_files import atomic_file

IDS = 26  # a motion addresses IDs 0..25
STEP_UNIT = 0.008  # [s]
MIN_TIME, MAX_TIME, MAX_PAUSE = 0.072, 2.04, 2.04  # [s]
MAX_STEPS, MAX_PAGES = 7, 255
MAX_MTN_BYTES = 4 << 20
BOM = b"\xef\xbb\xbf"


@dataclass(frozen=True)
class Step:
    positions: tuple[int, ...]  # [tick] per ID 0..25
    pause: float  # [s]
    time: float  # [s]


@dataclass(frozen=True)
class Page:
    number: int
    name: str
    next: int
    exit: int
    repeat: int
    speed_rate: float
    inertial_force: int
    steps: tuple[Step, ...]
    line: int  # where it starts in the file


@dataclass(frozen=True)
class MotionFile:
    source: str
    enable: tuple[int, ...]
    pages: dict[int, Page]


def _decimal(x: str) -> bool:
    """ASCII digits only: str.isdigit() also takes '²', which int() refuses (issue 23)."""
    return x.isascii() and x.isdigit()


def _ints(src: str, n: int, key: str, text: str, count: int, lo: int, hi: int) -> list[int]:
    parts = text.split()
    if len(parts) != count or not all(_decimal(x) for x in parts):
        raise MotionFileError(f"{src}: line {n}: {key}: valid: {count} integers, got {text[:60]!r}")
    values = [int(x) for x in parts]
    bad = [v for v in values if not lo <= v <= hi]
    if bad:
        raise MotionFileError(f"{src}: line {n}: {key}: {bad[0]} outside {lo}..{hi}")
    return values


def _float(src: str, n: int, key: str, text: str, lo: float, hi: float) -> float:
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and lo - 1e-9 <= v <= hi + 1e-9):
        raise MotionFileError(f"{src}: line {n}: {key}: {text[:20]!r}; valid: {lo:g} .. {hi:g}")
    return v


def _text(src: str) -> str:
    try:
        if not Path(src).is_file():
            raise MotionFileError(f"{src}: no such file (valid: a RoboPlus .mtn motion file)")
        if os.stat(src).st_size > MAX_MTN_BYTES:
            raise MotionFileError(f"{src}: larger than a motion file may be (4 MiB)")
        data = Path(src).read_bytes()
    except OSError as exc:
        raise MotionFileError(f"{src}: cannot read it ({exc.strerror})") from None
    data = data.removeprefix(BOM)
    end = data.rfind(b"\n") + 1
    if 0 < len(data) - end <= 2 and b"=" not in data[end:]:
        data = data[:end]  # RoboPlus's two-byte checksum [RS]
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise MotionFileError(f"{src}: line {line}: not UTF-8 text (valid: a .mtn)") from None


def load_mtn(path: str | Path) -> MotionFile:
    """Read a .mtn (see the module docstring); any bytes give pages or one MotionFileError."""
    src = str(path)
    head: dict[str, str] = {}
    enable: list[int] = []
    pages: dict[int, Page] = {}
    page: dict[str, object] | None = None
    for n, raw in enumerate(_text(src).split("\n"), start=1):
        line = raw.strip()
        if not line:
            continue
        key, eq, value = line.partition("=")
        if key == "page_begin" and not eq:
            if page is not None:
                raise MotionFileError(f"{src}: line {n}: page_begin inside a page")
            page = {"line": n, "steps": [], "name": "", "play": None}
            continue
        if key == "page_end" and not eq:
            if page is None:
                raise MotionFileError(f"{src}: line {n}: page_end without page_begin")
            if len(pages) >= MAX_PAGES:
                raise MotionFileError(f"{src}: line {n}: more than {MAX_PAGES} pages")
            pages[len(pages) + 1] = _page(src, len(pages) + 1, page)
            page = None
            continue
        if not eq:
            raise MotionFileError(f"{src}: line {n}: {line[:40]!r} is not KEY=VALUE")
        if page is None:
            if key not in ("type", "version", "enable", "motor_type"):
                raise MotionFileError(f"{src}: line {n}: {key[:40]!r}: unknown key outside a "
                                      "page (valid: type, version, enable, motor_type)")  # fmt: skip
            head[key] = value.strip()
            if key == "enable":
                enable = _ints(src, n, key, value, IDS, 0, 1)
            elif key == "motor_type":
                _ints(src, n, key, value, IDS, 0, 255)
        elif key == "name":
            page["name"] = value.strip()
        elif key == "compliance":
            _ints(src, n, key, value, IDS, 0, 7)
        elif key == "play_param":
            parts = value.split()
            if len(parts) != 5:
                raise MotionFileError(f"{src}: line {n}: play_param: valid: NEXT EXIT REPEAT "
                                      "SPEED_RATE INERTIAL_FORCE")  # fmt: skip
            nxt, ext, rep = _ints(src, n, key, " ".join(parts[:3]), 3, 0, MAX_PAGES)
            rate = _float(src, n, "speed rate", parts[3], 0.01, 100.0)
            force = _ints(src, n, "inertial force", parts[4], 1, 0, 127)[0]
            page["play"] = (nxt, ext, max(1, rep), rate, force)
        elif key == "step":
            parts = value.split()
            if len(parts) != IDS + 2:
                raise MotionFileError(f"{src}: line {n}: step: valid: {IDS} positions, PAUSE, "
                                      f"TIME; got {len(parts)} values")  # fmt: skip
            pos = _ints(src, n, "step position", " ".join(parts[:IDS]), IDS, 0, 4095)
            pause = _float(src, n, "step pause", parts[IDS], 0.0, MAX_PAUSE)
            time = _float(src, n, "step time", parts[IDS + 1], MIN_TIME, MAX_TIME)
            steps = page["steps"]
            assert isinstance(steps, list)
            steps.append(Step(tuple(pos), pause, time))
        else:
            raise MotionFileError(f"{src}: line {n}: {key[:40]!r}: unknown key in a page "
                                  "(valid: name, compliance, play_param, step)")  # fmt: skip
    if page is not None:
        raise MotionFileError(f"{src}: page from line {page['line']} has no page_end")
    if head.get("type") != "motion":
        raise MotionFileError(f"{src}: type: {head.get('type')!r}; valid: 'motion' [RoboPlus]")
    if not enable:
        raise MotionFileError(f"{src}: enable: missing (valid: {IDS} flags 0/1)")
    return MotionFile(src, tuple(enable), pages)


def _page(src: str, number: int, page: dict[str, object]) -> Page:
    play = page["play"] or (0, 0, 1, 1.0, 32)
    assert isinstance(play, tuple)
    steps = page["steps"]
    assert isinstance(steps, list)
    if len(steps) > MAX_STEPS:
        raise MotionFileError(
            f"{src}: page {number} (line {page['line']}): {len(steps)} steps; valid: at most "
            f"{MAX_STEPS} [RoboPlus]"
        )
    nxt, ext, rep, rate, force = play
    line = int(str(page["line"]))
    return Page(number, str(page["name"]), nxt, ext, rep, rate, force, tuple(steps), line)


def page_sequence(mf: MotionFile, start: int, chain: bool) -> list[Page]:
    """``start`` (repeated as its Repeat Time says), then its Next pages with ``chain``."""
    out, seen, number = [], set(), start
    while number and number not in seen:
        if number not in mf.pages:
            raise MotionFileError(f"{mf.source}: page {number}: no such page (1..{len(mf.pages)})")
        seen.add(number)
        page = mf.pages[number]
        out += [page] * page.repeat
        number = page.next if chain else 0
    if not any(p.steps for p in out):
        raise MotionFileError(f"{mf.source}: page {start}: no steps to play")
    return out


def keyframes(mf: MotionFile, pages: list[Page], smap: ServoMap) -> tuple[np.ndarray, np.ndarray]:
    """Times [s] and joint angles [rad] (servo map order) of every step of ``pages``."""
    used = {i for i, e in enumerate(mf.enable) if e}
    extra, missing = sorted(used - set(smap.ids)), sorted(set(smap.ids) - used)
    if extra or missing:
        raise MotionFileError(
            f"{mf.source}: enable: IDs {extra or missing} are "
            f"{'enabled but not in the robot file' if extra else 'servos of the robot file but not enabled'}"
            f" (valid: exactly the robot file's IDs {sorted(smap.ids)})"
        )
    times: list[float] = []
    poses: list[np.ndarray] = []
    seen: dict[tuple[int, int], np.ndarray] = {}  # a repeated page's poses, checked once
    t = 0.0
    for page in pages:
        for k, step in enumerate(page.steps):
            q = seen.get((page.number, k))
            if q is None:
                q = seen[page.number, k] = _pose(mf, page, k, step, smap)
            if times:
                t += step.time / page.speed_rate
            times.append(t)
            poses.append(q)
            if step.pause > 0:
                t += step.pause / page.speed_rate
                times.append(t)
                poses.append(q)
    return np.array(times), np.array(poses)


def _pose(mf: MotionFile, page: Page, k: int, step: Step, smap: ServoMap) -> np.ndarray:
    """Step ``k``'s joint angles [rad] (servo map order), each inside its joint's limits."""
    ticks = np.array([step.positions[i] for i in smap.ids])
    q = smap.to_rad(ticks)
    for j, c in enumerate(smap.channels):
        if not c.lower <= q[j] <= c.upper:
            raise MotionFileError(
                f"{mf.source}: page {page.number} ({page.name}) step {k + 1}: "
                f"{smap.label(c.id)} tick {ticks[j]} = {q[j]:.4f} rad is outside its "
                f"limits [{c.lower:.4f}, {c.upper:.4f}] rad"
            )
    return q


def to_trajectory(
    mf: MotionFile, pages: list[Page], smap: ServoMap, rate: float
) -> tuple[np.ndarray, np.ndarray]:
    """Rows every 1 / rate s plus one at every step: (t, q) with q over *all* joints."""
    tk, qk = keyframes(mf, pages, smap)
    grid = np.arange(int(math.floor(tk[-1] * rate)) + 1) / rate
    t = np.unique(np.round(np.concatenate([grid, tk]), 6))  # the CSV keeps 6 decimals
    q = np.zeros((len(t), len(smap.joint_names)))
    for j, col in enumerate(smap.columns):
        q[:, col] = np.interp(t, tk, qk[:, j])
    return t, q + 0.0  # + 0.0: no "-0" in the CSV


def export_text(traj: JointTrajectory, smap: ServoMap, step_time: float, name: str) -> str:
    """The .mtn text of a trajectory: keyframes every ``step_time``, 7 steps a page."""
    if not math.isfinite(step_time):
        raise OptionError(f"--step-time {step_time:g}: valid: {MIN_TIME} .. {MAX_TIME} s")
    units = round(step_time / STEP_UNIT)
    step_time = units * STEP_UNIT
    if not (MIN_TIME - 1e-9 <= step_time <= MAX_TIME + 1e-9):
        raise OptionError(f"--step-time {step_time:g}: valid: {MIN_TIME} .. {MAX_TIME} s")
    t = np.append(np.arange(traj.t[0], traj.t[-1], step_time), traj.t[-1])
    q = np.column_stack([np.interp(t, traj.t, traj.q[:, c]) for c in smap.columns])
    ticks = smap.goal_ticks(q)
    n_pages = math.ceil(len(t) / MAX_STEPS)
    if n_pages > MAX_PAGES:
        raise OptionError(f"--step-time {step_time:g}: {n_pages} pages, more than {MAX_PAGES}")
    enable = [1 if i in smap.ids else 0 for i in range(IDS)]
    lines = ["type=motion", "version=1.01", "enable=" + " ".join(map(str, enable)),
             "motor_type=" + " ".join(["0"] * IDS)]  # fmt: skip
    for page in range(n_pages):
        rows = range(page * MAX_STEPS, min(len(t), (page + 1) * MAX_STEPS))
        nxt = page + 2 if page + 1 < n_pages else 0
        lines += ["page_begin", f"name={name}_{page + 1}", "compliance=" + " ".join(["5"] * IDS),
                  f"play_param={nxt} 0 1 1.0 32"]  # fmt: skip
        for k in rows:
            pos = [512] * IDS
            for j, sid in enumerate(smap.ids):
                pos[sid] = int(ticks[k, j])
            dt = step_time if k == 0 else t[k] - t[k - 1]
            dt = min(MAX_TIME, max(MIN_TIME, round(dt / STEP_UNIT) * STEP_UNIT))
            lines.append("step=" + " ".join(map(str, pos)) + f" 0.000 {dt:.3f}")
        lines.append("page_end")
    return "\n".join(lines) + "\n"


def _first_line(p: Path) -> bytes:
    with p.open("rb") as fh:
        return fh.readline(1 << 16).rstrip(b"\r\n")


def _write(out: Path, data: bytes) -> None:
    """Through a temporary file beside ``out``: a full disk or a signal leaves no ``.tmp``
    and the previous file as it was (one line, exit 1)."""
    with atomic_file(out, "--out", overwrite=True) as tmp:  # the caller checked ``out``
        tmp.write_bytes(data)


def duration(pages: list[Page]) -> float:
    """[s] how long ``pages`` play (their steps' times and pauses over the Speed Rate), from
    the page list alone, before any row is made."""
    total, first = 0.0, True
    for page in pages:
        for step in page.steps:
            total += (0.0 if first else step.time) / page.speed_rate
            total += step.pause / page.speed_rate
            first = False
    return total


def _check_rows(pages: list[Page], rate: float, src: str) -> None:
    """A motion of more rows than a play may have is refused before it is made (255 repeats
    at Speed Rate 0.01 exhausted memory, issue 23): the player's own cap. The rows are
    :func:`to_trajectory`'s at most: the grid's, and one for every step and every pause
    (7 a page was assumed before, so that 100 chained pages of 7 steps with pauses at Speed
    Rate 100 wrote 364 140 rows past the cap of 200 000, issue 23's fuzz tests)."""
    from stance.hardware.budget import MAX_PLAY_ROWS

    seconds = duration(pages)
    keys = sum(len(p.steps) + sum(s.pause > 0 for s in p.steps) for p in pages)
    rows = math.floor(seconds * rate) + 1 + keys
    if rows > MAX_PLAY_ROWS:
        raise OptionError(
            f"mtn import {src}: the pages play {seconds:.6g} s = {rows:.3g} rows at "
            f"{rate:g} Hz, above the cap of {MAX_PLAY_ROWS} rows a play may have (valid: a "
            "lower --rate, or fewer pages or repeats)"
        )


def _played(pages: list[Page], most: int = 8) -> str:
    """The pages in the order they play, a repeated page once with its count: ``[1, 2 x3]``
    (a chain of 100 pages repeated 255 times printed 25 500 numbers on one line)."""
    runs: list[list[int]] = []
    for p in pages:
        if runs and runs[-1][0] == p.number:
            runs[-1][1] += 1
        else:
            runs.append([p.number, 1])
    shown = [f"{n} x{k}" if k > 1 else str(n) for n, k in runs[:most]]
    more = f", ... ({len(pages)} in all)" if len(runs) > most else ""
    return "[" + ", ".join(shown) + more + "]"


def mtn_command(args: argparse.Namespace) -> int:
    _, smap = session.robot(args)
    if args.action == "list":
        mf = load_mtn(args.file)
        for page in mf.pages.values():
            if page.steps:
                print(f"page {page.number:>3} {page.name!r}: {len(page.steps)} steps, next "
                      f"{page.next}, exit {page.exit}, repeat {page.repeat}, x{page.speed_rate:g}")  # fmt: skip
        return 0
    if args.out is None:
        raise OptionError(f"mtn {args.action}: --out is required")
    if args.action == "export":  # a .mtn is replaced only with --overwrite: RoboPlus's own
        out = check_output_file(args.out, "--out", overwrite=args.overwrite, inputs=[args.file])
    else:  # a CSV: replaced when it is a trajectory of this robot as stance writes it
        header = ",".join(["time", *smap.joint_names]).encode()
        out = check_output_file(args.out, "--out", overwrite=args.overwrite, inputs=[args.file],
                                recognise=lambda p: _first_line(p) == header)  # fmt: skip
    if args.action == "export":
        traj = load_joint_trajectory(args.file, smap.joint_names)
        text = export_text(traj, smap, args.step_time, Path(args.file).stem[:20] or "motion")
        _write(out, BOM + text.encode())
        print(f"wrote {out}: {text.count('step=')} steps (no RoboPlus checksum: see docs)")
        return 0
    if args.page is None:
        raise OptionError("mtn import: --page N or NAME is required (see: stance robot mtn list)")
    mf = load_mtn(args.file)
    names = {p.name: n for n, p in mf.pages.items()}
    start = int(args.page) if _decimal(args.page) else names.get(args.page, -1)
    if start not in mf.pages:
        raise OptionError(f"--page {args.page!r}: no such page in {args.file} (1..{len(mf.pages)})")
    if not (math.isfinite(args.rate) and 1.0 <= args.rate <= 1000.0):
        raise OptionError(f"--rate {args.rate:g}: valid: [1, 1000] rows a second")
    pages = page_sequence(mf, start, args.chain)
    _check_rows(pages, args.rate, args.file)
    check_motion_duration(duration(pages), args.max_duration, f"mtn import {args.file}")
    t, q = to_trajectory(mf, pages, smap, args.rate)
    with atomic_file(out, "--out", overwrite=True) as tmp:  # checked above; no .tmp left
        write_joint_trajectory(tmp, t, q, smap.joint_names)
    print(f"wrote {out}: pages {_played(pages)}, {len(t)} rows over {t[-1]:.3f} s; "
          f"play it with: stance robot play {out} --port PORT")  # fmt: skip
    return 0
