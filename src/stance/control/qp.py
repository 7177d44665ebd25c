"""A whole-body QP law that respects the floor, the joints and the servos (issue 12).

Each control tick solves one QP (proxsuite's dense solver) over the accelerations ``a``
(nv,) and the internal contact forces ``z``; the contact wrenches and the joint torques
follow from them, linearly:

* wrenches: ``F = P (H_b a + h_b) + N z`` (6k,): ``P`` the (load-share weighted) pseudo-
  inverse of ``Jc_b^T``, so that the floating-base rows of eq. (1) hold for any (a, z), and
  ``N`` a basis of its null space, the 6 internal-force directions of double support (none
  in single support, or when a foot's load share is 0: that foot then carries nothing);
* torques: ``tau_j = H_j a + h_j + dt D_j a - Jc_j^T F`` (the joint rows of eq. 1, with the
  damping feedforward of :mod:`stance.control.inverse_dynamics`).

Equalities: every active contact's acceleration with the simulator's Baumgarte terms,
``Jc a + Jcdot v = -(Kd v_c + Kp e_c)`` (eq. 2-3).

Inequalities:

* per active foot, the contact wrench cone of its sole (:mod:`stance.contact_wrench`) with
  the friction pyramid inscribed in the floor's cone (``mu / sqrt 2``), the sole shrunk by
  ``cop_margin`` for the centre of pressure, the yaw moment bound, and a normal force of at
  least ``min_normal_force`` of the weight times the foot's load share;
* joint torques within the actuators' (the servo's stall torque at its supply voltage);
  with ``emf`` (a robot on servos planned in torque actuation, whose model lacks the
  motor's back-EMF) the servo's torque-speed line instead (:mod:`stance.servo`: the drive
  gives at most ``L tau_s`` less the back-EMF torque ``K_emf qdot``),
  ``-L tau_s <= tau_j + K_emf,j v_j' <= L tau_s``, at the velocity ``v' = v + dt a`` of the
  damping feedforward (:mod:`stance.control.inverse_dynamics`, ``dt = damping_step``);
* joint accelerations within viability bounds for the position limits and within the
  speed limits, and every leg's hip-to-ankle distance viably below ``(1 - reach_margin)``
  of its reach (:mod:`stance.control.bounds`): the legs never straighten into the
  singularity.

Cost (``objective = "task"``, the default; weights :class:`QPWeights`, the accelerations of
eq. 11 as the tasks' targets): the reference stance foot's pose relative to the torso (the
torso's motion, seen from that foot): horizontal position and orientation high, height low,
so the robot crouches when the path is out of reach; a swinging foot's pose; the arms' PD
to 0; a posture regularisation of the legs; the internal forces. With ``objective =
"joint"`` the cost is the inverse-dynamics law's instead, ``||a_j - u_q||^2`` on every joint
(the controller's eq. 10 accelerations, both legs): with no inequality active the solution
is then that law's, accelerations, wrenches and torques (tests/test_qp.py, 1e-8), which
checks every equality and map of the QP against it.

A failed solve is reported (``diagnostics["qp_status"]``, an event in the run) and the law
falls back to the solution of the equalities alone (the inverse-dynamics law), never NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
import proxsuite

from stance import dynamics as dyn
from stance import small_linalg
from stance.contact_wrench import RectangularSole
from stance.control.bounds import joint_bounds, reach_bound
from stance.control.law import LawOutput
from stance.control.operational import OperationalSpaceController
from stance.control.tasks import TaskCost
from stance.legs import LegGeometry
from stance.model.build import RobotModel
from stance.rotations import rot_z as rotation_z

SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
# proxsuite's own default_rho, default_mu_eq: the second solve of a tick the first one (at
# QPSettings.rho, mu_eq) did not solve; its verdict is the tick's (cpp/qp.hpp the same)
RHO_DEFAULT, MU_EQ_DEFAULT = 1e-6, 1e-3
STATUS = {"solved": 0, "fallback": 1}
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class QPWeights:
    torso_horizontal: float = 1.0  # the reference foot's x, y relative to the torso
    torso_height: float = 1e-2  # its z: low, so the torso goes down to reach
    torso_orientation: float = 1.0
    swing_foot: float = 1.0  # a foot in the air, all six axes
    com: float = 1.0  # the CoM's horizontal position, where the plan gives one (a walk)
    arms: float = 1e-2  # the arms' joint PD to 0 (the paper's)
    posture: float = 1e-4  # the legs' joints toward their initial angles (regularisation)
    internal_forces: float = 1e-6  # [1/N^2] the internal contact forces z


@dataclass(frozen=True)
class QPSettings:
    period: float  # [s] the control period T (bounds hold over it)
    friction: float  # the floor's friction coefficient mu
    weight: float  # [N] the robot's weight
    torque_limits: np.ndarray  # (n,) [N m]
    velocity_limits: np.ndarray  # (n,) [rad/s]
    damping_step: float = 0.0  # [s] see stance.control.inverse_dynamics
    # (n,) [N m s/rad] the servos' back-EMF K_emf where the model lacks it (torque actuation
    # of a robot on servos, stance.servo.emf_damping): the torque rows bound tau + K_emf v'
    # (the servo's torque-speed line, see _inequalities); None: the torques alone
    emf: np.ndarray | None = None
    objective: str = "task"  # "task" (weighted tasks) or "joint" (the inverse dynamics law's)
    weights: QPWeights = field(default_factory=QPWeights)
    min_normal_force: float = 0.01  # [fraction of the weight] per foot, times its share
    cop_margin: float = 0.1  # [fraction of the sole's half-sizes] kept free around the CoP
    limit_deceleration: float = 50.0  # [rad/s^2] A of the joint-position viability bounds
    reach_margin: float = 0.01  # [fraction of the reach] a leg stays this much bent
    reach_deceleration: float = 2.0  # [m/s^2] A of the reach bound
    posture_kp: float = 100.0  # [1/s^2] the posture regularisation's PD
    posture_kd: float = 20.0  # [1/s]
    eps: float = 1e-10  # proxsuite's absolute tolerance
    max_iter: int = 1000  # proxsuite's iteration limit
    # proxsuite's proximal parameters at the start of a solve (its defaults 1e-6, 1e-3): these
    # take a tick from ~3 semi-smooth Newton iterations to ~1 (docs/performance.md), with the
    # duality gap held to eps too (they can stop with the residuals met 3e-6 above the
    # optimum where bounds bind); a solve they do not finish is solved again at proxsuite's
    # defaults without the gap test (the law's before: RHO_DEFAULT), whose verdict stands
    rho: float = 1e-8
    mu_eq: float = 1e-5


@dataclass
class Problem:
    """The last tick's QP, for inspection and tests: ``min 1/2 x'Hx + g'x``,
    ``A x = b``, ``l <= C x <= u``, ``lb <= x <= ub``; x = (a, z)."""

    H: np.ndarray
    g: np.ndarray
    A: np.ndarray
    b: np.ndarray
    C: np.ndarray
    l: np.ndarray
    u: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    x: np.ndarray | None = None
    y: np.ndarray | None = None  # equality multipliers
    z: np.ndarray | None = None  # inequality multipliers (C rows, then the box)
    status: str = "not run"


class QPLaw:
    name = "qp"

    def __init__(
        self,
        robot: RobotModel,
        controller: OperationalSpaceController,
        gains: dyn.BaumgarteGains,
        settings: QPSettings,
        q_posture: np.ndarray,
        geoms: dict[str, LegGeometry],
        load_share=None,
        references=None,
    ):
        """``references``: a plan's world references (a walk's: CoM, swing feet)."""
        self.robot, self.controller, self.gains, self.settings = robot, controller, gains, settings
        self.references = references
        self._t = 0.0
        self.q_posture = np.array(q_posture[7:], dtype=float)
        self.geoms, self.load_share = geoms, load_share
        self.problem: Problem | None = None
        self._qp: Any = None  # proxsuite's dense QP, kept between ticks (warm start)
        self._shape: tuple[int, int, int] | None = None
        self._legs = np.concatenate([robot.feet[f].leg_v for f in robot.feet])
        self._arms = 6 + np.asarray(controller.other_joints, dtype=int)
        self._tiled: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}  # (gains, k) -> tiled
        self._cones: tuple[Any, dict[str, np.ndarray]] = (None, {})  # (settings, U per foot)
        self._a0 = np.zeros(robot.nv)
        self.iterations = 0  # proxsuite's iterations at the last tick (both solves)
        self.resolves = 0  # the ticks solved again at proxsuite's defaults (see _solve)

    # ------------------------------------------------------------------------ the tick
    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, contacts: dyn.ContactSet):
        robot, st = self.robot, self.settings
        self._t = t
        cmd = self.controller.command(t, q, v, contacts.feet)
        terms = dyn.dynamics_terms(robot, q, v)
        ct = dyn.contact_terms(robot, q, v, contacts)
        alpha = self._shares(t, contacts.feet)
        P, N = _wrench_maps(ct.Jc[:, :6], alpha)
        G = P @ terms.H[:6]  # F = G a + N z + f0
        f0 = P @ terms.h[:6]
        prob = self._build(q, v, cmd, terms, ct, contacts, G, N, f0, alpha)
        status = self._solve(prob)
        x = prob.x if status == "solved" and prob.x is not None else _equalities_only(prob)
        prob.x = x
        nv = robot.nv
        a, zz = x[:nv], x[nv:]
        F = G @ a + N @ zz + f0
        rhs = terms.H @ a + terms.h + st.damping_step * terms.damping * a
        tau = np.zeros(nv)
        tau[6:] = rhs[6:] - ct.Jc[:, 6:].T @ F
        self.problem = prob
        active = _active_rows(prob) if status == "solved" else -1
        diag = {"qp_status": float(STATUS["solved" if status == "solved" else "fallback"])}
        diag["qp_active"] = float(active)
        return LawOutput(tau, cmd, F.reshape(-1, 6), diag)

    def _shares(self, t: float, feet: tuple[str, ...]) -> np.ndarray | None:
        if self.load_share is None:
            return None
        alpha = np.array([self.load_share(f, t) for f in feet], dtype=float)
        return None if (alpha == alpha[0]).all() and alpha[0] > 0 else alpha

    # ----------------------------------------------------------------------- the QP
    # Every term below reads robot.data as :func:`stance.dynamics.contact_terms` leaves it:
    # the placements, velocities, accelerations at a = 0 and joint Jacobians at (q, v), one
    # pass of the kinematics a tick.
    def _build(self, q, v, cmd, terms, ct, contacts, G, N, f0, alpha) -> Problem:
        robot, st, w = self.robot, self.settings, self.settings.weights
        nv, nz = robot.nv, N.shape[1]
        nx = nv + nz
        rows, lo, hi = self._inequalities(q, v, terms, ct, contacts, G, N, f0, alpha)
        Hq = np.zeros((nx, nx))
        gq = np.zeros(nx)
        tasks = TaskCost(Hq, gq)
        if st.objective == "joint":
            tasks.diagonal(np.arange(6, nv), cmd.u, 1.0)
        else:
            self._tasks(tasks, q, v, cmd, contacts, self._t)
        tasks.add_diagonal(nv, nx, w.internal_forces)
        tasks.add_diagonal(0, nv, 1e-12)
        k = len(contacts.feet)
        kp, kd = self._gains_tiled(k)
        A = np.zeros((6 * k, nx))
        A[:, :nv] = ct.Jc
        b = -(kd * ct.vc + kp * ct.ec) - ct.drift
        lb, ub = np.full(nx, -np.inf), np.full(nx, np.inf)
        lb[6:nv], ub[6:nv] = joint_bounds(
            q[7:],
            v[6:],
            robot.lower,
            robot.upper,
            st.velocity_limits,
            st.limit_deceleration,
            st.period,
        )
        return Problem(Hq, gq, A, b, rows, lo, hi, lb, ub)

    def _gains_tiled(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """``self.gains.tiled(k)``, kept (the gains are frozen)."""
        key = (self.gains, k)
        hit = self._tiled.get(key)
        if hit is None:
            hit = self._tiled[key] = self.gains.tiled(k)
        return hit

    def _tasks(self, tasks: TaskCost, q, v, cmd, contacts, t: float) -> None:
        """The weighted tasks of the default objective (see the module docstring)."""
        robot, st, w = self.robot, self.settings, self.settings.weights
        feet = list(cmd.feet)
        ref = feet[0]  # the controller's reference foot: its task is the torso's motion
        fc = cmd.feet[ref]
        wt = np.array([w.torso_horizontal] * 2 + [w.torso_height] + [w.torso_orientation] * 3)
        tasks.block(robot.feet[ref].leg_v, fc.Ja, fc.u_x - fc.drift, wt)
        world = self.references  # a walk's: the CoM and the swing feet in the world
        for f in feet[1:]:
            if f not in contacts.feet:
                if world is None:
                    fc = cmd.feet[f]
                    tasks.block(robot.feet[f].leg_v, fc.Ja, fc.u_x - fc.drift, w.swing_foot)
                else:
                    J, target = self._world_foot(q, v, f, t)
                    tasks.full(J, target, w.swing_foot)
        if world is not None and w.com > 0:
            J, target = self._com(q, v, t)
            tasks.full(J, target, w.com)
        arms = self._arms
        if len(arms):
            tasks.diagonal(arms, cmd.u[arms - 6], w.arms)
        legs = self._legs
        post = st.posture_kp * (self.q_posture[legs - 6] - q[legs + 1]) - st.posture_kd * v[legs]
        tasks.diagonal(legs, post, w.posture)

    def _com(self, q, v, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The CoM task: rows (2, nv) and the horizontal acceleration they must give (eq. 11
        on the plan's CoM: feedforward plus PD)."""
        model, data = self.robot.model, self.robot.data
        g = self.controller.gains
        c_d, cd_d, cdd_d = self.references.com(t)
        J = pin.jacobianCenterOfMass(model, data, q)
        pin.centerOfMass(model, data, q, v, self._a0)
        c, cd, drift = data.com[0], data.vcom[0], data.acom[0]
        target = cdd_d + g.kd * (cd_d - cd) + g.kp * (c_d - c) - drift
        return J[:2], target[:2]

    def _world_foot(self, q, v, foot: str, t: float) -> tuple[np.ndarray, np.ndarray]:
        """A swinging foot's task in the world: rows (6, nv) of its contact frame (linear,
        angular, world axes) and the acceleration they must give (feedforward plus PD on
        the plan's pose, the sole flat)."""
        model, data = self.robot.model, self.robot.data
        g = self.controller.gains
        fid = self.robot.feet[foot].contact_frame
        p_d, pd_d, pdd_d, yaw, yawd, yawdd = self.references.world_foot(foot, t)
        J = pin.getFrameJacobian(model, data, fid, LWA)
        M = data.oMf[fid]
        vel = pin.getFrameVelocity(model, data, fid, LWA)
        acc = pin.getFrameClassicalAcceleration(model, data, fid, LWA)
        R_d = rotation_z(yaw)
        e_rot = pin.log3(M.rotation @ R_d.T)
        w_d, wd_d = np.array([0.0, 0.0, yawd]), np.array([0.0, 0.0, yawdd])
        lin = pdd_d + g.kd * (pd_d - vel.linear) + g.kp * (p_d - M.translation) - acc.linear
        ang = wd_d + g.kd * (w_d - vel.angular) - g.kp * e_rot - acc.angular
        target = np.empty(6)
        target[:3], target[3:] = lin, ang
        return J, target

    def _inequalities(self, q, v, terms, ct, contacts, G, N, f0, alpha):
        """C (m, nx), l, u: wrench cones, torque limits, reach bounds.

        The torque rows: ``tau_j = (H_j + dt D_j) a + h_j - Jc_j^T F`` within
        ``±torque_limits``; with ``emf`` (K_emf) the servo's torque-speed line
        (:mod:`stance.servo`'s docstring: ``tau = tau_s u - K_emf qdot - ...``, ``|u| <= L``),
        ``|tau_j + K_emf,j v_j'| <= L tau_s`` at ``v' = v + dt a``, ``dt = damping_step``:
        the velocity at which the damping feedforward charges the joint's friction (the
        engine's implicit step, :mod:`stance.control.inverse_dynamics`), so the row adds
        ``dt K_emf`` to the diagonal as the damping does and ``K_emf v`` to the constant."""
        robot, st = self.robot, self.settings
        nv, nz, n = robot.nv, N.shape[1], robot.nv - 6
        cones = [self._cone(f) for f in contacts.feet]
        m = sum(len(U) for U in cones) + n + len(self.geoms)
        C = np.empty((m, nv + nz))
        lo, hi = np.full(m, -np.inf), np.empty(m)
        data = robot.data
        r0 = 0
        for i, (f, U) in enumerate(zip(contacts.feet, cones, strict=True)):
            Mf = data.oMf[robot.feet[f].sole_frame]
            Mc = data.oMf[robot.feet[f].contact_frame]
            UT = U @ _to_sole(Mc.translation - Mf.translation, Mf.rotation)
            rows, block = slice(r0, r0 + len(U)), slice(6 * i, 6 * i + 6)
            C[rows, :nv] = UT @ G[block]
            C[rows, nv:] = UT @ N[block]
            bound = -UT @ f0[block]
            share = 1.0 if alpha is None else alpha[i]
            bound[0] -= st.min_normal_force * st.weight * share  # -f_z <= -f_min
            hi[rows] = bound
            r0 += len(U)
        Jj = ct.Jc[:, 6:].T  # (n, 6k)
        Hd = terms.H[6:] + 0.0  # + diag(dt D) on the joints' diagonal (as H[6:] + diag)
        Hd.reshape(-1)[6 :: nv + 1] += st.damping_step * terms.damping[6:]  # Hd[i, 6 + i]
        if st.emf is not None:  # + K_emf v' = K_emf (v + dt a): the servo's line
            Hd.reshape(-1)[6 :: nv + 1] += st.damping_step * st.emf
        rows = slice(r0, r0 + n)
        C[rows, :nv] = Hd - Jj @ G
        C[rows, nv:] = -Jj @ N
        c = terms.h[6:] - Jj @ f0
        if st.emf is not None:
            c += st.emf * v[6:]
        lo[rows] = -st.torque_limits - c
        hi[rows] = st.torque_limits - c
        r0 += n
        for geom in self.geoms.values():
            C[r0, :nv], hi[r0] = self._reach_row(geom)
            C[r0, nv:] = 0.0
            r0 += 1
        return C, lo, hi

    def _cone(self, foot: str) -> np.ndarray:
        """U (17, 6) of the foot's sole (:mod:`stance.contact_wrench`), the friction pyramid
        inscribed in the cone and the sole shrunk by the CoP margin; kept per settings."""
        st = self.settings
        if self._cones[0] is not st:
            self._cones = (st, {})
        U = self._cones[1].get(foot)
        if U is None:
            sole = self.robot.description.foot(foot).sole_size
            X, Y = (0.5 * (1 - st.cop_margin) * x for x in sole)
            U = self._cones[1][foot] = RectangularSole(
                X, Y, st.friction / np.sqrt(2.0)
            ).face_matrix()
        return U

    def _reach_row(self, geom: LegGeometry) -> tuple[np.ndarray, float]:
        """d_ddot = row a + offset for the leg's hip-to-ankle distance; the row and the bound
        it must stay below."""
        model, data = self.robot.model, self.robot.data
        hip, ankle = geom.hip_id, geom.ankle_id
        r = data.oMi[ankle].translation - data.oMi[hip].translation
        d = math.sqrt(float(r @ r))  # np.linalg.norm's operations
        u = r / d
        Jh = pin.getJointJacobian(model, data, hip, LWA)[:3]
        Ja = pin.getJointJacobian(model, data, ankle, LWA)[:3]
        dv = (
            pin.getVelocity(model, data, ankle, LWA).linear
            - pin.getVelocity(model, data, hip, LWA).linear
        )
        da = pin.getClassicalAcceleration(model, data, ankle, LWA).linear - (
            pin.getClassicalAcceleration(model, data, hip, LWA).linear
        )
        d_dot = float(u @ dv)
        offset = float(u @ da) + (float(dv @ dv) - d_dot**2) / d
        st = self.settings
        d_max = (1.0 - st.reach_margin) * geom.reach
        bound = reach_bound(d, d_dot, d_max, st.reach_deceleration, st.period)
        return u @ (Ja - Jh), bound - offset

    def _solve(self, p: Problem) -> str:
        """proxsuite's solve at QPSettings.rho, mu_eq (and the duality gap within eps); where
        that is not solved, the problem given again (init or update, as at that tick) and
        solved at proxsuite's defaults (RHO_DEFAULT, MU_EQ_DEFAULT, no gap test), whose
        status is the tick's: the small proximal parameters certify infeasibility on some
        feasible problems. (A second solve() alone does not start afresh: it reached
        max_iter where the defaults certify.)"""
        nx, neq, nin = len(p.g), len(p.b), len(p.l)
        qp, st = self._qp, self.settings
        new = qp is None or self._shape != (nx, neq, nin)
        if new:
            qp = self._qp = proxsuite.proxqp.dense.QP(nx, neq, nin, True)
            qp.settings.eps_abs = st.eps
            qp.settings.eps_rel = 0.0
            qp.settings.max_iter = st.max_iter
            qp.settings.verbose = False
            self._shape = (nx, neq, nin)
        args = (p.H, p.g, p.A, p.b, p.C, p.l, p.u, p.lb, p.ub)
        fast = (st.rho, st.mu_eq) != (RHO_DEFAULT, MU_EQ_DEFAULT)
        qp.settings.default_rho, qp.settings.default_mu_eq = st.rho, st.mu_eq
        qp.settings.check_duality_gap, qp.settings.eps_duality_gap_abs = fast, st.eps
        qp.settings.eps_duality_gap_rel = 0.0
        (qp.init if new else qp.update)(*args)
        qp.solve()
        self.iterations = qp.results.info.iter
        if qp.results.info.status != SOLVED and fast:
            self.resolves += 1
            qp.settings.default_rho, qp.settings.default_mu_eq = RHO_DEFAULT, MU_EQ_DEFAULT
            qp.settings.check_duality_gap = False
            (qp.init if new else qp.update)(*args)
            qp.solve()
            self.iterations += qp.results.info.iter
        res = qp.results
        ok = res.info.status == SOLVED and np.isfinite(res.x).all()
        p.x, p.y, p.z = np.array(res.x), np.array(res.y), np.array(res.z)
        p.status = "solved" if ok else str(res.info.status).split(".")[-1]
        return "solved" if ok else p.status


def _wrench_maps(Jb: np.ndarray, alpha: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """P (6k, 6) with ``Jb^T P = I`` (share-weighted minimum norm) and N (6k, 6k - 6) a basis
    of the internal forces (none where a foot's share is 0)."""
    if alpha is None:
        P = _pinv(Jb.T)
    else:
        Aw = np.repeat(alpha, 6)[:, None] * Jb
        P = Aw @ small_linalg.inv(Jb.T @ Aw)
    m = Jb.shape[0]
    if m == 6 or (alpha is not None and (alpha < 1e-6).any()):
        return P, np.zeros((m, 0))
    _, s, Vt = small_linalg.svd(Jb.T)
    return P, Vt[int(np.sum(s > s[0] * 1e-12)) :].T


def _pinv(a: np.ndarray) -> np.ndarray:
    """``np.linalg.pinv(a)`` of a real matrix (rcond 1e-15): the same operations, without
    its wrapper's overhead."""
    u, s, vt = small_linalg.svd(a, full_matrices=False)
    large = s > 1e-15 * np.max(s)
    s = np.divide(1, s, where=large, out=s)
    s[~large] = 0
    return np.matmul(vt.T, np.multiply(s[:, None], u.T))


def _to_sole(r: np.ndarray, R: np.ndarray) -> np.ndarray:
    """T (6, 6): a wrench (f, n) at a contact point, world axes -> about the sole's centre,
    in the sole's frame, ``r`` the contact point's position from the centre (world)."""
    S = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
    T = np.zeros((6, 6))
    T[:3, :3] = R.T
    T[3:, :3] = R.T @ S
    T[3:, 3:] = R.T
    return T


def _equalities_only(p: Problem) -> np.ndarray:
    """The QP's solution without its inequalities (the KKT system): the inverse-dynamics
    law's, the fallback of a failed solve."""
    nx, ne = len(p.g), len(p.b)
    K = np.zeros((nx + ne, nx + ne))
    K[:nx, :nx], K[:nx, nx:], K[nx:, :nx] = p.H, p.A.T, p.A
    sol = np.linalg.lstsq(K, np.concatenate([-p.g, p.b]), rcond=None)[0]
    return sol[:nx]


def _active_rows(p: Problem, tol: float = 1e-7) -> int:
    """How many inequalities (rows and box) sit on a bound at the solution (within
    ``np.isclose(value, bound, atol=tol * (1 + |C x|))`` for the rows, ``atol=tol`` for
    the box; infinite bounds never)."""
    x = p.x
    assert x is not None
    cx = p.C @ x
    atol = tol * (1.0 + np.abs(cx))
    n = int(np.count_nonzero(_close(cx, p.u, atol) | _close(cx, p.l, atol)))
    return n + int(np.count_nonzero(_close(x, p.ub, tol) | _close(x, p.lb, tol)))


def _close(x: np.ndarray, bound: np.ndarray, atol) -> np.ndarray:
    """``np.isclose(x, bound, atol=atol)`` (rtol 1e-5) for finite x, without its overhead:
    an infinite bound is never close (and x - bound is then infinite, never NaN)."""
    return (np.abs(x - bound) <= atol + 1e-5 * np.abs(bound)) & np.isfinite(bound)
