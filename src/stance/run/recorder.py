"""The log of a run as it happens: preallocated arrays (:mod:`stance.runlog`), one row a step.

Shared by every engine, so that their logs have the same keys and meanings. A row holds
the state at its time, what the engine found there (:class:`~stance.engines.base.StepOutput`),
the controller's command and the joint reference; the derived quantities (ZMP, CoM, the
support polygon's margin, torso pose, sole corners) are computed here from those, the same
way for every engine. Events are not decided here: :mod:`stance.run.events` reads them off
the finished log.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from stance.control.operational import KinematicCommand
from stance.engines.base import StepOutput
from stance.legs import leg_extension_placed
from stance.rotations import matrix_to_rpy
from stance.run.reference import Tick
from stance.run.setup import Setup, damping_step, servo_torque_line
from stance.runlog import RunLog, array_shapes
from stance.zmp import (
    convex_hull,
    momenta,
    polygon_edges,
    signed_margin,
    sole_corners_placed,
    sole_corners_world,
    zmp_from_contacts,
    zmp_from_momentum_rates,
)


def support_polygon_of(corners: dict[str, np.ndarray], feet: tuple[str, ...]) -> np.ndarray:
    """Convex hull (m, 2) of the soles of ``feet`` from world corners (4, 3) per foot."""
    return convex_hull(np.vstack([corners[f][:, :2] for f in feet]))


class Recorder:
    def __init__(self, setup: Setup, n_rows: int):
        robot, s = setup.robot, setup.scenario
        self.setup, self.robot, self.s, self.feet = setup, robot, s, setup.feet
        q0 = setup.q0
        self.corners0 = sole_corners_world(robot, q0)
        self.corners_ref = {f: c.copy() for f, c in self.corners0.items()}  # slip reference
        pin.framesForwardKinematics(robot.model, robot.data, q0)
        self.contact_points0 = np.array(
            [robot.data.oMf[robot.feet[f].contact_frame].translation for f in self.feet]
        )
        self.torso_start = q0[:3].copy()
        self.phases: list[dict[str, Any]] = []
        self.polygon = np.zeros((0, 2))
        self.edges = polygon_edges(self.polygon)
        self.sole_local = {f.name: f.sole_corners() for f in robot.description.feet}
        shapes = array_shapes(n_rows, robot.nq, robot.nv, robot.n_joints, len(self.feet))
        self.A = {key: np.zeros(shape) for key, shape in shapes.items()}
        self.goals_recorded = False  # servo_goal: the joint reference where never recorded
        self.A["ref_tick_sigma"][:] = np.nan
        self.A["ref_tick_extension"][:] = np.nan

    def start_phase(self, t: float, active: tuple[str, ...], q: np.ndarray) -> None:
        """A new phase of the schedule from t [s]: its support polygon is the soles of its
        feet where they are now (they stay there until the next phase)."""
        corners = sole_corners_world(self.robot, q)
        self.polygon = support_polygon_of(corners, active)
        self.edges = polygon_edges(self.polygon)
        self.phases.append(
            {"t_start": t, "contacts": list(active), "support_polygon": self.polygon.tolist()}
        )

    def touch_down(self, foot: str, q: np.ndarray) -> None:
        """The foot's slip is measured from where it lands."""
        self.corners_ref[foot] = sole_corners_world(self.robot, q)[foot]

    def record(
        self,
        k: int,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        tau: np.ndarray,
        out: StepOutput,
        command: KinematicCommand,
        joint_ref: np.ndarray,
        ref_sigma: np.ndarray,
        active: tuple[str, ...],
    ) -> None:
        """Row k: the state (q, v) at t [s], the torques applied (nv,), what the engine
        found, the controller's command, the joint reference (n,) and its sigma_min (k,)."""
        robot, s, A, feet = self.robot, self.s, self.A, self.feet
        A["t"][k], A["q"][k], A["v"][k], A["tau"][k] = t, q, v, tau
        A["q_paper"][k] = robot.q_to_paper(q)
        A["wrenches"][k] = out.wrenches
        pin.framesForwardKinematics(robot.model, robot.data, q)
        pts = np.array([robot.data.oMf[robot.feet[f].contact_frame].translation for f in feet])
        zmp = zmp_from_contacts(pts, out.wrenches, s.floor_z)
        A["zmp"][k] = zmp
        A["com"][k] = pin.centerOfMass(robot.model, robot.data, q, False)  # its kinematics:
        # the joint placements at q, which the legs' extensions and the soles read below
        A["zmp_margin"][k] = signed_margin(zmp, self.polygon, self.edges)
        A["torso_pos"][k] = q[:3]
        A["torso_rpy"][k] = matrix_to_rpy(pin.Quaternion(q[3:7]).toRotationMatrix())
        A["torso_ref"][k] = self.torso_start + self.setup.plan.torso_displacement(
            t, self.torso_start
        )
        A["contact_err"][k], A["contact_vel"][k] = out.ec, out.vc
        for i, f in enumerate(feet):
            fc = command.feet[f]
            A["foot_err"][k, i] = fc.error
            A["sigma_min"][k, i] = fc.sigma_min
            A["damping"][k, i] = fc.damping
            A["leg_extension"][k, i] = leg_extension_placed(robot, self.setup.geoms[f])
            A["contact_active"][k, i] = f in active
        corners = sole_corners_placed(robot, self.sole_local)
        for i, f in enumerate(feet):
            A["sole_height"][k, i] = corners[f][:, 2] - s.floor_z
            d = corners[f][:, :2] - self.corners_ref[f][:, :2]
            A["sole_slip"][k, i] = np.linalg.norm(d, axis=1).max()
        A["phase"][k] = len(self.phases) - 1
        A["limit_active"][k] = out.limit_active
        A["joint_ref"][k] = joint_ref
        A["ref_sigma_min"][k] = ref_sigma

    def record_law(self, k: int, diagnostics: dict[str, float]) -> None:
        """The law's status at its last tick (held between ticks)."""
        self.A["law_status"][k] = diagnostics.get("qp_status", 0.0)
        self.A["law_active"][k] = diagnostics.get("qp_active", 0.0)

    def record_tick(self, k: int, tick: Tick) -> None:
        """A tick of the joint reference at row k."""
        self.A["ref_tick_sigma"][k] = tick.sigma
        self.A["ref_tick_extension"][k] = tick.extension
        self.A["ref_at_limit"][k] = tick.at_limit

    def record_servo(self, k: int, saturated: np.ndarray, goals: np.ndarray) -> None:
        """The servos' saturation (n,) and the goals sent to them (n,) [rad] at row k."""
        self.A["servo_saturated"][k] = saturated
        self.A["servo_goal"][k] = goals
        self.goals_recorded = True

    def record_impulse(self, k: int, impulse: np.ndarray) -> None:
        self.A["impulse"][k] = impulse

    def finish(self, m: int) -> None:
        """What every engine's log gets from its states alone, for rows 0..m-1: contact
        points and sole corners, and the ZMP from the momentum's rate (independent of the
        wrenches the engine reported: the motion's own account of the floor's push)."""
        robot, A, feet = self.robot, self.A, self.feet
        if not self.goals_recorded:  # a loop that sends the reference itself (compiled)
            A["servo_goal"][:m] = A["joint_ref"][:m]
        if m == 0:
            return
        model = robot.model
        frames = {f: model.frames[robot.feet[f].contact_frame] for f in feet}
        joints = {robot.feet[f].joint for f in feet} | {fr.parentJoint for fr in frames.values()}
        # one forward kinematics per row: the momentum, the CoM and the feet's placements
        h, c, placed = momenta(robot, A["q"][:m], A["v"][:m], tuple(sorted(joints)))
        for i, f in enumerate(feet):
            R, p = placed[robot.feet[f].joint]  # sole_corners_world, every row at once
            corners = robot.description.foot(f).sole_corners()  # (4, 3) in the joint frame
            A["sole_corners"][:m, i] = np.einsum("nij,kj->nki", R, corners) + p[:, None, :]
            R, p = placed[frames[f].parentJoint]  # the contact frame's oMf translation
            offset = np.asarray(frames[f].placement.translation)
            A["contact_points"][:m, i] = np.einsum("nij,j->ni", R, offset) + p
        A["zmp_centroidal"][:m] = (
            zmp_from_momentum_rates(h, c, robot, self.s.dt, self.s.floor_z) if m >= 2 else np.nan
        )

    def _torque_line(self) -> dict[str, Any]:
        """The servos' torque-speed line the logged torques face where the model lacks the
        back-EMF (:func:`stance.run.setup.servo_torque_line`), as ``meta["torque_line"]``:
        ``max_torque`` L tau_s and ``emf`` K_emf (n,), and ``velocity_step`` [s] the
        damping feedforward's step (:func:`stance.run.setup.damping_step`), at whose end
        velocity the QP bounds the line; none where there is no line."""
        line = servo_torque_line(self.setup)
        if line is None:
            return {}
        max_torque, emf = line
        step = damping_step(self.s)
        return {
            "torque_line": {
                "max_torque": max_torque.tolist(),
                "emf": emf.tolist(),
                "velocity_step": step,
            }
        }

    def log(self, m: int, extra_meta: dict[str, Any] | None = None) -> RunLog:
        """The first m rows as a RunLog, with the run's metadata."""
        robot, s, setup = self.robot, self.s, self.setup
        desc = robot.description
        meta = {
            "robot": desc.name,
            "robot_file": str(desc.source),
            "scenario": s.name,
            "motion": setup.plan.kind,
            "law": s.law,
            "engine": s.engine,
            "actuation": s.actuation,
            "feet": list(self.feet),
            "joint_names": robot.joint_names,
            "floor_z": s.floor_z,
            "phases": self.phases,
            "support_polygon": self.phases[0]["support_polygon"] if self.phases else [],
            "soles": {f: c.tolist() for f, c in self.corners0.items()},
            "sole_size": {f: list(desc.foot(f).sole_size) for f in self.feet},
            "contact_points0": self.contact_points0.tolist(),
            "dt": s.dt,
            "control_dt": s.control_dt,
            "total_mass": robot.total_mass,
            "leg_reach": {f: g.reach for f, g in setup.geoms.items()},
            "friction": s.mj_friction,
            "reference_foot": s.reference_foot,
            "dls_threshold": s.dls_threshold,
            "lower": robot.lower.tolist(),
            "upper": robot.upper.tolist(),
            "torque_limits": setup.torque_limits.tolist(),
        }
        meta |= self._torque_line() | (extra_meta or {})
        return RunLog({key: val[:m] for key, val in self.A.items()}, meta)
