"""What drives the joints: the torque law (held at the controller rate), or AX-12A servos
tracking the joint reference (:mod:`stance.servo`, evaluated every step).

In servo actuation the law's controller still runs at the controller rate, for the log's
diagnostics only (foot errors, sigma_min); no torque of the law is applied.
"""

from __future__ import annotations

import numpy as np

from stance import dynamics as dyn
from stance import servo
from stance.control.law import Law, LawOutput
from stance.model.build import RobotModel


class Actuation:
    def __init__(
        self,
        robot: RobotModel,
        law: Law,
        q0: np.ndarray,
        dt: float,
        joint_damping: np.ndarray,
        servos: bool,
        coulomb: bool = True,
    ):
        """``robot``: the model that is simulated (in servo actuation, :func:`servo.servo_robot`
        of the robot file); ``dt`` [s] the simulation step; ``joint_damping``: the robot
        file's own D [N m s/rad] (n,); ``coulomb``: apply the gearbox friction here (False
        where the engine does it)."""
        self.robot, self.law, self.dt = robot, law, dt
        self.servo = servos
        self.out: LawOutput | None = None
        self.coulomb = coulomb
        if self.servo:
            self.params = servo.params_of(robot.description)
            self.bank = servo.ServoBank(self.params, q0[7:])
            self.kemf = servo.emf_damping(self.params, joint_damping)  # (n,)
            terms = dyn.dynamics_terms(robot, q0, np.zeros(robot.nv))
            self.inertia = np.diag(terms.H)[6:].copy()  # [kg m^2] for the friction cap

    def control(self, t: float, q: np.ndarray, v: np.ndarray, contacts: dyn.ContactSet):
        """Evaluate the law at a controller tick; returns its LawOutput."""
        if self.servo:
            cmd = self.law.controller.command(t, q, v, contacts.feet)
            self.out = LawOutput(np.zeros(self.robot.nv), cmd)
        else:
            self.out = self.law(t, q, v, contacts)
        return self.out

    def torques(
        self, q: np.ndarray, v: np.ndarray, goal: np.ndarray, speed: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(tau to apply (nv,), tau to log (nv,) [N m], saturated servos (n,) bool); ``goal``
        (n,) [rad] and ``speed`` (n,) [rad/s] the servos' goals and Moving Speed."""
        assert self.out is not None
        n = self.robot.n_joints
        if not self.servo:
            return self.out.tau, self.out.tau, np.zeros(n, dtype=bool)
        drive = self.bank.drive(goal, q[7:], self.dt, speed)
        tau = np.zeros(self.robot.nv)
        tau[6:] = drive
        if self.coulomb:
            tau[6:] += servo.coulomb_friction(v[6:], self.params.friction, self.inertia, self.dt)
        logged = tau.copy()
        logged[6:] -= self.kemf * v[6:]
        saturated = np.abs(drive) >= self.params.max_torque * (1 - 1e-12)
        return tau, logged, saturated
