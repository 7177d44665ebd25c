"""Model perturbations for robustness studies: a copy of a RobotModel whose body differs.

A perturbation scales one quantity of the Pinocchio model after it is built, so it applies
to any robot source (a GRyMA robot file, a URDF) alike:

* ``mass_scale`` of a joint: the spatial inertia of the body that joint moves (its mass and
  its rotational inertia about its own centre of mass, both times ``scale``; the centre of
  mass stays where it is). The free-flyer joint (``root``) names the base;
* ``damping_scale`` of a 1-DoF joint: its viscous friction ``D`` [N m s/rad] (what the
  engines integrate implicitly: :attr:`RobotModel.damping`, and ``model.damping``);
* ``armature_scale`` of a 1-DoF joint: its rotor inertia [kg m^2] (``model.armature``,
  which Pinocchio's CRBA adds to H).

The friction coefficient of the floor is a scenario value (``[mujoco] friction``), not the
model's; :mod:`stance.sweep.runner` scales it for the simulated world only.

The copy records its scales (``RobotModel.perturbations``): the MuJoCo engine, which builds
its model from the robot file, applies the same ones to its bodies and joints
(:func:`stance.engines.mujoco.build_scene`).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping

import numpy as np
import pinocchio as pin

from stance.errors import ScenarioError
from stance.model.build import RobotModel

QUANTITIES = ("mass_scale", "damping_scale", "armature_scale")
SCALE_RANGE = (0.0, 100.0)  # a scale in [0, 100] (0: a massless body, no friction)


def joint_names(robot: RobotModel) -> list[str]:
    """The joints a perturbation may name: every Pinocchio joint but the universe."""
    return list(robot.model.names)[1:]


def check_perturbation(robot: RobotModel, joint: str, quantity: str, scale: float) -> None:
    """ScenarioError (one line: the key, what is valid) unless ``robot`` can take it."""
    key = f"robot.{joint}.{quantity}"
    names = joint_names(robot)
    if quantity not in QUANTITIES:
        raise ScenarioError(f"{key}: unknown quantity; valid: {', '.join(QUANTITIES)}")
    if joint not in names:
        raise ScenarioError(
            f"{key}: robot {robot.description.name!r} has no joint {joint!r}; valid: "
            + ", ".join(names)
        )
    lo, hi = SCALE_RANGE
    if not (isinstance(scale, int | float) and not isinstance(scale, bool)) or not (
        lo <= scale <= hi
    ):
        raise ScenarioError(f"{key}: got {scale!r}; valid: a number in [{lo:g}, {hi:g}]")
    jid = robot.model.getJointId(joint)
    if quantity != "mass_scale" and robot.model.joints[jid].nv != 1:
        raise ScenarioError(
            f"{key}: {joint!r} is not a 1-DoF joint (it has no {quantity.split('_')[0]}); "
            "valid: one of the robot's 1-DoF joints, or mass_scale"
        )


def perturbed(robot: RobotModel, scales: Mapping[tuple[str, str], float]) -> RobotModel:
    """A copy of ``robot`` with ``scales[(joint, quantity)]`` applied (see the module doc);
    ``robot`` itself is untouched. An empty mapping returns ``robot``."""
    if not scales:
        return robot
    for (joint, quantity), scale in scales.items():
        check_perturbation(robot, joint, quantity, scale)
    out = copy.copy(robot)  # the kinematic tables (feet, names, limits) are shared, unchanged
    out.model = pin.Model(robot.model)
    out.damping = np.array(robot.damping, dtype=float)
    out.armature = np.array(robot.armature, dtype=float)
    model = out.model
    for (joint, quantity), scale in scales.items():
        jid = model.getJointId(joint)
        if quantity == "mass_scale":
            inertia = model.inertias[jid]
            model.inertias[jid] = pin.Inertia(
                inertia.mass * scale, np.array(inertia.lever), np.array(inertia.inertia) * scale
            )
            continue
        iv = model.joints[jid].idx_v
        if quantity == "damping_scale":
            out.damping[iv - 6] *= scale
            model.damping[iv] *= scale
        else:
            out.armature[iv - 6] *= scale
            model.armature[iv] *= scale
    out.data = model.createData()
    out.perturbations = {**robot.perturbations, **dict(scales)}
    return out
