"""The compiled QP law (issue 12's speed goal) against :class:`stance.control.qp.QPLaw`, tick
by tick: at sampled states of the paper's run under ``--law qp`` (double support) and of the
lift-foot scenario (single support with a swing foot, and the ticks around lift-off and
touch-down), with settings under which inequalities bind, with the "joint" objective, and
where every solve fails (the fallback). Accelerations, wrenches and torques to 1e-9 of
their scale (measured: 7e-13 at most where the QP solves, 2e-12 on the fallback's torques,
an SVD of the KKT system on each side; both sides run proxsuite's same C++ solver from the
same first problem, so they take the same path, and what differs is the rounding of the
inputs; the bar leaves room for a path one iteration apart, which stops within proxsuite's
eps_abs of 1e-10 on the residuals). The contact wrenches are compared, not the internal
forces z: the two sides span the same null space with other orthonormal bases.

The whole runs under the QP law are in tests/test_fast_runs.py.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from stance import dynamics as dyn
from stance.engines.compiled import CompiledEngine
from stance.fast import _abi, _lib
from stance.fast import library as fast
from stance.fast.run import make_qp_setup, make_run_setup
from stance.run.setup import make_controller, make_law, make_setup
from stance.scenario import load_scenario
from stance.sim import simulate

TOL = 1e-9
NO_LIMITS = {"law": "qp", "joint_limits": False}
# torques capped at 0.25 N m, the CoP kept in the middle 60 % of each sole: bounds bind at
# most ticks, and every tick stays feasible (test_qp.py's 40 % makes some ticks infeasible,
# and some that solve so close to it that a perturbation of 1e-15 of the inputs turns
# proxsuite's answer from solved to infeasible in Python alone: no parity to test there)
TIGHT = {"torque_limits": 0.25, "cop_margin": 0.4}


@pytest.fixture(autouse=True)
def _lib_needed(compiled_library):
    """Skip without the library, fail in CI (conftest.compiled_library)."""


def _pair(robot, s, **settings):
    """(setup, the Python QPLaw, the CompiledModel) with the same settings replaced."""
    setup = make_setup(s, robot)
    laws = []
    for _ in range(2):
        law = make_law(setup)
        if settings:
            change = dict(settings)
            if "torque_limits" in change:
                change["torque_limits"] = np.full(robot.n_joints, change["torque_limits"])
            law.settings = replace(law.settings, **change)
        laws.append(law)
    ref = make_controller(setup, "realized", limit_dt=s.control_dt)
    engine = CompiledEngine(setup, laws[1], ref)
    return setup, laws[0], engine


def _compare(setup, law, engine, log, rows) -> dict[str, float]:
    """Both laws at the log's rows in order (each keeps its solver between them, as in a
    run), on the feet the log has on the floor, welded where they stand at the first row of
    each set; the worst relative differences, and how many ticks had bounds binding."""
    robot, cm = setup.robot, engine.model()
    feet_all = tuple(log.meta["feet"])

    def feet_of(k: int) -> tuple[str, ...]:
        return tuple(f for i, f in enumerate(feet_all) if log["contact_active"][k, i])

    nv = robot.nv
    worst = {"a": 0.0, "F": 0.0, "tau": 0.0, "binding": 0, "ticks": 0, "fallback": 0}
    contacts = None
    for k in rows:
        t, q, v = float(log["t"][k]), log["q"][k], log["v"][k]
        feet = feet_of(k)
        if contacts is None or contacts.feet != feet:
            contacts = dyn.ContactSet.from_state(robot, q, feet, floor_z=setup.scenario.floor_z)
            welds = np.array([_abi._se3_rows(T) for T in engine._targets(contacts)])
            cm.set_contacts(contacts.feet, welds)
        out = law(t, q, v, contacts)
        got = cm.qp_law(t, q, v)
        a = law.problem.x[:nv]
        assert got["status"] == out.diagnostics["qp_status"], (k, law.problem.status)
        assert got["active"] == out.diagnostics["qp_active"]
        assert (got["n_x"], got["n_eq"], got["n_in"]) == (
            len(law.problem.g),
            len(law.problem.b),
            len(law.problem.l),
        )
        pairs = {"a": (got["a"], a), "F": (got["wrenches"], out.wrenches_planned)}
        pairs["tau"] = (got["tau"], out.tau)
        for key, (x, y) in pairs.items():
            worst[key] = max(worst[key], float(np.abs(x - y).max() / (1 + np.abs(y).max())))
        worst["binding"] += int(got["active"] > 0)
        worst["fallback"] += got["status"]
        worst["ticks"] += 1
    return worst


def _within(worst) -> None:
    assert max(worst["a"], worst["F"], worst["tau"]) < TOL, worst


@pytest.fixture(scope="module")
def paper_run(robot):
    if not fast.available():
        pytest.skip(str(fast.unavailable_reason()))
    return simulate(load_scenario().with_overrides(**NO_LIMITS), robot, step="compiled")


@pytest.fixture(scope="module")
def lift_run(robot):
    if not fast.available():
        pytest.skip(str(fast.unavailable_reason()))
    s = load_scenario("lift-foot").with_overrides(**NO_LIMITS)
    return s, simulate(s, robot, step="compiled")


def test_double_support_with_bounds_binding(robot, paper_run):
    """The paper's run with TIGHT settings: bounds bind at most ticks (measured 23 of 25),
    the same number of them as in Python at each. The torques alone (no servo line: with
    it, K_emf v at the run's 1.9 rad/s leaves so little of 0.25 N m that two ticks solve
    on one side and are infeasible on the other; the line's own test is below)."""
    s = load_scenario().with_overrides(**NO_LIMITS)
    setup, law, engine = _pair(robot, s, **TIGHT, emf=None)
    log = paper_run.log
    rows = np.linspace(0, len(log) - 1, 25).astype(int)
    worst = _compare(setup, law, engine, log, rows)
    _within(worst)
    assert worst["binding"] >= 20 and worst["fallback"] == 0, worst


def test_double_support_on_the_servo_line(robot, paper_run):
    """The servos' torque-speed line (QPSettings.emf, torque actuation of the Bioloid):
    torques capped at 0.3 N m, the CoP as TIGHT: a moving joint (over 0.1 rad/s) has
    ``|tau + K_emf v'|`` on the cap (within 1e-9) at 13 of 25 ticks (measured; its K_emf v
    up to 0.27 N m), every tick solves, and both sides agree to TOL. (15 at proxsuite's
    default proximal parameters: at two ticks the QPSettings.rho, mu_eq solve stops 2.7e-9
    and 2.1e-8 N m inside the cap, where a QP solved to eps_abs 1e-14 sits on it: the cost
    is flat along that row to within eps, residuals and duality gap both met.)"""
    s = load_scenario().with_overrides(**NO_LIMITS)
    cap = 0.3
    setup, law, engine = _pair(robot, s, **(TIGHT | {"torque_limits": cap}))
    st = law.settings
    assert st.emf is not None and (st.emf > 0).all()
    log = paper_run.log
    rows = np.linspace(0, len(log) - 1, 25).astype(int)
    worst = _compare(setup, law, engine, log, rows)
    _within(worst)
    assert worst["fallback"] == 0, worst
    on_line = 0
    contacts = setup.initial_contacts()  # double support throughout
    check = make_law(setup)
    check.settings = replace(st)
    for k in rows:
        t, q, v = float(log["t"][k]), log["q"][k], log["v"][k]
        out = check(t, q, v, contacts)
        a = check.problem.x[: robot.nv]
        line = np.abs(out.tau[6:] + st.emf * (v[6:] + st.damping_step * a[6:]))
        assert line.max() <= cap + 1e-9  # proxsuite's eps_abs 1e-10 on the row, and rounding
        on_line += bool(((line > cap - 1e-9) & (np.abs(v[6:]) > 0.1)).any())
    assert on_line >= 13, on_line


def test_double_support_as_run_and_the_joint_objective(robot, paper_run):
    """The run's own settings (nothing binds there), and the inverse-dynamics law's
    objective ("joint")."""
    s = load_scenario().with_overrides(**NO_LIMITS)
    log = paper_run.log
    rows = np.linspace(0, len(log) - 1, 15).astype(int)
    for settings in ({}, {"objective": "joint"}):
        setup, law, engine = _pair(robot, s, **settings)
        _within(_compare(setup, law, engine, log, rows))


def test_single_support_with_a_swing_foot(robot, lift_run):
    """The lift-foot scenario: the left foot in the air (its own swing task), the right
    foot alone on the floor; with TIGHT settings bounds bind there too (measured 20 of 20)."""
    s, run = lift_run
    log = run.log
    left = log.meta["feet"].index("left")
    air = np.flatnonzero(log["contact_active"][:, left] == 0)
    assert len(air) > 1000  # the swing phase
    rows = air[np.linspace(0, len(air) - 1, 20).astype(int)]
    for settings, binding in (({}, 0), (TIGHT, 15)):
        setup, law, engine = _pair(robot, s, **settings)
        worst = _compare(setup, law, engine, log, rows)
        _within(worst)
        assert worst["binding"] >= binding, worst


def test_around_lift_off_and_touch_down(robot, lift_run):
    """The ticks where the run's own bounds bind (the lifted foot's share going to 0 before
    lift-off, the landing): the QP's size changes with the shares (no internal forces at a
    share of 0), and the solver is made anew, as in Python."""
    s, run = lift_run
    log = run.log
    binding = np.flatnonzero(log["law_active"] > 0)
    assert len(binding) >= 4, binding  # measured 997-999 and 3000-3003
    rows = np.unique(np.concatenate([[990, 995], binding, binding + 1]))
    rows = rows[rows < len(log)]
    setup, law, engine = _pair(robot, s)
    worst = _compare(setup, law, engine, log, rows)
    _within(worst)
    assert worst["binding"] >= 4, worst


def test_a_failed_solve_falls_back_the_same_way(robot, paper_run):
    """Joints without torque that must press each foot down with three times the robot's
    weight: no solve succeeds; both fall back to the equalities' solution."""
    s = load_scenario().with_overrides(**NO_LIMITS)
    setup, law, engine = _pair(robot, s, torque_limits=1e-6, min_normal_force=3.0)
    rows = np.array([0, 100, 300, 600])
    worst = _compare(setup, law, engine, paper_run.log, rows)
    _within(worst)
    assert worst["fallback"] == len(rows), worst


def test_the_qp_setup_goes_with_the_qp_law_only(robot):
    """A QP law without its settings, or settings for another law, is refused before the
    library is asked anything; a model built without them cannot run the QP tick."""
    s = load_scenario().with_overrides(**NO_LIMITS)
    setup = make_setup(s, robot)
    law = make_law(setup)
    ref = make_controller(setup, "realized", limit_dt=s.control_dt)
    lib = fast._library()
    with pytest.raises(_abi.UnsupportedError, match="QP setup"):
        _lib.CompiledModel(lib, robot, make_run_setup(setup, law, ref))
    s_id = s.with_overrides(law="inverse-dynamics")
    setup_id = make_setup(s_id, robot)
    run_id = make_run_setup(setup_id, make_law(setup_id), ref)
    with pytest.raises(_abi.UnsupportedError, match="QP setup"):
        _lib.CompiledModel(lib, robot, run_id, make_qp_setup(setup, law))
    cm = _lib.CompiledModel(lib, robot, run_id)
    with pytest.raises(_abi.UnsupportedError, match="not the QP law"):
        cm.qp_law(0.0, setup.q0, np.zeros(robot.nv))
