"""Shared fixtures: the embedded Bioloid, the paper's initial posture, seeded randomness.

The property tests (hypothesis) draw the same cases on every run and machine: a suite that
passes passes again (issue 22), and a case that fails is seen by everyone. A hunt for new
cases draws at random: ``STANCE_FUZZ_RANDOM=1``, with ``STANCE_FUZZ_EXAMPLES=N`` for more
of them (README, "Development").
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import settings

from paper_constants import PAPER_Q0
from stance.model.build import RobotModel

settings.register_profile("stance", derandomize=os.environ.get("STANCE_FUZZ_RANDOM") != "1")
settings.load_profile("stance")


@pytest.fixture(scope="session")
def robot() -> RobotModel:
    """The embedded Bioloid (24 DoF)."""
    return RobotModel.load()


@pytest.fixture
def paper_q0() -> np.ndarray:
    """A fresh copy of :data:`PAPER_Q0`."""
    return PAPER_Q0.copy()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240527)


def in_ci() -> bool:
    import os

    return os.environ.get("CI", "").lower() in ("1", "true", "yes")


@pytest.fixture
def compiled_library() -> None:
    """The compiled step's library: a test that needs it skips without it, except in CI
    (CI=true), where a missing library is a failure (parity is never skipped silently)."""
    from stance.fast import library

    reason = library.unavailable_reason()
    if reason is not None:
        if in_ci():
            pytest.fail(f"CI: the compiled step is not available: {reason}")
        pytest.skip(reason)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """In CI every skip is a failure: CI installs everything, so a skip there means that
    something the suite checks (parity, a dependency) silently did not run."""
    outcome = yield
    report = outcome.get_result()
    if in_ci() and report.skipped and not hasattr(report, "wasxfail"):
        report.outcome = "failed"
        report.longrepr = f"CI: skipped tests fail the run ({report.longrepr})"


def _weight(item: pytest.Item) -> int:
    """A test file's share of the suite for scheduling only: ``pytestmark =
    pytest.mark.slow(weight=N)`` at module level (the walks: minutes of simulation), else 0."""
    marks = [m for m in item.iter_markers("slow")]
    return max((int(m.kwargs.get("weight", 1)) for m in marks), default=0)


def pytest_collection_modifyitems(config, items) -> None:
    """The heaviest files first (stable otherwise): pytest-xdist hands files out in this order
    (scripts/test.sh: --dist loadfile --no-loadscope-reorder), so the long walks start at
    once instead of running alone at the end. The order of a serial run changes with it,
    never what a test checks."""
    weight: dict[str, int] = {}
    for item in items:
        weight[item.nodeid.split("::")[0]] = max(weight.get(item.nodeid.split("::")[0], 0),
                                                  _weight(item))  # fmt: skip
    items.sort(key=lambda item: -weight[item.nodeid.split("::")[0]])
