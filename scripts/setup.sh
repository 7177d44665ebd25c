#!/usr/bin/env bash
# Create .venv/ at the repository root, install stance with its dev tools, and build the
# compiled closed-loop step (src/stance/fast/, about 2 min once; skipped when up to date).
# Idempotent: a second run only checks that everything is installed and built.
# Usage: scripts/setup.sh [--no-build]
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
if ! .venv/bin/python -c "import stance, pinocchio, mujoco, dynamixel_sdk, pytest, xdist, ruff" 2>/dev/null \
   || [ pyproject.toml -nt .venv/.stance-installed ]; then
  .venv/bin/python -m pip install --quiet --upgrade pip 2>/dev/null || true
  .venv/bin/python -m pip install --quiet -e ".[dev,fast]"
  touch .venv/.stance-installed
fi
# A failed build is an error in CI only (CI=true); elsewhere stance runs its Python step.
# --no-build: the caller builds it (scripts/test.sh, beside the lint and type checks).
if [ "${1:-}" != "--no-build" ]; then
  scripts/build_fast.sh
fi
