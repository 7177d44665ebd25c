"""The QP law's cost a tick (issue 12) beside MuJoCo's ``mj_step`` in the same rounds.

The states are those of the paper's scenario under the QP law (double support, the
Bioloid); each round times the compiled law (``stance.fast``: cpp/qp.hpp, the operational-
space command, the dynamics terms, building and solving the QP with proxsuite's C++ dense
solver, the 200 ticks in one call), the Python law (``QPLaw.__call__``: the same, with
proxsuite's Python binding) over the same 200 states, and ``mj_step`` over as many steps on
the exported scene that ``stance bench`` steps (``stance.fast.bench.mujoco_scene``: the
feet on the floor, the joint torques held at the law's first ones, so that the robot stands
as in the run; reset each round); medians per call and the median of the per-round ratios. Issue 12's
goal: at most 10 x ``mj_step``. The yardstick (the project's guide): TSID 1.10 on the same
robot in double support, 87.6 us a tick, 4.85 x ``mj_step``.

    .venv/bin/python bench/bench_qp.py [--rounds 7]

``--profile``: where a compiled tick's time goes instead (``CompiledModel.qp_profile``,
cpp/profile.hpp: each piece the best of 20 batches at one state, averaged over states), on
20 states of the paper's QP run and on 20 double- and 20 single-support states of a 4-step
walk (its world references: the CoM and the swinging foot's tasks), with the contacts each
state has.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from stance import dynamics as dyn
from stance.engines.compiled import CompiledEngine
from stance.fast import _abi
from stance.fast import library as fast
from stance.fast.bench import QP_GOAL, compiled_model, mujoco_scene
from stance.run.setup import make_controller, make_law, make_setup
from stance.scenario import load_scenario
from stance.sim import simulate
from stance.walk.plan import gait_of
from stance.walk_cli import walk_duration


def _profile_rows(s, label: str, pick) -> None:
    """Print the mean of qp_profile over the rows ``pick(log)`` of the compiled run of s."""
    setup = make_setup(s)
    ref = make_controller(setup, "realized", limit_dt=s.control_dt)
    engine = CompiledEngine(setup, make_law(setup), ref)
    cm = engine.model()
    log = simulate(s, step="compiled").log
    feet_all = tuple(log.meta["feet"])
    rows = pick(log)
    acc: dict[str, list[float]] = {}
    for k in rows:
        q, v = log["q"][k], log["v"][k]
        feet = tuple(f for i, f in enumerate(feet_all) if log["contact_active"][k, i])
        contacts = dyn.ContactSet.from_state(setup.robot, q, feet, floor_z=s.floor_z)
        cm.set_contacts(
            contacts.feet, np.array([_abi._se3_rows(T) for T in engine._targets(contacts)])
        )
        for key, x in cm.qp_profile(float(log["t"][k]), q, v, 50).items():
            acc.setdefault(key, []).append(x)
    mean = {key: float(np.mean(x)) for key, x in acc.items()}
    parts = ", ".join(f"{key} {x:.2f}" for key, x in mean.items() if key != "tick")
    print(f"{label} ({len(rows)} states): tick {mean['tick']:.1f} us; {parts}")


def profile() -> None:
    """The --profile table (see the module docstring)."""
    paper = load_scenario().with_overrides(law="qp", joint_limits=False)
    _profile_rows(paper, "paper", lambda log: np.linspace(0, len(log) - 1, 20).astype(int))
    w = load_scenario("walk").with_overrides(walk_steps=4)
    w = w.with_overrides(duration=walk_duration(gait_of(w)))
    for label, single in (("walk, double support", False), ("walk, single support", True)):

        def pick(log, single=single):
            air = log["contact_active"].min(axis=1) == 0
            where = np.flatnonzero(air if single else ~air)
            return where[np.linspace(0, len(where) - 1, 20).astype(int)]

        _profile_rows(w, label, pick)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--profile", action="store_true", help="where a compiled tick's time goes")
    a = ap.parse_args()
    if a.profile:
        profile()
        return
    s = load_scenario().with_overrides(law="qp")
    run = simulate(s)
    setup = make_setup(s)
    law = make_law(setup)
    contacts = dyn.ContactSet.from_state(setup.robot, setup.q0, setup.feet, floor_z=s.floor_z)
    rows = np.linspace(0, len(run.log) - 1, 200).astype(int)
    T, Q, V = run.log["t"][rows], run.log["q"][rows], run.log["v"][rows]
    # the same law compiled (joint limits in the dynamics, which the law does not see, are
    # not compiled: the model is made without them)
    cm = compiled_model(s.with_overrides(joint_limits=False)) if fast.available() else None
    m, d, reset = mujoco_scene(setup.robot, s, run.log["tau"][0])
    compiled, python, mj = [], [], []
    for _ in range(a.rounds):
        if cm is not None:
            t0 = time.perf_counter()
            cm.qp_replay(T, Q, V)
            compiled.append((time.perf_counter() - t0) / len(rows))
        t0 = time.perf_counter()
        for q, v, t in zip(Q, V, T, strict=True):
            law(float(t), q, v, contacts)
        python.append((time.perf_counter() - t0) / len(rows))
        reset()
        t0 = time.perf_counter()
        for _ in range(len(rows)):
            mujoco.mj_step(m, d)
        mj.append((time.perf_counter() - t0) / len(rows))  # one call
    prob = law.problem
    assert prob is not None
    size = f"{prob.H.shape[0]} variables, {prob.A.shape[0]} equalities, {prob.C.shape[0]} rows"
    m_us = 1e6 * float(np.median(mj))
    print(f"QP law a tick ({size}); one mj_step call: {m_us:.1f} us")
    for name, times in (("compiled", compiled), ("Python", python)):
        if not times:
            print(f"  {name}: not built ({fast.unavailable_reason()})")
            continue
        ratio = float(np.median(np.array(times) / np.array(mj)))
        goal = f"; goal <= {QP_GOAL:g} x: {'met' if ratio <= QP_GOAL else 'not met'}"
        print(f"  {name}: {1e6 * float(np.median(times)):.1f} us, ratio {ratio:.2f}{goal}")
    print("  (TSID 1.10: 87.6 us, 4.85 x)")


if __name__ == "__main__":
    main()
