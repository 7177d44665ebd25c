"""Time our closed-loop step against MuJoCo and Pinocchio (issue 7) and keep the numbers.

    .venv/bin/python bench/bench_step.py                 # the full benchmark, printed
    .venv/bin/python bench/bench_step.py --out r.json    # ... and written as JSON
    .venv/bin/python bench/bench_step.py --short         # the CI run (seconds)

The same measurement as ``stance bench`` (see stance.fast.bench), plus the profile of
the compiled step's pieces; docs/performance.md records a run.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from stance import fast
from stance.bench_cli import print_report
from stance.fast.bench import profile, run


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--short", action="store_true", help="a quick run (CI)")
    p.add_argument("--out", type=Path, default=None, help="write the results as JSON here")
    args = p.parse_args(argv)
    r = run(short=args.short)
    if fast.available():
        r["profile"] = profile()
    print_report(r)
    if args.out is not None:
        from stance.output_files import write_text  # atomic; never a folder or a device

        write_text(args.out, json.dumps(r, indent=2) + "\n", "--out", overwrite=True)
        print(f"results in {args.out}")
    agree = [r[key]["agree"] for key in ("agreement", "agreement_id") if r.get(key)]
    return 0 if all(agree) else 1


if __name__ == "__main__":
    sys.exit(main())
