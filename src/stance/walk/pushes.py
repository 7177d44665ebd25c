"""Pushes on a walk: the largest impulse it survives, per direction and phase (issue 27
item 2), with and without the step adapter (``[walk] adapt``, :mod:`stance.walk.adapt`).

A push is ``[push]``'s: a constant force on the base body's centre of mass for
``PUSH_DURATION`` (0.05 s), world axes, its impulse the force times the duration. Cases, on
the walk's ``step``-th single support (its stance foot) and the double support after it:

* phases: single support ``early``, ``mid`` and ``late`` (the push starting at 20, 50 and
  80 % of the time the push fits in the phase), and the ``double`` support after it (the
  push centred in it);
* directions: ``forward`` and ``backward`` along world x (the walk's heading: the shipped
  walks go along +x), ``outward`` along world y away from the body's midline on the
  stance foot's side (towards its outer edge) and ``inward`` the other way (towards the
  swing foot). In double support the stance foot is the next single support's (the foot
  the weight is moving to).

Survived: the run completes and the walk metrics see no fall (:mod:`stance.walk.metrics`:
the base dropped, or a part other than a sole on the floor). The largest impulse survived
is found by bisection on [0, ``top``] to ``tol``, assuming one threshold (a walk that
survives a push survives every smaller one in the same direction and phase; the table says
``>=`` where ``top`` itself is survived and ``-`` where no push, not even 0, is). The
impulse is also given as the velocity change it makes, ``J / m``, in units of
``sqrt(g L)`` (L the leg length, :func:`stance.legs.leg_length`), which compares robots
of any size (issue 27: a DCM step adapter on iCub about 0.10).

``python -m stance.walk.pushes`` prints the table of the shipped walk in MuJoCo on the
servos at the player's goal rate (``stance.walk.bench.SERVO``) and writes it as JSON;
``--adapt on|off|both`` (default ``off``: the open-loop walk) says with which ``[walk]
adapt`` (an adaptive walk runs the Python loop: about 6 s a run instead of 0.5).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np

from stance.errors import StanceError
from stance.legs import leg_length
from stance.run.setup import make_setup
from stance.scenario import Scenario
from stance.sim import simulate

PUSH_DURATION = 0.05  # [s]
FRACTIONS = {"early": 0.2, "mid": 0.5, "late": 0.8}  # of the single support's free time
DIRECTIONS = ("forward", "backward", "inward", "outward")
G = 9.81  # [m/s^2]
ADAPT = {"off": (False,), "on": (True,), "both": (False, True)}  # --adapt


@dataclass(frozen=True)
class Case:
    phase: str  # early, mid, late (single support) or double
    time: float  # [s] the push's start
    stance: str  # the foot bearing the weight


def cases(s: Scenario, step: int = 2) -> list[Case]:
    """The push times of the walk ``s``'s ``step``-th single support (1: the first) and
    the double support after it; a ValueError naming what exists if there is no such step."""
    sched = make_setup(s).plan.schedule
    ph = sched.phases
    single = [i for i, p in enumerate(ph) if len(p.contacts) == 1 and i + 1 < len(ph)]
    if not 1 <= step <= len(single) or single[step - 1] + 2 >= len(ph):
        raise ValueError(
            f"step {step}: the walk has {len(single)} single supports followed by a double "
            f"and another single; valid: 1..{max(len(single) - 1, 0)}"
        )
    i = single[step - 1]
    t0, t1, t2 = ph[i].t_start, ph[i + 1].t_start, ph[i + 2].t_start
    if t1 - t0 < PUSH_DURATION or t2 - t1 < PUSH_DURATION:
        raise ValueError(f"step {step}: a phase shorter than the push ({PUSH_DURATION} s)")
    out = [Case(k, t0 + f * (t1 - t0 - PUSH_DURATION), ph[i].contacts[0])
           for k, f in FRACTIONS.items()]  # fmt: skip
    nxt = ph[i + 2].contacts[0] if len(ph[i + 2].contacts) == 1 else ph[i].contacts[0]
    out.append(Case("double", t1 + 0.5 * (t2 - t1 - PUSH_DURATION), nxt))
    return out


def direction(s: Scenario, name: str, stance: str) -> np.ndarray:
    """The unit vector (3,) of push direction ``name`` with ``stance`` the weight's foot."""
    if name == "forward":
        return np.array([1.0, 0.0, 0.0])
    if name == "backward":
        return np.array([-1.0, 0.0, 0.0])
    if name not in DIRECTIONS:
        raise ValueError(f"direction {name!r}; valid: {', '.join(DIRECTIONS)}")
    setup = make_setup(s)
    from stance.zmp import sole_corners_world

    side = np.sign(sole_corners_world(setup.robot, setup.q0)[stance][:, 1].mean() - setup.q0[1])
    out = np.array([0.0, side, 0.0])
    return out if name == "outward" else -out


def survives(s: Scenario, time: float, impulse: np.ndarray) -> bool:
    """Whether the walk completes without a fall with ``impulse`` (3,) [N s] from ``time``."""
    run = simulate(
        s.with_overrides(
            push_time=time, push_duration=PUSH_DURATION, push_impulse=tuple(map(float, impulse))
        )
    )
    return bool(run.summary["completed"] and not run.summary.get("fell", False))


def largest(s: Scenario, time: float, unit: np.ndarray, top: float, tol: float) -> tuple:
    """(the largest impulse [N s] survived along ``unit`` from ``time``, found to ``tol`` on
    [0, top]; ``"="``, ``">="`` where top itself is survived, ``"-"`` where 0 is not)."""
    if survives(s, time, top * unit):
        return top, ">="
    if not survives(s, time, 0.0 * unit):
        return math.nan, "-"
    lo, hi = 0.0, top
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if survives(s, time, mid * unit) else (lo, mid)
    return lo, "="


def table(
    s: Scenario, step: int = 2, top: float = 0.4, tol: float = 0.01, say=None
) -> list[dict[str, Any]]:
    """One row a phase and direction: the push's time, the largest impulse survived [N s]
    and as ``J / (m sqrt(g L))``."""
    setup = make_setup(s)
    mass, L = setup.robot.total_mass, leg_length(setup.robot)
    rows = []
    for c in cases(s, step):
        for d in DIRECTIONS:
            J, how = largest(s, c.time, direction(s, d, c.stance), top, tol)
            rows.append({"phase": c.phase, "direction": d, "adapt": bool(s.walk_adapt),
                         "time_s": round(c.time, 4),
                         "stance": c.stance, "impulse_n_s": J, "bound": how,
                         "dv_sqrt_gl": J / mass / math.sqrt(G * L)})  # fmt: skip
            if say is not None:
                say(f"adapt {'on ' if s.walk_adapt else 'off'} {c.phase:6} {d:8} {how}{J:.3f} N s")
    return rows


def main(argv: list[str] | None = None) -> int:
    from stance.walk.bench import SERVO, walk_scenario

    p = argparse.ArgumentParser(prog="python -m stance.walk.pushes", description=__doc__)
    p.add_argument("--steps", type=int, default=4, help="footsteps of the shipped walk")
    p.add_argument("--step", type=int, default=2, help="the single support pushed")
    p.add_argument("--top", type=float, default=0.4, help="[N s] the largest push tried")
    p.add_argument("--tol", type=float, default=0.01, help="[N s] the bisection's")
    p.add_argument("--adapt", default="off", help="[walk] adapt: on, off or both (default off)")
    p.add_argument("--out", default=None, help="write the rows as JSON here")
    a = p.parse_args(argv)
    bad = None
    if not (math.isfinite(a.top) and a.top > 0):
        bad = f"--top {a.top:g}: valid: a positive impulse [N s]"
    elif not (math.isfinite(a.tol) and 0 < a.tol < a.top):
        bad = f"--tol {a.tol:g}: valid: between 0 and --top ({a.top:g}) [N s]"
    elif a.steps < 2:
        bad = f"--steps {a.steps}: valid: 2 or more footsteps"
    elif a.adapt not in ADAPT:
        bad = f"--adapt {a.adapt}: valid: {', '.join(ADAPT)}"
    try:
        if bad is not None:
            raise ValueError(bad)
        rows = []
        for on in ADAPT[a.adapt]:
            s = walk_scenario(a.steps, **SERVO, walk_adapt=on)
            rows += table(s, a.step, a.top, a.tol, say=lambda m: print(m, file=sys.stderr))
    except (ValueError, StanceError) as exc:
        print(f"stance: error: {exc}", file=sys.stderr)
        return 2
    for r in rows:
        print(f"adapt {'on ' if r['adapt'] else 'off'} {r['phase']:6} {r['direction']:8} "
              f"{r['bound']}{r['impulse_n_s']:.3f} N s "
              f"({r['dv_sqrt_gl']:.3f} sqrt(gL))")  # fmt: skip
    if a.out:
        with open(a.out, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
