"""The compiled closed-loop step (issue 7) against the Python implementation it reproduces.

Cross-checks, all at 1e-10: the whole paper's run (every logged array, the events, the
summary) against :func:`stance.sim.simulate`; single steps from random states against
:func:`stance.integrator.step`; the controller against
:class:`~stance.control.operational.OperationalSpaceController` in its three transfer
modes; the failure paths (contact error, kinematic singularity) and the fallbacks.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from stance import dynamics as dyn
from stance import integrator, sim
from stance.control.operational import OperationalSpaceController
from stance.control.paper import PaperLaw, home_posture
from stance.engines.compiled import CompiledEngine
from stance.errors import KinematicsError, StanceError
from stance.fast import build
from stance.fast import library as fast
from stance.fast._abi import UnsupportedError
from stance.fast.bench import bench_scenario, compiled_model
from stance.run.loop import in_ci
from stance.run.setup import make_setup
from stance.scenario import load_scenario

TOL = 1e-10  # the bar


def _require_lib() -> None:
    """Skip without the library, except in CI (CI=true), where a missing library fails:
    parity is never skipped silently there (see conftest.compiled_library)."""
    if not fast.available():
        if in_ci():
            pytest.fail(f"CI: the compiled step is not available: {fast.unavailable_reason()}")
        pytest.skip(str(fast.unavailable_reason()))


@pytest.fixture(autouse=True)
def needs_lib(request):
    if "no_lib" not in request.keywords:
        request.getfixturevalue("compiled_library")


@pytest.fixture(scope="module")
def paper():
    return bench_scenario()  # joint limits in the dynamics are not compiled yet


@pytest.fixture(scope="module")
def runs(robot, paper):
    """The paper's full second on both implementations."""
    _require_lib()
    return sim.simulate(paper, robot, step="python"), sim.simulate(paper, robot, step="compiled")


@pytest.fixture(scope="module")
def compiled(robot, paper):
    _require_lib()
    return compiled_model(paper, robot)


def _setup(robot, s):
    """(q0, contacts, Baumgarte gains, trajectory, controller gains) of a scenario."""
    st = make_setup(s, robot)
    return st.q0, st.initial_contacts(), st.baumgarte, st.plan.torso, st.gains


# ------------------------------------------------------------------------- the whole run


def test_paper_run_equals_the_python_loop_to_1e_10(runs):
    ref, out = runs
    assert set(out.log.arrays) == set(ref.log.arrays)
    assert len(out.log) == len(ref.log) == 1001
    for key, a in ref.log.arrays.items():
        b = out.log[key]
        assert b.shape == a.shape, key
        np.testing.assert_allclose(b, a, rtol=0, atol=TOL, err_msg=key)
    # the run is not trivial: the torso moved, the feet carried the weight, the ZMP moved
    assert np.ptp(out.log["q"][:, 0]) > 0.01  # the paper's law tracks poorly: ~2 cm of 5
    assert out.log["wrenches"][:, :, 2].sum(axis=1).min() > 5.0
    assert np.ptp(out.log["zmp"][:, 0]) > 0.01


def test_paper_run_has_the_same_events_summary_and_meta(runs):
    ref, out = runs
    assert [e.as_dict() for e in out.events] == [e.as_dict() for e in ref.events]
    assert any(e.kind == "singularity" for e in out.events)  # the paper's leg straightens
    assert out.log.meta == ref.log.meta
    for key, val in ref.summary.items():
        if key in ("wall_time_s", "step", "law_step"):  # how long, which implementation
            continue
        got = out.summary[key]
        if isinstance(val, float) or (isinstance(val, list) and val and isinstance(val[0], float)):
            assert got == pytest.approx(val, rel=0, abs=TOL), key
        elif isinstance(val, dict):
            assert got.keys() == val.keys(), key
            for k, x in val.items():
                assert got[k] == (pytest.approx(x, rel=0, abs=TOL) if isinstance(x, float) else x)
        else:
            assert got == val, key


@pytest.mark.parametrize(
    "override",
    [
        {"max_contact_error": 2e-6},
        {"dx": 0.0, "dy": 0.0},
        {"control_dt": 0.004},
        {"dt": 0.0005, "control_dt": 0.001},
        {"lower": 0.01},  # a seventh profile: the torso also goes down (a ramp on z)
    ],
)
def test_other_runs_agree_too(robot, paper, override):
    """A run stopped by a contact error (the divergence path), a motionless one, a slower
    controller (zero-order hold over 4 steps) and a finer step."""
    s = paper.with_overrides(duration=0.3, **override)
    ref, out = sim.simulate(s, robot, step="python"), sim.simulate(s, robot, step="compiled")
    assert out.summary["completed"] == ref.summary["completed"]
    assert out.summary["failure"] == ref.summary["failure"]
    assert [e.as_dict() for e in out.events] == [e.as_dict() for e in ref.events]
    assert len(out.log) == len(ref.log)
    for key in ("q", "v", "wrenches", "zmp", "joint_ref"):
        np.testing.assert_allclose(out.log[key], ref.log[key], rtol=0, atol=TOL, err_msg=key)
    if "max_contact_error" in override:
        assert not out.summary["completed"] and "constraint error" in out.summary["failure"]


# -------------------------------------------------------------------------- single steps


def _random_state(robot, q0, rng):
    q = pin.integrate(robot.model, q0, 0.05 * rng.normal(size=robot.nv))
    v = 0.3 * rng.normal(size=robot.nv)
    tau = np.concatenate([np.zeros(6), 0.2 * rng.normal(size=robot.nv - 6)])
    return q, v, tau


def test_step_equals_integrator_step_from_random_states(robot, paper, compiled, rng):
    q0, contacts, bg, *_ = _setup(robot, paper)
    for _ in range(10):
        q, v, tau = _random_state(robot, q0, rng)
        ref = integrator.step(robot, q, v, tau, contacts, bg, paper.dt)
        st, out = compiled.step(q, v, tau)
        assert st == 0
        d = ref.dynamics
        np.testing.assert_allclose(out["q_next"], ref.q_next, rtol=0, atol=TOL)
        np.testing.assert_allclose(out["v_next"], ref.v_next, rtol=0, atol=TOL)
        np.testing.assert_allclose(out["a"], d.a, rtol=0, atol=TOL)
        np.testing.assert_allclose(
            out["wrenches"], d.wrenches, rtol=0, atol=1e-9 * (1 + abs(d.wrenches).max())
        )
        for key in ("contact_acc", "uc", "ec", "vc"):
            np.testing.assert_allclose(out[key], getattr(d, key), rtol=0, atol=TOL, err_msg=key)
        assert not out["rank_deficient"]
        # Eigen's and LAPACK's condition estimators: the same order of magnitude
        assert 0.1 < out["kkt_rcond"] * d.kkt_condition < 10


def test_replay_equals_single_steps(robot, paper, compiled, rng):
    q0 = make_setup(paper, robot).q0
    states = [_random_state(robot, q0, rng) for _ in range(4)]
    Q, V, T = (np.array(x) for x in zip(*states, strict=True))
    st, qn, vn = compiled.replay(Q, V, T)
    assert st == 0
    for i, (q, v, tau) in enumerate(states):
        _, out = compiled.step(q, v, tau)
        np.testing.assert_array_equal(qn[i], out["q_next"])
        np.testing.assert_array_equal(vn[i], out["v_next"])


def test_step_reports_a_mass_matrix_that_is_not_positive_definite(robot, paper, compiled):
    q0 = make_setup(paper, robot).q0
    q = q0.copy()
    q[7] = np.nan
    st, _ = compiled.step(q, np.zeros(robot.nv), np.zeros(robot.nv))
    assert st != 0


# ---------------------------------------------------------------------------- controller


@pytest.mark.parametrize("transfer", ["commanded", "realized", "direct"])
def test_command_equals_the_python_controller(robot, paper, compiled, rng, transfer):
    q0, contacts, bg, traj, gains = _setup(robot, paper)
    ctrl = OperationalSpaceController(robot, q0, traj, gains, paper.reference_foot, transfer)
    law = PaperLaw(robot, ctrl, home_posture(robot, q0, paper.home))
    for t in (0.0, 0.37, 0.8):
        q, v, _ = _random_state(robot, q0, rng)
        ref = ctrl.command(t, q, v)
        u, feet = compiled.command(t, q, v, transfer)
        np.testing.assert_allclose(u, ref.u, rtol=0, atol=1e-9 * (1 + abs(ref.u).max()))
        if transfer == "commanded":  # the run's law: the paper's, eq. (12)
            tau, u_law, _, _ = compiled.law(t, q, v)
            np.testing.assert_allclose(tau, law(t, q, v).tau, rtol=0, atol=TOL)
            np.testing.assert_allclose(u_law, u, rtol=0, atol=1e-9 * (1 + abs(ref.u).max()))
        for f, fc in ref.feet.items():
            for key in ("x", "x_ref", "error", "u_x"):
                np.testing.assert_allclose(feet[f][key], getattr(fc, key), rtol=0, atol=TOL)
            assert feet[f]["sigma_min"] == pytest.approx(fc.sigma_min, abs=TOL)
            assert feet[f]["damping"] == pytest.approx(fc.damping, abs=TOL)


def test_damped_and_singular_legs_agree(robot, paper, compiled):
    """Straight right leg (sigma_min ~ 0: the SVD path), nearly straight (damped), bent."""
    q0, contacts, bg, traj, gains = _setup(robot, paper)
    ctrl = OperationalSpaceController(robot, q0, traj, gains, paper.reference_foot)
    ids = robot.feet["right"]
    thigh, shank = (np.array(robot.description.joint(n).d) for n in ids.leg_joints[3:5])
    straight = np.arctan2(-thigh[0], -thigh[2]) - np.arctan2(-shank[0], -shank[2])
    for knee in (straight, straight + 0.03, 0.2):
        q = q0.copy()
        q[ids.leg_q] = [0.0, 0.0, -knee / 2, knee, -knee / 2, 0.0]
        v = np.zeros(robot.nv)
        ref = ctrl.command(0.5, q, v)
        u, feet = compiled.command(0.5, q, v)
        fr = ref.feet["right"]
        assert feet["right"]["sigma_min"] == pytest.approx(fr.sigma_min, abs=TOL)
        assert feet["right"]["damping"] == pytest.approx(fr.damping, abs=TOL)
        np.testing.assert_allclose(u, ref.u, rtol=0, atol=1e-9 * (1 + abs(ref.u).max()))
        if knee == straight:
            assert fr.sigma_min < 1e-9 and fr.damping > 0
        elif knee != 0.2:
            assert 1e-4 < fr.sigma_min < gains.dls_threshold and fr.damping > 0


def test_rpy_singularity_raises_the_same_kinematics_error(robot, paper, compiled):
    q0 = make_setup(paper, robot).q0
    q = q0.copy()
    q[robot.feet["right"].leg_q] = [0, 0, -np.pi / 2, 0, 0, 0]  # the foot pitched by -90 deg
    ctrl = OperationalSpaceController(robot, q0, *_setup(robot, paper)[3:])
    with pytest.raises(KinematicsError) as ref:
        ctrl.command(0.0, q, np.zeros(robot.nv))
    with pytest.raises(KinematicsError) as got:
        compiled.command(0.0, q, np.zeros(robot.nv))
    assert str(got.value) == str(ref.value)


# ----------------------------------------------------------------------- scope, fallback


def test_what_is_not_compiled_says_so(robot):
    """A walk's world references under a law other than the QP are not compiled: it says so."""
    walk = load_scenario("walk").with_overrides(law="inverse-dynamics", duration=0.01)
    with pytest.raises(UnsupportedError, match="not compiled"):
        compiled_model(walk, robot)
    with pytest.raises(UnsupportedError, match="not compiled"):
        sim.simulate(walk, robot, step="compiled")


def test_mujoco_is_not_our_engines_loop_but_compiles_its_own(robot, paper):
    """MuJoCo is not our engine's compiled loop; ``--step compiled`` runs MuJoCo's own
    (stance.fast.mujoco_loop, tests/test_fast_mujoco_loop.py)."""
    s = paper.with_overrides(engine="mujoco", duration=0.01)
    with pytest.raises(UnsupportedError, match="not compiled"):
        compiled_model(s, robot)
    assert sim.simulate(s, robot, step="compiled").summary["step"] == "compiled"


def test_a_walk_is_not_compiled(robot):
    """A walk's plan replaces the torso and foot trajectories by world references, which
    the compiled loop follows under the QP law only (tests/test_fast_walk.py): under
    another law it says so, and auto runs Python."""
    s = load_scenario("walk").with_overrides(law="inverse-dynamics", joint_limits=False)
    setup = make_setup(s, robot)
    reason = CompiledEngine.supports(setup)
    assert reason is not None and "world references" in reason


@pytest.mark.no_lib
def test_without_the_library_everything_says_why(robot, paper, monkeypatch, tmp_path):
    monkeypatch.setenv("STANCE_FAST_DIR", str(tmp_path))
    fast._library.cache_clear()
    try:
        assert not fast.available()
        assert "not built" in str(fast.unavailable_reason())
        with pytest.raises(UnsupportedError, match="not built"):
            compiled_model(paper, robot)
        with pytest.raises(StanceError, match="not built"):
            sim.simulate(paper, robot, step="compiled")
        monkeypatch.setenv("CI", "true")  # in CI, auto must not fall back silently
        with pytest.raises(StanceError, match="not built"):
            sim.simulate(paper, robot, step="auto")
        monkeypatch.setenv("CI", "false")
        assert sim.simulate(paper.with_overrides(duration=0.005), robot).summary["step"] == "python"
    finally:
        monkeypatch.undo()
        fast._library.cache_clear()


@pytest.mark.no_lib
def test_the_library_tag_follows_source_flags_and_cpu(monkeypatch):
    tag = build.tag()
    assert len(tag) == 12 and build.library_path().name == f"libstance_fast-{tag}.so"
    monkeypatch.setenv("STANCE_FAST_PORTABLE", "1")
    assert build.tag() != tag and "-march=native" not in build.flags()
    cmd = build.command(build.library_path())
    assert cmd[-1] == str(build.library_path()) and str(build.SOURCE) in cmd


@pytest.mark.no_lib
def test_dynamics_tolerance_is_not_trivial(robot, paper):
    """The 1e-10 bar is far below the quantities compared (so equality is meaningful)."""
    q0, contacts, bg, *_ = _setup(robot, paper)
    res = dyn.solve(robot, q0, np.zeros(robot.nv), np.zeros(robot.nv), contacts, bg)
    assert abs(res.wrenches[:, 2]).sum() > 1e8 * TOL
