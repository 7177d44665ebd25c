"""``scripts/setup.sh`` builds the compiled step through ``scripts/build_fast.sh``: a failed
build fails setup in CI (CI=true: parity with the Python step is checked there, never
skipped) and only warns elsewhere (stance then runs its Python step)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "build_fast.sh"


def _build(tmp_path: Path, ci: str | None) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    env |= {"CXX": "/bin/false", "STANCE_FAST_DIR": str(tmp_path), "STANCE_PYTHON": sys.executable}
    if ci is not None:
        env["CI"] = ci
    return subprocess.run(["bash", str(SCRIPT)], env=env, capture_output=True, text=True)


def test_setup_builds_through_the_script():
    assert "scripts/build_fast.sh" in (ROOT / "scripts" / "setup.sh").read_text()


@pytest.mark.parametrize("ci", ["true", "1", "TRUE"])
def test_a_failed_build_fails_setup_in_ci(tmp_path, ci):
    res = _build(tmp_path, ci)
    assert res.returncode == 1, res.stderr
    assert "compilation failed" in res.stderr and "CI" in res.stderr
    assert not list(tmp_path.glob("*.so"))  # nothing half-written left


@pytest.mark.parametrize("ci", [None, "false", ""])
def test_a_failed_build_only_warns_elsewhere(tmp_path, ci):
    res = _build(tmp_path, ci)
    assert res.returncode == 0, res.stderr
    assert "runs on its Python path" in res.stderr


def test_the_files_run_before_the_build_are_test_files_of_this_suite():
    """``tests/before_build.txt`` (what scripts/test.sh runs while the compiled step builds)
    names existing test files, once each, none that needs the library by fixture or the
    browser; scripts/test.sh leaves each out of the run after the build."""
    names = [
        line.strip()
        for line in (ROOT / "tests" / "before_build.txt").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ]
    assert names and len(names) == len(set(names))
    for name in names:
        path = ROOT / name
        assert path.is_file() and path.name.startswith("test_") and path.suffix == ".py", name
        text = path.read_text()
        assert not re.search(r"def test\w*\([^)]*compiled_library", text), name
        assert not re.search(r"^(from|import) headless", text, re.M), name  # the browser
    script = (ROOT / "scripts" / "test.sh").read_text()
    assert "tests/before_build.txt" in script and '--ignore="$f"' in script
