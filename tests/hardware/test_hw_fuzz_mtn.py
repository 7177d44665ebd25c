"""Property tests (hypothesis): ``stance robot mtn import`` and ``list`` are total on .mtn files
near valid ones (issue 23, round three), beside the token-level cases of test_hw_fuzz.py.

Two valid motions, the RoboPlus fixture (BOM, three pages, checksum bytes) and one that
``export_text`` writes from a smooth trajectory (two chained pages), are mutated line-wise:
numbers replaced by huge, negative, non-ASCII-digit, NaN or out-of-range values, lines
deleted, duplicated, swapped or moved, a page's play parameters (Next, Repeat, Speed Rate)
drawn from their edges, pages and steps repeated past RoboPlus's counts, the file cut short,
random bytes spliced in, CRLF line ends, BOM and checksum bytes added or taken. The import
writes a trajectory ``play`` reads (finite, inside the joint limits, at most the play
budget's rows) or refuses in one line (exit 2, no CSV), never another exception; a motion
whose repeats and Speed Rate would make more rows than a play may have is refused from
its page list, before any row is made.
"""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings, target
from hypothesis import strategies as st

from stance.cli import main
from stance.errors import OptionError
from stance.hardware import mtn
from stance.hardware.budget import MAX_PLAY_ROWS
from stance.hardware.servo_map import ServoMap
from stance.hardware.trajectory_file import JointTrajectory, load_joint_trajectory
from stance.model.description import load_description

EXAMPLES = int(os.environ.get("STANCE_FUZZ_EXAMPLES", "300"))  # more: a longer hunt
FUZZ = settings(
    max_examples=max(EXAMPLES // 3, 20),
    deadline=None,  # an accepted case may write up to the play budget's rows
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
FIXTURE = Path(__file__).parent / "data" / "two_pages.mtn"
DESC = load_description(None)
SMAP = ServoMap.from_description(DESC)
NAMES = DESC.joint_names


def _exported() -> str:
    """A 2 s motion of both knees and hips, as ``mtn export --step-time 0.2`` writes it."""
    t = np.linspace(0.0, 2.0, 101)
    q = np.zeros((len(t), len(NAMES)))
    s = np.sin(np.pi * t / 2.0) ** 2
    for joint, amp in (
        ("r_knee", 0.4),
        ("l_knee", 0.3),
        ("r_hip_pitch", -0.2),
        ("l_hip_yaw", -0.1),
    ):
        q[:, NAMES.index(joint)] = amp * s
    traj = JointTrajectory("walk.csv", tuple(NAMES), t, q, np.arange(len(t)) + 2)
    return mtn.export_text(traj, SMAP, 0.2, "walk")


SOURCES = {
    "fixture": FIXTURE.read_bytes()[3:-2].decode(),  # no BOM, no checksum: drawn below
    "export": _exported(),
}
NUMBERS = ["0", "-1", "1", "7", "8", "255", "256", "1023", "4095", "4096", "99999999999999999999",
           "0.0", "0.072", "0.071", "2.04", "2.05", "0.01", "100", "1e308", "nan", "inf", "-0",
           "\u0663", "\u00b2", "\uff15", "1_0", "0x10", "+1", ""]  # fmt: skip
PLAY = st.tuples(
    st.sampled_from([0, 1, 2, 3, 4, 200, 255, 256]),  # next
    st.sampled_from([0, 1, 2, 255]),  # exit
    st.sampled_from([0, 1, 2, 50, 255, 256]),  # repeat
    st.sampled_from(["0.01", "0.05", "1.0", "2", "100", "0", "100.5", "nan", "-1"]),  # speed rate
    st.sampled_from([0, 32, 127, 128]),  # inertial force
).map(lambda p: "play_param=" + " ".join(map(str, p)))
LINE_OPS = ("number", "number", "delete", "duplicate", "swap", "move", "play", "play", "steps",
            "page", "chain", "pauses", "truncate")  # fmt: skip
PAUSES = ["0.000", "0.008", "0.2", "2.04", "2.05", "-0.008"]


@st.composite
def mutated(draw: st.DrawFn) -> tuple[str, bytes]:
    """(source name, file bytes) after 1-3 line edits and a drawn framing."""
    name = draw(st.sampled_from(sorted(SOURCES)))
    lines = SOURCES[name].split("\n")
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(LINE_OPS))
        event(f"edit: {op}")
        if not lines:
            break
        k = draw(st.integers(0, len(lines) - 1))
        if op == "number":
            spans = [m.span() for m in re.finditer(r"[0-9.]+", lines[k])]
            if spans:
                a, b = draw(st.sampled_from(spans))
                lines[k] = lines[k][:a] + draw(st.sampled_from(NUMBERS)) + lines[k][b:]
        elif op == "delete":
            del lines[k]
        elif op == "duplicate":
            lines.insert(k, lines[k])
        elif op in ("swap", "move"):
            j = draw(st.integers(0, len(lines) - 1))
            if op == "swap":
                lines[k], lines[j] = lines[j], lines[k]
            else:
                lines.insert(j, lines.pop(k))
        elif op == "play":
            plays = [i for i, x in enumerate(lines) if x.startswith("play_param=")]
            if plays:
                lines[draw(st.sampled_from(plays))] = draw(PLAY)
        elif op == "steps":  # a step repeated: up to past RoboPlus's 7 a page
            steps = [i for i, x in enumerate(lines) if x.startswith("step=")]
            if steps:
                i = draw(st.sampled_from(steps))
                lines[i:i] = [lines[i]] * draw(st.integers(1, 7))
        elif op == "page":  # a whole page repeated: up to past RoboPlus's 255 pages
            begins = [i for i, x in enumerate(lines) if x == "page_begin"]
            if begins:
                i = draw(st.sampled_from(begins))
                end = lines.index("page_end", i) + 1 if "page_end" in lines[i:] else len(lines)
                lines[i:i] = lines[i:end] * draw(st.sampled_from([1, 2, 254, 256]))
        elif op == "chain":  # every page's Next the page after it, one Repeat and Speed Rate
            plays = [i for i, x in enumerate(lines) if x.startswith("play_param=")]
            repeat = draw(st.sampled_from([1, 2, 255]))
            rate = draw(st.sampled_from(["0.01", "1.0", "100"]))
            for n, i in enumerate(plays):
                nxt = n + 2 if n + 1 < len(plays) else 0
                lines[i] = f"play_param={nxt} 0 {repeat} {rate} 32"
        elif op == "pauses":  # every step's Pause
            pause = draw(st.sampled_from(PAUSES))
            lines = [re.sub(r" [0-9.]+( [0-9.]+)$", rf" {pause}\1", x) if x.startswith("step=")
                     else x for x in lines]  # fmt: skip
        else:  # truncate
            text = "\n".join(lines)
            lines = text[: draw(st.integers(0, len(text)))].split("\n")
    text = "\n".join(lines)
    if draw(st.booleans()):
        text = text.replace("\n", "\r\n")
    data = text.encode()
    if draw(st.booleans()):
        data = mtn.BOM + data
    if draw(st.booleans()):
        data += draw(st.binary(min_size=1, max_size=2))  # RoboPlus's checksum, or a stray byte
    if draw(st.integers(0, 9)) == 0:
        at = draw(st.integers(0, len(data)))
        data = data[:at] + draw(st.binary(min_size=1, max_size=8)) + data[at:]
    return name, data


@pytest.fixture(scope="module")
def folder() -> Path:
    return Path(tempfile.mkdtemp(prefix="stance-fuzz-mtn-"))


def _refused_in_one_line(rc: int, err: str) -> None:
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("stance: error: "), (rc, err)


def import_total(path: Path, out: Path, capsys, page: str, chain: bool, rate: str) -> bool:
    """``mtn import``: a trajectory play takes, or one line, exit 2, no CSV; True: imported."""
    out.unlink(missing_ok=True)
    argv = ["robot", "mtn", "import", str(path), "--page", page, "--rate", rate, "--out", str(out)]
    rc = main(argv + (["--chain"] if chain else []))
    err = capsys.readouterr().err
    if rc != 0:
        _refused_in_one_line(rc, err)
        assert not out.exists()
        return False
    traj = load_joint_trajectory(out, NAMES)  # the checks of `stance robot play`
    assert 1 <= len(traj.t) <= MAX_PLAY_ROWS and np.all(np.isfinite(traj.q))
    lower = np.array([j.lower for j in DESC.joints])
    upper = np.array([j.upper for j in DESC.joints])
    assert np.all(traj.q >= lower - 1e-9) and np.all(traj.q <= upper + 1e-9)
    return True


def list_total(path: Path, capsys) -> None:
    rc = main(["robot", "mtn", "list", str(path)])
    err = capsys.readouterr().err
    if rc != 0:
        _refused_in_one_line(rc, err)


def test_the_sources_import(folder, capsys) -> None:
    """The start of every case: each source imports as a whole chain of its pages."""
    for name, text in SOURCES.items():
        path = folder / f"{name}.mtn"
        path.write_text(text)
        assert import_total(path, folder / "out.csv", capsys, "1", True, "100"), name


@FUZZ
@given(
    case=mutated(),
    page=st.sampled_from(["1", "2"]) | st.sampled_from(["3", "bow", "walk_2", "0", "\u00b2"]),
    chain=st.booleans(),
    rate=st.just("100") | st.sampled_from(["10", "1000", "0.5", "nan"]),
)
def test_a_mutated_motion_file_imports_or_is_one_line(case, page, chain, rate, folder, capsys):
    name, data = case
    event(f"source: {name}")
    path = folder / "m.mtn"
    path.write_bytes(data)
    ok = import_total(path, folder / "m.csv", capsys, page, chain, rate)
    event("imported" if ok else "refused")
    list_total(path, capsys)


# ------------------------------------------------------------- the row budget, by structure

STAND = "512 512 512 512 512 512 512 358 666 " + " ".join(["512"] * 17)
BOW = "512 512 512 512 512 512 512 358 666 512 512 453 571 395 629 571 453 " + " ".join(["512"] * 9)
HEAD = ["type=motion", "version=1.01", "enable=0 " + "1 " * 18 + "0 " * 6 + "0",
        "motor_type=" + " ".join(["0"] * 26)]  # fmt: skip
page_specs = st.tuples(
    st.sampled_from([7, 0, 1, 4]),  # steps
    st.sampled_from(["0.072", "0.5", "2.04"]),  # step time [s]
    st.sampled_from(["0.008", "0.000", "2.04"]),  # pause [s]
    st.sampled_from([255, 1, 2, 40]),  # repeat
    st.sampled_from(["100", "0.01", "0.5", "1.0"]),  # speed rate
)


def motion_text(n_pages: int, specs: list[tuple[int, str, str, int, str]]) -> str:
    """A valid .mtn of ``n_pages`` chained pages, page i after ``specs[i % len(specs)]``."""
    lines = list(HEAD)
    for i in range(n_pages):
        steps, time, pause, repeat, speed = specs[i % len(specs)]
        nxt = i + 2 if i + 1 < n_pages else 0
        lines += ["page_begin", f"name=p{i + 1}", f"play_param={nxt} 0 {repeat} {speed} 32"]
        lines += [f"step={(STAND, BOW)[k % 2]} {pause} {time}" for k in range(steps)]
        lines.append("page_end")
    return "\n".join(lines) + "\n"


@settings(FUZZ, max_examples=max(EXAMPLES // 2, 20))
@given(
    n_pages=st.sampled_from([1, 2, 7, 60, 100, 255]),
    specs=st.lists(page_specs, min_size=1, max_size=2),
    rate=st.sampled_from([100.0, 1.0, 10.0, 1000.0]),
)
def test_the_row_budget_bounds_the_rows_of_any_chain(n_pages, specs, rate, folder) -> None:
    """Valid motions from their structure (pages, steps, pauses, repeats, Speed Rates, all
    chained): the budget, computed from the page list, refuses the import before any row is
    made, or the rows made are within it (mtn_command's own calls, without the CSV)."""
    path = folder / "chain.mtn"
    path.write_text(motion_text(n_pages, specs))
    mf = mtn.load_mtn(path)
    assert len(mf.pages) == n_pages
    if not any(s[0] for s in specs[:n_pages]):
        event("no steps")
        return
    pages = mtn.page_sequence(mf, 1, chain=True)
    try:
        mtn._check_rows(pages, rate, str(path))
    except OptionError as exc:
        assert "above the cap of" in str(exc) and "\n" not in str(exc)
        event("refused by the budget")
        return
    t, q = mtn.to_trajectory(mf, pages, SMAP, rate)
    target(len(t) / MAX_PLAY_ROWS, label="rows of the cap")  # toward the cap's edge
    assert len(t) <= MAX_PLAY_ROWS and q.shape == (len(t), len(NAMES))
    event("imported" + (" (over 100 000 rows)" if len(t) > 100_000 else ""))


def test_found_chained_pages_with_pauses_are_held_to_the_budget(folder, capsys) -> None:
    """Found by the fuzz tests' design: 100 chained pages of 7 steps with pauses, each
    repeated 255 times at Speed Rate 100. The budget counted 7 rows a page (192 781 in
    all, under the cap of 200 000) where a step and its pause make two: the import wrote
    364 140 rows. Now refused from the page list; and a long chain's line names its pages
    in a few words (it printed 25 500 page numbers)."""
    path = folder / "pauses.mtn"
    path.write_text(motion_text(100, [(7, "0.072", "0.008", 255, "100")]))
    out = folder / "pauses.csv"
    out.unlink(missing_ok=True)
    argv = ["robot", "mtn", "import", str(path), "--page", "1", "--chain", "--out", str(out)]
    assert main(argv) == 2 and not out.exists()
    err = capsys.readouterr().err
    assert "3.71e+05 rows at 100 Hz, above the cap of 200000 rows" in err, err
    path.write_text(motion_text(30, [(7, "0.072", "0.008", 255, "100")]))
    assert main(argv) == 0
    said = capsys.readouterr().out
    assert "pages [1 x255, 2 x255, " in said and ", ... (7650 in all)], 109242 rows" in said
    assert len(said) < 300 and len(load_joint_trajectory(out, NAMES).t) == 109242
