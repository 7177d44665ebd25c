"""The whole-body QP law (issue 12): the inverse-dynamics law where nothing binds, the KKT
conditions where something does, and the paper's scenario completed within every limit."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from stance import dynamics as dyn
from stance.control.inverse_dynamics import InverseDynamicsLaw
from stance.control.qp import MU_EQ_DEFAULT, RHO_DEFAULT, QPLaw
from stance.run.setup import make_controller, make_law, make_setup
from stance.scenario import load_scenario
from stance.sim import simulate

TOL = 1e-8  # the bar


@pytest.fixture(scope="module")
def qp_runs(robot):
    s = load_scenario().with_overrides(law="qp")
    return {e: simulate(s.with_overrides(engine=e), robot) for e in ("stance", "mujoco")}


def _kkt(p) -> dict[str, float]:
    """Residuals of the KKT conditions of a solved Problem (proxsuite's signs: H x + g +
    A'y + C'z_C + z_box = 0, z > 0 on an upper bound, z < 0 on a lower one)."""
    x, y, z = p.x, p.y, p.z
    nin = len(p.l)
    zc, zb = z[:nin], z[nin:]
    cx = p.C @ x
    finite_u, finite_l = np.isfinite(p.u), np.isfinite(p.l)
    primal = max(
        np.abs(p.A @ x - p.b).max(),
        np.maximum(cx - p.u, 0)[finite_u].max(initial=0),
        np.maximum(p.l - cx, 0)[finite_l].max(initial=0),
        np.maximum(x - p.ub, 0)[np.isfinite(p.ub)].max(initial=0),
        np.maximum(p.lb - x, 0)[np.isfinite(p.lb)].max(initial=0),
    )
    box = zb if len(zb) else np.zeros_like(x)
    dual = np.abs(p.H @ x + p.g + p.A.T @ y + p.C.T @ zc + box).max()

    def comp(mult, val, lo, hi):
        up = np.where(np.isfinite(hi), np.maximum(mult, 0) * (hi - val), 0)
        down = np.where(np.isfinite(lo), np.maximum(-mult, 0) * (val - lo), 0)
        return max(np.abs(up).max(initial=0), np.abs(down).max(initial=0))

    complementarity = max(comp(zc, cx, p.l, p.u), comp(box, x, p.lb, p.ub))
    return {"primal": primal, "dual": dual, "complementarity": complementarity}


def test_with_nothing_binding_it_is_the_inverse_dynamics_law(robot):
    """At states of a reachable weight shift, where no inequality of the QP is active, the
    QP with the inverse-dynamics law's objective gives that law's accelerations, wrenches
    and torques to 1e-8: its equalities, wrench maps and torque rows are right."""
    s = load_scenario().with_overrides(law="qp", dx=0.03, dy=0.02)
    run = simulate(s.with_overrides(duration=0.6), robot, step="python")
    setup = make_setup(s, robot)
    qp = make_law(setup)
    assert isinstance(qp, QPLaw)
    qp.settings = replace(qp.settings, objective="joint")
    ctrl = make_controller(setup, "commanded")
    idl = InverseDynamicsLaw(
        robot, ctrl, setup.baumgarte, base_weight=0.0, damping_step=qp.settings.damping_step
    )
    contacts = setup.initial_contacts()
    checked = 0
    for k in (50, 200, 350, 500):
        t, q, v = run.log["t"][k], run.log["q"][k], run.log["v"][k]
        a_qp = qp(t, q, v, contacts)
        assert a_qp.diagnostics["qp_active"] == 0  # nothing binds
        b = idl(t, q, v, contacts)
        x = qp.problem.x[: robot.nv]
        scale = 1 + np.abs(idl.last_acceleration).max()
        assert np.abs(x - idl.last_acceleration).max() < TOL * scale
        fscale = 1 + np.abs(b.wrenches_planned).max()
        np.testing.assert_allclose(a_qp.wrenches_planned, b.wrenches_planned, atol=TOL * fscale)
        np.testing.assert_allclose(a_qp.tau, b.tau, atol=TOL * (1 + np.abs(b.tau).max()))
        checked += 1
    assert checked == 4


def test_where_bounds_bind_the_solution_meets_the_kkt_conditions(robot, qp_runs):
    """Sampled ticks of the paper's run, where the QP's own limits leave room (nothing binds
    in that run: measured), solved with the torques capped at 0.25 N m and the centre of
    pressure kept in the middle 40 % of each sole, so that several bounds bind: primal
    feasibility and complementarity hold to 1e-8, stationarity to 1e-6 (relative)."""
    log = qp_runs["stance"].log
    assert log["law_active"].max() == 0
    setup = make_setup(load_scenario().with_overrides(law="qp"), robot)
    law = make_law(setup)
    law.settings = replace(
        law.settings, torque_limits=np.full(robot.n_joints, 0.25), cop_margin=0.6
    )
    contacts = setup.initial_contacts()
    active = []
    for k in (100, 300, 500, 700, 800, 900, 990):
        out = law(log["t"][k], log["q"][k], log["v"][k], contacts)
        p = law.problem
        assert p.status == "solved"
        r = _kkt(p)
        assert r["primal"] < TOL and r["complementarity"] < TOL, r
        assert r["dual"] < 1e-6 * (1 + np.abs(p.g).max()), r
        active.append(out.diagnostics["qp_active"])
    assert sum(a > 0 for a in active) >= 5, active  # measured 1 to 7 bounds binding


def test_a_tick_the_fast_parameters_miss_is_solved_again_at_the_defaults(robot, qp_runs):
    """QPSettings.rho, mu_eq (proxsuite's proximal parameters, 1e-8 and 1e-5) beside
    proxsuite's defaults (RHO_DEFAULT, MU_EQ_DEFAULT: the law before them) on the problems
    of 101 ticks of the paper's run with the torques capped at 0.25 N m and the CoP in the
    middle 40 % of each sole (bounds bind, some ticks are infeasible). Each problem is
    solved by a fresh solver of each law (init, no history, so that both see the same
    problem from the same start), and every tick the defaults solve is solved, a tick the
    fast parameters do not solve being solved again at the defaults (the problem given
    again) with the defaults' verdict and their solution to TOL (measured 1.5e-12: the
    first solve leaves its workspace rounded; 25-27 of 101 ticks solved again, of the 14-16
    the defaults call infeasible 6-7 solved to eps by the fast parameters). Within a run the solver is kept from tick to tick, and on a tick
    this near infeasibility its verdict turns on that history and on a rounding (as
    between the Python and the compiled law, test_fast_qp.TIGHT), so a run's ticks are not
    compared here."""
    import copy

    log = qp_runs["stance"].log
    setup = make_setup(load_scenario().with_overrides(law="qp"), robot)
    laws = [make_law(setup), make_law(setup)]
    tight = {"torque_limits": np.full(robot.n_joints, 0.25), "cop_margin": 0.6}
    laws[0].settings = replace(laws[0].settings, **tight)
    laws[1].settings = replace(laws[1].settings, rho=RHO_DEFAULT, mu_eq=MU_EQ_DEFAULT, **tight)
    contacts = setup.initial_contacts()
    again = infeasible = 0
    for k in np.linspace(0, len(log) - 1, 101).astype(int):
        laws[0](log["t"][k], log["q"][k], log["v"][k], contacts)  # the tick's problem
        p, d = copy.deepcopy(laws[0].problem), copy.deepcopy(laws[0].problem)
        before = laws[0].resolves
        for law, prob in zip(laws, (p, d), strict=True):
            law._qp = None  # a fresh solver: no history
            law._solve(prob)
        infeasible += d.status != "solved"
        if d.status == "solved":
            assert p.status == "solved", k
        if laws[0].resolves > before:
            again += 1
            assert p.status == d.status, k  # the defaults' verdict stands
            if d.status == "solved":  # the defaults' own solve, to the rounding of the
                # workspace the first solve leaves (measured 1.5e-12)
                assert np.abs(p.x - d.x).max() <= TOL * (1 + np.abs(d.x).max()), k
    assert laws[1].resolves == 0  # the defaults: one solve a tick
    assert again >= 10 and infeasible >= 5, (again, infeasible)  # both paths exercised


@pytest.mark.parametrize("engine", ["stance", "mujoco"])
def test_the_paper_scenario_is_completed_within_every_limit(qp_runs, engine):
    """The paper's transfer, which its own controller cannot complete (the rear leg
    straightens at 0.60 s): the QP lowers the torso and gets there."""
    sm = qp_runs[engine].summary
    assert sm["completed"], sm["failure"]
    ex, ey, ez = sm["torso_final_error_m"]
    assert abs(ex) < 2e-3 and abs(ey) < 2e-3  # measured 0.43 / 0.05 mm (MuJoCo 0.41 / 0.02)
    assert abs(ez) < 0.025  # measured -8.8 mm: it crouched
    assert not [e for e in sm["events"] if e["kind"] in ("singularity", "law fallback")]
    assert sm["joint_limit_violation_max_rad"] <= 1e-3
    assert sm["contacts_feasible"], sm["contacts_first_failure"]
    assert sm["zmp_min_margin_m"] >= 0.01  # measured 42.6 mm
    assert sm["torque_limit_ratio_max"] <= 1.0  # measured 0.45 of the stall torque at 9 V
    assert min(sm["min_leg_singular_value"].values()) > 1e-3


def test_a_failed_solve_falls_back_and_says_so(robot, monkeypatch):
    """Joints without torque that must press each foot down with three times the robot's
    weight: every tick is infeasible, the law applies the equalities' solution (finite),
    and the run says so."""
    from stance import servo

    real = servo.actuator_limits
    monkeypatch.setattr(
        servo, "actuator_limits", lambda r: (np.full(r.n_joints, 1e-6), *real(r)[1:])
    )
    s = load_scenario().with_overrides(law="qp", duration=0.05, qp_min_normal_force=3.0)
    run = simulate(s, robot, step="python")
    sm = run.summary
    assert sm["completed"] and np.all(np.isfinite(run.log["tau"]))
    assert sm["law_fallback_ticks"] == 51
    assert any(e["kind"] == "law fallback" for e in sm["events"])


def test_single_support_has_no_internal_forces(robot):
    """One foot down: the wrench is fixed by the base rows, the QP has no z."""
    s = load_scenario("lift-foot").with_overrides(law="qp")
    setup = make_setup(s, robot)
    law = make_law(setup)
    q = setup.q0
    right = dyn.ContactSet.from_state(robot, q, ("right",), floor_z=s.floor_z)
    law(1.2, q, np.zeros(robot.nv), right)
    assert len(law.problem.x) == robot.nv


def test_check_suggests_a_way_out_that_passes_check(capsys):
    """`stance check` on the paper's numbers (infeasible: the rear leg straightens) prints the
    smallest lowering of the torso and the largest displacement at its height; each,
    given back to `stance check`, is feasible."""
    import re

    from stance.cli import main

    assert main(["check"]) == 1
    out = capsys.readouterr().out
    lower = re.search(r"--lower (\d+\.\d+)", out)
    moved = re.search(r"--dx (\d+\.\d+) --dy (\d+\.\d+)", out)
    assert lower and moved, out
    assert 0.005 < float(lower.group(1)) < 0.015  # measured 7.5 mm
    assert main(["check", "--lower", lower.group(1)]) == 0
    assert main(["check", "--dx", moved.group(1), "--dy", moved.group(2)]) == 0
    capsys.readouterr()
