#!/usr/bin/env bash
# Run a command with a CPU hog on every core beside it (issue 22: the suite must pass on a
# busy machine), e.g. `scripts/under_load.sh scripts/test.sh`. One busy loop per CPU this
# process may use, at the command's own priority; they stop when the command ends.
set -uo pipefail
cd "$(dirname "$0")/.."
if [ "$#" -eq 0 ]; then
  echo "usage: scripts/under_load.sh COMMAND [ARG ...]" >&2
  exit 2
fi
hogs=()
cpus=$(python3 -c "import os; print(len(os.sched_getaffinity(0)))")
for _ in $(seq "$cpus"); do
  python3 -c "while True: pass" &
  hogs+=("$!")
done
trap 'kill "${hogs[@]}" 2>/dev/null' EXIT
echo "under_load: $cpus busy loop(s) beside: $*" >&2
"$@"
