"""Summary numbers that hold (issue 18): a start on the floor and settled, contact
feasibility per row (tests/test_schedule.py, tests/test_contact_wrench.py), and a centroidal
ZMP that checks the wrenches independently."""

from __future__ import annotations

import numpy as np
import pytest

from stance import dynamics as dyn
from stance.run.setup import PROJECTION_MAX, make_setup
from stance.scenario import load_scenario
from stance.sim import simulate
from stance.zmp import zmp_from_contacts, zmp_from_momentum

AGREE = 5e-4  # [m] wrench ZMP against centroidal ZMP along a run (first order in dt)


@pytest.fixture(scope="module")
def runs(robot):
    s = load_scenario()
    cases = {
        "stance-paper": s,
        "stance-id": s.with_overrides(law="inverse-dynamics"),
        "mujoco-id": s.with_overrides(law="inverse-dynamics", engine="mujoco"),
        "mujoco-servo": s.with_overrides(actuation="servo", engine="mujoco"),
    }
    return {k: simulate(v, robot) for k, v in cases.items()}


def test_initial_posture_is_put_on_the_floor(robot):
    """The paper's q0 is rounded to 1e-4 rad: its soles are pitched by that much. The setup
    moves it (least squares) until both soles are flat on the floor, by less than 1e-3."""
    s = load_scenario()
    setup = make_setup(s, robot)
    proj = setup.projection
    assert proj["applied"] and 1e-6 < proj["max_joint_change_rad"] < PROJECTION_MAX
    zero = np.zeros(robot.nv)
    before = make_setup(s.with_overrides(project_initial=False), robot)
    ec_before = dyn.contact_terms(robot, before.q0, zero, before.initial_contacts()).ec
    ec = dyn.contact_terms(robot, setup.q0, zero, setup.initial_contacts()).ec
    rows = [2, 3, 4, 8, 9, 10]  # z, roll, pitch of both feet
    assert np.abs(ec_before[rows]).max() > 5e-5  # measured 1.3e-5 m, 1.0e-4 rad
    assert np.abs(ec[rows]).max() < 1e-12


def test_mujoco_starts_settled_at_our_engines_zmp(runs):
    """Settled on MuJoCo's soft floor before t = 0, the inverse-dynamics run's first ZMP is
    within 1 mm of our engine's (it was 46 mm off before: 77.0 against 31.4 mm)."""
    mj, ours = runs["mujoco-id"], runs["stance-id"]
    settle = mj.summary["settle"]
    assert settle["sole_contacts"] == 8 and settle["residual_force"] < 1e-9
    assert settle["vertical_force_n"] == pytest.approx(mj.summary["weight_n"], rel=1e-3)
    d = np.linalg.norm(mj.log["zmp"] - ours.log["zmp"], axis=1)
    assert d[0] < 1e-3  # measured 0.37 mm


@pytest.mark.parametrize("name", ["mujoco-id"])
def test_minima_do_not_come_from_the_start(runs, name):
    """Starting the count 10 ms later changes none of the reported minima. (Servos are
    switched on at t = 0 with zero error, so their joints sag into the compliance in the
    first milliseconds in both engines: a real transient, not the contacts settling.)"""
    from stance.run.feasibility import contact_feasibility

    log = runs[name].log
    later = type(log)({k: v[10:] for k, v in log.arrays.items()}, log.meta)
    assert np.nanmin(later["zmp_margin"]) == np.nanmin(log["zmp_margin"])
    full = contact_feasibility(log, 0.8)
    late = contact_feasibility(later, 0.8)
    for key in ("foot_normal_force_min_n", "foot_cop_margin_min_m", "foot_friction_ratio_max"):
        assert late[key] == full[key], key


@pytest.mark.parametrize("name", ["stance-paper", "stance-id", "mujoco-id", "mujoco-servo"])
def test_centroidal_zmp_agrees_with_the_wrench_zmp(runs, name):
    """The floor's push the motion needed (momentum of the logged states) against the one
    the engine reported (its wrenches): within AGREE along the run (measured 0.03 to 0.36 mm;
    the forward difference is first order in dt). The last row's estimate is the backward
    difference, the step before it: a torque that changes at that row (servos: a goal row
    arriving, a set-point reaching its goal) is not in it, so it is left out."""
    log = runs[name].log
    d = np.linalg.norm(log["zmp"] - log["zmp_centroidal"], axis=1)
    impulses = np.flatnonzero(np.abs(log["impulse"]).sum(axis=(1, 2)) > 0)
    d[impulses - 1] = np.nan  # an impulse at the end of a step is not in its wrench
    assert runs[name].summary["zmp_centroidal_max_diff_m"] == pytest.approx(np.nanmax(d))
    assert np.nanmax(d[:-1]) < AGREE


def test_centroidal_zmp_is_not_fed_by_the_wrenches(robot, runs):
    """It is a function of the states alone (recomputed from q and v it is the logged one),
    so a wrong wrench shows: 0.5 N more under one foot moves the wrench ZMP by millimetres
    and the agreement fails, while the centroidal ZMP does not move."""
    log = runs["stance-id"].log
    dt, floor = log.meta["dt"], log.meta["floor_z"]
    again = zmp_from_momentum(robot, log["q"], log["v"], dt, floor)
    np.testing.assert_array_equal(again, log["zmp_centroidal"])
    w = log["wrenches"].copy()
    w[:, 0, 2] += 0.5
    wrong = np.array(
        [zmp_from_contacts(log["contact_points"][k], w[k], floor) for k in range(len(log))]
    )
    assert np.nanmax(np.linalg.norm(wrong - log["zmp_centroidal"], axis=1)) > 2 * AGREE
    v = log["v"].copy()
    v[:, 0] *= 1.5  # a wrong state moves the centroidal ZMP instead
    moved = zmp_from_momentum(robot, log["q"], v, dt, floor)
    assert np.nanmax(np.linalg.norm(moved - log["zmp"], axis=1)) > 2 * AGREE
