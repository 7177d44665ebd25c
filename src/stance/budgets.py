"""Budgets before allocation: how many steps, samples or runs a command will do, and its cap.

Every command computes its size from its inputs before it allocates anything and refuses
past a cap with one line naming the flag and the cap (:class:`~stance.errors.BudgetError`,
exit 2). The caps are generous for the paper's kind of experiment and can be raised where
a user may need more:

* ``simulate``: ``duration / dt`` integration steps <= :data:`MAX_STEPS` (``--max-steps``);
  the log holds about 1.6 kB a step for the Bioloid, so the default cap is ~320 MB of log
  (200 s at dt = 1 ms);
* ``check``: ``t_f / 5 ms`` trajectory samples (another motion than the weight shift: its
  ``duration / 5 ms``) <= :data:`MAX_STEPS` too (``--max-steps``);
* ``sweep``: grid points ``COUNT_dx x COUNT_dy`` <= :data:`MAX_RUNS` (``--max-runs``),
  each point's simulation within ``--max-steps``.
"""

from __future__ import annotations

import functools
import math
import os
import resource

from stance.errors import BudgetError
from stance.runlog import array_shapes
from stance.scenario import Scenario

MAX_STEPS = 200_000  # integration steps (simulate) or trajectory samples (check) per run
MAX_RUNS = 1_000  # sweep grid points
MAX_RUNS_CEILING = 100_000  # the most --max-runs may raise it to
# A run's memory per byte of its log: 1.6 measured (the paper's scenario, 5 s against 25 s of
# it: 4.1 kB a step against a 2.6 kB log, a 2-core AMD EPYC); 2 leaves room for the figures.
MEMORY_PER_LOG_BYTE = 2.0


def log_bytes_per_step(s: Scenario) -> int:
    """Bytes of log a step takes (float64 arrays of :func:`stance.runlog.array_shapes`), for
    the joints of ``s.q0``, or of its robot file where it has none (a walk's scenario)."""
    n = len(s.q0) - 6 if s.q0 else _joint_count(s.robot)
    shapes = array_shapes(1, nq=n + 7, nv=n + 6, n_joints=n, n_feet=2)
    return 8 * sum(math.prod(shape) for shape in shapes.values())


def human_bytes(nbytes: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if nbytes < 1000:
            return f"{nbytes:.3g} {unit}"
        nbytes /= 1000
    return f"{nbytes:.3g} EB"


@functools.lru_cache(maxsize=8)
def _joint_count(robot: str | None) -> int:
    """The robot file's joints (0 if it cannot be read: its reader says why, later)."""
    from stance.errors import StanceError
    from stance.model.build import RobotModel

    try:
        return RobotModel.load(robot).n_joints
    except (StanceError, OSError):
        return 0


def available_bytes() -> int:
    """Memory this machine has free for new allocations [bytes]: ``MemAvailable`` of
    ``/proc/meminfo`` (Linux), else the physical memory, else 8 GiB; never more than what
    the address-space limit (``ulimit -v``) leaves above the space in use."""
    room = None
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    room = int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    if room is None:
        try:
            room = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
        except (OSError, ValueError, AttributeError):
            room = 8 * 2**30
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        try:
            with open("/proc/self/statm") as fh:  # the address space in use [pages]
                used = int(fh.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
        except (OSError, ValueError, IndexError):
            used = 0
        room = min(room, max(soft - used, 0))
    return room


def simulation_steps(s: Scenario) -> float:
    """``duration / dt`` (a float: it may be far beyond any integer worth allocating)."""
    return s.duration / s.dt


def check_simulation(s: Scenario, max_steps: int = MAX_STEPS) -> int:
    """The number of integration steps of ``s``, or BudgetError past ``max_steps``."""
    n = simulation_steps(s)
    if not n <= max_steps:
        raise BudgetError(
            f"{s.source}: duration {s.duration:g} s / dt {s.dt:g} s = {n:.4g} steps (about "
            f"{human_bytes(n * log_bytes_per_step(s))} of log), over the cap of {max_steps:,} "
            "steps (--max-steps); valid: a larger --dt, a shorter --duration, or "
            "--max-steps N to allow more"
        )
    need = MEMORY_PER_LOG_BYTE * n * log_bytes_per_step(s)
    room = available_bytes()
    if need > room:
        raise BudgetError(
            f"{s.source}: duration {s.duration:g} s / dt {s.dt:g} s = {n:,.0f} steps need "
            f"about {human_bytes(need)} of memory (the log and its summary), more than the "
            f"{human_bytes(room)} this machine has free; valid: a larger --dt or a shorter "
            "--duration"
        )
    return int(round(n))


def checked_span(s: Scenario) -> float:
    """[s] how long ``stance check`` samples the motion: a weight shift's t_f (it stands
    still after it), any other motion's whole duration (a lift, a walk)."""
    return s.t_f if s.motion == "weight-shift" else s.duration


def check_samples(s: Scenario, step: float, max_steps: int = MAX_STEPS) -> int:
    """The number of trajectory samples ``stance check`` takes, or BudgetError past the cap."""
    span = checked_span(s)
    n = span / step + 1
    if not n <= max_steps:
        what, flag = ("t_f", "--tf") if s.motion == "weight-shift" else ("duration", "--duration")
        raise BudgetError(
            f"{s.source}: {what} {span:g} s sampled every {step:g} s = {n:.4g} samples, over "
            f"the cap of {max_steps:,} (--max-steps); valid: a shorter {flag}, or "
            "--max-steps N to allow more"
        )
    return int(n)


def check_grid(counts: dict[str, int], max_runs: int = MAX_RUNS) -> int:
    """The number of grid points (product of ``counts``, e.g. {'--dx': 7, '--dy': 5})."""
    total = math.prod(counts.values())
    if total > max_runs:
        sizes = " x ".join(f"{n:,} ({flag})" for flag, n in counts.items())
        raise BudgetError(
            f"sweep grid {sizes} = {total:,} points, over the cap of {max_runs:,} "
            "(--max-runs); valid: fewer points per axis, or --max-runs N to allow more"
        )
    return total
