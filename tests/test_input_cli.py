"""Bad command lines and budgets (issue 10): one line naming the flag, exit 2, nothing run.

Budgets: every command computes how many steps, samples or grid points it will run
before allocating, and refuses past its cap (``stance.budgets``). The blow-up cases of
the issue exit 2 at once, also in a process limited to 4 GiB of address space.
"""

from __future__ import annotations

import pytest

from capped_child import PEAK_RSS_BOUND, run_capped
from input_cases import assert_refused
from stance.budgets import MAX_RUNS, MAX_STEPS
from stance.cli import EXIT_CODES, build_parser, main

SIM = ["simulate", "--quiet", "--no-figures"]

# (id, argv, exit code, what the line names)
CASES = [
    ("dx-nan", [*SIM, "--dx", "nan"], 2, ["--dx", "got 'nan'; valid: a finite number"]),
    ("dy-inf", [*SIM, "--dy", "inf"], 2, ["--dy", "finite number"]),
    ("dz-word", [*SIM, "--dz", "up"], 2, ["--dz", "finite number"]),
    ("dt-minus-inf", [*SIM, "--dt=-inf"], 2, ["--dt", "finite number"]),
    ("tf-negative", [*SIM, "--tf", "-1"], 2, ["trajectory.t_f", "(0, 3600] s"]),
    ("duration-zero", [*SIM, "--duration", "0"], 2, ["scenario.duration", "(0, 3600] s"]),
    ("duration-1e5", [*SIM, "--duration", "1e5"], 2, ["scenario.duration", "(0, 3600] s"]),
    ("dt-zero", [*SIM, "--dt", "0"], 2, ["scenario.dt", "(0, 0.1] s"]),
    ("dt-1e-9", [*SIM, "--dt", "1e-9"], 2, ["1e+09 steps", "cap of 200,000", "--max-steps"]),
    ("control-dt-odd", [*SIM, "--control-dt", "0.0015"], 2, ["control_dt", "whole multiple"]),
    ("control-dt-long", [*SIM, "--duration", "0.5", "--tf", "0.5", "--control-dt", "1"], 2,
     ["scenario.control_dt", "at most the duration"]),
    ("dx-100-m", ["check", "--dx", "100"], 2, ["trajectory.dx", "[-10, 10] m"]),
    ("law-magic", [*SIM, "--law", "magic"], 2, ["--law", "invalid choice"]),
    ("engine-bullet", [*SIM, "--engine", "bullet"], 2, ["--engine", "invalid choice"]),
    ("actuation-pwm", [*SIM, "--actuation", "pwm"], 2, ["--actuation", "invalid choice"]),
    ("robot-missing", ["check", "--robot", "/no/such.toml"], 2, ["/no/such.toml", "no such"]),
    ("robot-folder", ["check", "--robot", "/tmp"], 2, ["/tmp", "is a folder"]),
    ("max-steps-zero", [*SIM, "--max-steps", "0"], 2, ["--max-steps", "whole number >= 1"]),
    ("max-steps-half", [*SIM, "--max-steps", "1.5"], 2, ["--max-steps", "whole number"]),
    ("max-steps-nan", [*SIM, "--max-steps", "nan"], 2, ["--max-steps", "whole number"]),
    ("max-steps-cap", [*SIM, "--duration", "100", "--max-steps", "1000"], 2,
     ["1e+05 steps", "cap of 1,000", "--max-steps"]),
    ("check-tf-3000", ["check", "--tf", "3000"], 2, ["6e+05 samples", "--max-steps"]),
    ("sweep-100k", ["sweep", "--dx", "0:1:100000", "--dy", "0"], 2,
     ["--dx", "100,000 points", "--max-runs"]),
    ("sweep-grid-100k", ["sweep", "--dx", "0:0.01:1000", "--dy", "0:0.01:100"], 2,
     ["1,000 (--dx) x 100 (--dy) = 100,000 points", "--max-runs"]),
    ("sweep-count-1e12", ["sweep", "--dx", "0:1:1000000000000"], 2, ["--dx", "--max-runs"]),
    ("sweep-max-runs", ["sweep", "--dx", "0:0.01:3", "--dy", "0:0.01:3", "--max-runs", "8"], 2,
     ["9 points", "cap of 8"]),
    ("sweep-dx-nan", ["sweep", "--dx", "nan:1:3"], 2, ["--dx 'nan:1:3'", "finite START"]),
    ("sweep-dx-two-parts", ["sweep", "--dx", "0:1"], 2, ["--dx '0:1'", "START:STOP:COUNT"]),
    ("sweep-dx-count-zero", ["sweep", "--dx", "0:1:0"], 2, ["--dx", "COUNT >= 1"]),
    ("sweep-dx-count-float", ["sweep", "--dx", "0:1:2.5"], 2, ["--dx", "whole COUNT"]),
    ("sweep-dx-20-m", ["sweep", "--dx", "0:20:2", "--dy", "0"], 2, ["trajectory.dx", "[-10, 10]"]),
    ("sweep-max-runs-zero", ["sweep", "--max-runs", "0"], 2, ["--max-runs", "whole number"]),
    ("sweep-long-simulate", ["sweep", "--simulate", "--dt", "1e-8"], 2, ["--max-steps"]),
    ("export-floor-nan", ["model", "export", "--format", "mjcf", "--scene", "--floor-z", "nan"],
     2, ["--floor-z", "finite number"]),
    ("export-floor-inf", ["model", "export", "--format", "mjcf", "--floor-z", "inf"], 2,
     ["--floor-z", "finite number"]),
    ("export-format-step", ["model", "export", "--format", "step"], 2, ["--format", "invalid"]),
    ("export-q0-short", ["model", "export", "--format", "mjcf", "--scene", "--q0", "1,2,3"], 2,
     ["--q0 '1,2,3'", "24 comma-separated"]),
    ("export-q0-nan", ["model", "export", "--format", "mjcf", "--scene", "--q0",
     ",".join(["nan"] * 24)], 2, ["--q0", "24 comma-separated"]),
    ("export-urdf-scene", ["model", "export", "--format", "urdf", "--scene"], 2, ["--scene"]),
    ("unknown-command", ["fly"], 2, ["invalid choice: 'fly'"]),
    ("unknown-flag", [*SIM, "--bogus"], 2, ["unrecognized arguments: --bogus"]),
    ("compare-nothing", ["compare"], 2, ["RUN_DIR"]),
    ("compare-missing-run", ["compare", "/no/run"], 2, ["/no/run", "no such run directory"]),
]  # fmt: skip


@pytest.mark.parametrize("argv, code, needles", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_command_line(argv, code, needles, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # anything written would land here
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse's own errors exit through the parser
        rc = int(exc.code or 0)
    cap = capsys.readouterr()
    assert_refused(rc, cap.err, code, *needles)
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_dt_is_not_refused_where_nothing_integrates(capsys):
    """`stance check --dt 1e-7` samples the trajectory only: no step budget applies."""
    rc = main(["check", "--dt", "1e-7", "--tf", "0.2", "--dx", "0.01", "--dy", "0"])
    cap = capsys.readouterr()
    assert rc in (0, 1) and cap.err == "" and "feasible" in cap.out  # a verdict, not a refusal


def test_refusals_allocate_nothing_large():
    """The blow-up cases refuse before allocating: in this process, what Python and numpy
    allocate while each command runs peaks under 64 MiB (tracemalloc sees numpy's arrays;
    the refused requests would need 8 GB and more). Not timed: a loaded machine stretches
    any duration (issue 22)."""
    import tracemalloc

    for argv in (
        [*SIM, "--dt", "1e-9"],
        ["sweep", "--dx", "0:1:100000", "--dy", "0"],
        ["sweep", "--dx", "0:1:1000000000000"],
    ):
        tracemalloc.start()
        try:
            assert main(argv) == 2
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert peak < 64 << 20, (argv, peak)


@pytest.mark.parametrize(
    "argv, needle",
    [
        ([*SIM, "--dt", "1e-9"], "--max-steps"),
        (["sweep", "--dx", "0:1:100000", "--dy", "0", "--quiet"], "--max-runs"),
        (["check", "--tf", "3600"], "--max-steps"),
        ([*SIM, "--duration", "1000", "--max-steps", "1000000"], "of memory"),
        (["walk", "--quiet", "--duration", "1000", "--max-steps", "1000000"], "of memory"),
    ],
    ids=["simulate-dt-1e-9", "sweep-100k", "check-tf-3600", "simulate-1000-s", "walk-1000-s"],
)
def test_blow_ups_exit_2_under_4_gib(argv, needle, tmp_path):
    """In a child capped at 4 GiB of address space: exit 2, the line, nothing written, and
    the child's peak memory that of its imports (:mod:`capped_child` says why)."""
    child = run_capped(argv, cwd=tmp_path)
    assert_refused(child.returncode, child.stderr, 2, needle)
    assert "MemoryError" not in child.stderr and list(tmp_path.iterdir()) == []
    assert child.peak_rss < PEAK_RSS_BOUND, child.peak_rss


def test_the_4_gib_limit_is_workable():
    """The limit is not what refuses: a real (short) run completes under it."""
    r = run_capped(["check", "--tf", "0.1", "--dx", "0.01"])
    assert r.returncode in (0, 1) and r.stderr == "" and "feasible" in r.stdout, r.stderr


def test_every_command_states_the_exit_codes():
    parser = build_parser()
    seen = []

    def walk(p):
        assert EXIT_CODES.split(";")[0] in (p.epilog or ""), p.prog
        seen.append(p.prog)
        for a in p._actions:
            if hasattr(a, "choices") and isinstance(a.choices, dict):
                for sub in a.choices.values():
                    walk(sub)

    walk(parser)
    for prog in ("stance simulate", "stance check", "stance sweep", "stance compare"):
        assert prog in seen
    assert "stance model export" in seen and "stance bench" in seen
    assert len(seen) >= 10


def test_caps_are_the_documented_ones():
    from pathlib import Path

    readme = (Path(__file__).parents[1] / "README.md").read_text()
    assert f"{MAX_STEPS:,}" in readme and f"{MAX_RUNS:,}" in readme
    for phrase in (
        "the run failed (divergence, servo fault, bus too slow)",
        "the input or the command line is wrong",
        "130",
        "143",
        "129",
    ):
        assert phrase in EXIT_CODES and phrase in readme, phrase


def test_standard_output_on_a_full_device_is_one_line(tmp_path):
    """`> /dev/full` (issue 23): the results are written, then one line and exit 1 (it was
    a traceback after the results)."""
    import subprocess
    import sys

    out = tmp_path / "run"
    argv = [*SIM, "--duration", "0.02", "--tf", "0.02", "--out", str(out)]
    for command in (["model", "show"], argv):
        with open("/dev/full", "w") as full:
            r = subprocess.run([sys.executable, "-m", "stance.cli", *command], stdout=full,
                               stderr=subprocess.PIPE, text=True, timeout=300)  # fmt: skip
        assert r.returncode == 1, r.stderr
        assert r.stderr.strip().splitlines() == [
            "stance: error: writing the output failed (No space left on device); what the "
            "command wrote to files stands"
        ], r.stderr
    assert (out / "summary.json").is_file()
