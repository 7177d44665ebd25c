"""The README's "paper vs stance" table is what the runs give (issue 18): regenerated here
and compared with the README, number by number (rounding aside), so it cannot go stale.
Rewrite it with ``python -m stance.report.paper_table --write README.md``."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from stance.report.paper_table import END, START, run_all, table

pytestmark = pytest.mark.slow(weight=2)  # minutes of simulation: scheduled first (conftest)

README = Path(__file__).resolve().parents[1] / "README.md"
NUMBER = re.compile(r"[-+]?\d+\.\d+")


def _section(text: str) -> str:
    return text[text.index(START) + len(START) : text.index(END)].strip()


def test_readme_table_is_what_the_runs_give():
    fresh = table(run_all()).splitlines()
    written = _section(README.read_text()).splitlines()
    assert len(fresh) == len(written)
    for new, old in zip(fresh, written, strict=True):
        assert NUMBER.sub("#", new) == NUMBER.sub("#", old), (new, old)  # same words
        a = np.array([float(x) for x in NUMBER.findall(new)])
        b = np.array([float(x) for x in NUMBER.findall(old)])
        # the table rounds to 0.1 mm and 1 ms; a last digit may turn on another machine
        np.testing.assert_allclose(a, b, rtol=0.01, atol=0.15, err_msg=new)
