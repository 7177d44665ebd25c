"""The QP's torque rows on the servos' torque-speed line (stance.servo): in torque
actuation of a robot on servos the model has no back-EMF, so the QP bounds
``|tau + K_emf v'| <= L tau_s`` at ``v' = v + dt a`` (the damping feedforward's velocity);
in servo actuation the model's damping holds K_emf already and the bounds stay; a robot
without a ``[servo_bus]`` has no line."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from stance import servo
from stance.control.qp import QPLaw
from stance.model.build import RobotModel
from stance.run.setup import make_law, make_setup, servo_torque_line
from stance.run.summary import torque_ratios
from stance.runlog import RunLog
from stance.scenario import load_scenario

# The AX-12A of robots/bioloid.toml by hand: 1.5 N m and 59 rpm at 12 V, run at 9 V,
# Torque Limit 1023 (L = 1); the joints' own damping 0.1 N m s/rad.
TAU_S = 1.5 * 9.0 / 12.0  # [N m] 1.125
K_EMF = 1.5 / (59.0 * 2.0 * math.pi / 60.0) - 0.1  # [N m s/rad] 0.14278
ROUNDING = 1e-12  # [N m] a few ulps of the O(1) N m terms the rows sum
SOLVER = 1e-10  # [N m] QPSettings.eps: proxsuite's absolute primal tolerance on a row


def _law(setup) -> QPLaw:
    law = make_law(setup)
    assert isinstance(law, QPLaw)
    return law


def _torque_rows(law: QPLaw, k: int) -> slice:
    """The torque rows of the last tick's C: after the k feet's 17 cone rows."""
    return slice(17 * k, 17 * k + law.robot.n_joints)


@pytest.fixture(scope="module")
def torque_setup(robot):
    return make_setup(load_scenario().with_overrides(law="qp"), robot)


def _moving(robot, setup, speed: float) -> np.ndarray:
    """v (nv,): every leg joint whose start-posture torque is above 0.05 N m moving at
    ``speed`` [rad/s] in that torque's direction (so that K_emf v adds to it), the rest
    still."""
    law = _law(setup)
    tau0 = law(0.0, setup.q0, np.zeros(robot.nv), setup.initial_contacts()).tau[6:]
    v = np.zeros(robot.nv)
    legs = slice(0, 12)
    v[6:18] = speed * np.sign(tau0[legs]) * (np.abs(tau0[legs]) > 0.05)
    return v


def test_the_settings_carry_the_line_by_hand(torque_setup):
    st = _law(torque_setup).settings
    assert st.emf is not None
    np.testing.assert_allclose(st.emf, K_EMF, rtol=1e-14)
    np.testing.assert_allclose(st.torque_limits, TAU_S, rtol=1e-14)  # L tau_s, L = 1


def test_torque_rows_are_the_line_by_hand(robot, torque_setup):
    """At the start posture with the right knee moving at v = -1.5 rad/s, the torque rows'
    bounds are those of the law without the line shifted by -K_emf v on the knee's row only
    (u - l = 2 L tau_s on every row), and every row gains dt K_emf on its joint's
    acceleration (the K_emf dt a of v'), as the damping feedforward's dt D."""
    setup, j, vj = torque_setup, 3, -1.5
    contacts = setup.initial_contacts()
    v = np.zeros(robot.nv)
    v[6 + j] = vj
    line, plain = _law(setup), _law(setup)
    plain.settings = replace(plain.settings, emf=None)
    tau = line(0.0, setup.q0, v, contacts).tau[6:]
    plain(0.0, setup.q0, v, contacts)
    p, p0 = line.problem, plain.problem
    assert p is not None and p0 is not None
    rows = _torque_rows(line, len(contacts.feet))
    shift = np.zeros(robot.n_joints)
    shift[j] = -K_EMF * vj
    np.testing.assert_allclose(p.u[rows], p0.u[rows] + shift, atol=ROUNDING, rtol=0)
    np.testing.assert_allclose(p.l[rows], p0.l[rows] + shift, atol=ROUNDING, rtol=0)
    np.testing.assert_allclose(p.u[rows] - p.l[rows], 2 * TAU_S, atol=ROUNDING, rtol=0)
    dC = p.C[rows] - p0.C[rows]
    expected = np.zeros_like(dC)
    dt = line.settings.damping_step
    assert dt == setup.scenario.dt  # the stance engine's implicit step
    expected[np.arange(robot.n_joints), 6 + np.arange(robot.n_joints)] = dt * K_EMF
    np.testing.assert_allclose(dC, expected, atol=ROUNDING, rtol=0)
    # and the rows read tau + K_emf v' at the solution: u = L tau_s - c, c the constant
    # (h_j - Jj f0 + K_emf v), so tau + K_emf (v + dt a) = C x + c = C x + L tau_s - u
    assert p.x is not None
    a = p.x[: robot.nv]
    np.testing.assert_allclose(
        p.C[rows] @ p.x + TAU_S - p.u[rows], tau + K_EMF * (v[6:] + dt * a[6:]), atol=ROUNDING
    )


def test_where_the_line_binds_the_torques_stay_on_it(robot, torque_setup):
    """Leg joints at 1.4 rad/s each in its torque's direction: unbounded, the QP asks
    |tau| <= 1.06 N m (below L tau_s: the stall bound alone is not active) but |tau +
    K_emf v'| up to 1.32 N m, past the line; with the line every joint's stays within L
    tau_s to the solver's tolerance."""
    setup = torque_setup
    contacts = setup.initial_contacts()
    v = _moving(robot, setup, 1.4)

    def tick(emf, limits):
        law = _law(setup)
        law.settings = replace(law.settings, emf=emf, torque_limits=limits)
        out = law(0.0, setup.q0, v, contacts)
        assert law.problem is not None and law.problem.status == "solved"
        a = law.problem.x[: robot.nv]
        return out.tau[6:], out.tau[6:] + K_EMF * (v[6:] + law.settings.damping_step * a[6:])

    n = robot.n_joints
    tau, line = tick(None, np.full(n, np.inf))
    assert np.abs(tau).max() < TAU_S
    assert np.abs(line).max() > 1.1 * TAU_S
    _, line_stall = tick(None, np.full(n, TAU_S))  # the stall bound alone: not active
    assert np.abs(line_stall).max() > 1.1 * TAU_S
    law = _law(setup)
    _, line = tick(law.settings.emf, law.settings.torque_limits)
    assert np.abs(line).max() <= TAU_S + SOLVER
    assert np.abs(line).max() >= TAU_S - SOLVER  # it binds


def test_servo_actuation_does_not_count_the_back_emf_twice(robot):
    """In servo actuation the law's model has D + K_emf as its joint damping
    (servo.servo_robot): the QP then has no line of its own and the stall bound."""
    setup = make_setup(load_scenario().with_overrides(law="qp", actuation="servo"), robot)
    law = _law(setup)
    assert law.settings.emf is None
    assert servo_torque_line(setup) is None
    np.testing.assert_allclose(law.robot.damping, setup.joint_damping + K_EMF, rtol=1e-14)
    np.testing.assert_allclose(law.settings.torque_limits, TAU_S, rtol=1e-14)


def test_a_robot_without_a_servo_bus_has_no_line(robot):
    desc = replace(robot.description, servo_bus=None)
    bare = RobotModel(desc)
    setup = make_setup(load_scenario().with_overrides(law="qp"), bare)
    law = _law(setup)
    assert law.settings.emf is None
    assert servo_torque_line(setup) is None
    effort, _, _ = servo.actuator_limits(bare)
    np.testing.assert_array_equal(law.settings.torque_limits, effort)


def test_the_summary_ratio_is_against_the_line_by_hand():
    """torque_ratios: |tau + K_emf v'| / (L tau_s), v' the next row's v for a step h = dt,
    the last row at its own v; without a line |tau| / torque_limits."""
    tau = np.zeros((2, 7))
    v = np.zeros((2, 7))
    tau[:, 6], v[:, 6] = [0.5, -0.2], [1.0, 3.0]
    arrays = {"t": np.array([0.0, 0.001]), "tau": tau, "v": v}
    meta = {"dt": 0.001, "torque_limits": [2.0]}
    np.testing.assert_allclose(torque_ratios(RunLog(arrays, meta))[:, 0], [0.25, 0.1])
    meta["torque_line"] = {"max_torque": [1.0], "emf": [0.1], "velocity_step": 0.001}
    ratio = torque_ratios(RunLog(arrays, meta))[:, 0]
    np.testing.assert_allclose(ratio, [abs(0.5 + 0.1 * 3.0), abs(-0.2 + 0.1 * 3.0)], rtol=1e-14)
