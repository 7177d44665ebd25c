#!/usr/bin/env bash
# Set up .venv/ and run the whole test suite: lint, format check, type check, pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
# Headless Chromium for the viewer's browser tests (tests/test_view_browser.py): Debian's
# chromium, installed once where apt is there and we are root (CI), beside the set-up (it
# downloads while pip does; pytest waits for it); nothing to do when present.
apt_log=$(mktemp)
apt_pid=
if ! command -v chromium >/dev/null 2>&1 && command -v apt-get >/dev/null 2>&1 \
   && [ "$(id -u)" = 0 ]; then
  echo "test: installing chromium for the viewer's tests, beside the set-up ..." >&2
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
     apt-get install -y -qq chromium chromium-driver) >"$apt_log" 2>&1 &
  apt_pid=$!
fi
scripts/setup.sh --no-build
# the compiled step builds on one core (minutes, once) while lint and types use the other;
# niced, so that the tests run beside it (the emulator's servos answer within 50 ms) go first
build_log=$(mktemp)
nice -n 15 scripts/build_fast.sh >"$build_log" 2>&1 &
build_pid=$!
.venv/bin/ruff check src tests bench examples
.venv/bin/ruff format --check src tests bench examples
.venv/bin/mypy
# With no test paths given: while the build still runs, the files of tests/before_build.txt
# (no compiled step, no browser) run on the core it leaves free; the rest after it.
before=()
split=1
for arg in "$@"; do
  case "$arg" in -*) ;; *) split=0 ;; esac
done
if [ "$split" = 1 ]; then
  mapfile -t before < <(grep -v '^#' tests/before_build.txt | grep -v '^$')
  echo "test: ${#before[@]} files that need no compiled step, while it builds ..." >&2
  .venv/bin/python -m pytest -p no:xdist "$@" "${before[@]}"
fi
if ! wait "$build_pid"; then
  cat "$build_log" >&2
  rm -f "$build_log"
  exit 1
fi
cat "$build_log" >&2
rm -f "$build_log"
if [ -n "$apt_pid" ] && ! wait "$apt_pid"; then
  cat "$apt_log" >&2
  echo "test: installing chromium failed (above); the viewer's browser tests need it" >&2
  exit 1
fi
rm -f "$apt_log"
# pytest on the CPUs this process may use (a taskset included), at most 4: each
# worker holds its own simulations and emulator. A file's tests stay together on one worker
# (--dist loadfile), the heaviest files first (tests/conftest.py): their module fixtures are
# made once, and the bus, signal and browser tests of a file run one after another. The 15
# slowest tests are listed at the end.
workers=$(.venv/bin/python -c "import os; print(min(len(os.sched_getaffinity(0)), 4))")
if [ "$workers" -gt 1 ]; then
  parallel=(-n "$workers" --dist loadfile --no-loadscope-reorder)
else
  parallel=(-p no:xdist)
fi
ignore=()
for f in "${before[@]}"; do ignore+=(--ignore="$f"); done
.venv/bin/python -m pytest "${parallel[@]}" --durations=15 "${ignore[@]}" "$@"
