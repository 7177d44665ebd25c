"""An SRDF reference configuration (a ``group_state``), read by Pinocchio's own parser.

``pin.loadReferenceConfigurations`` skips a joint the model does not have without a word;
so the SRDF's ``group_state`` is read here first and a joint that is not in the URDF (or a
value count that does not fit the joint) is refused in one line naming it. The base's
entry (the free flyer, ``root_joint`` in Pinocchio's naming) is accepted and not used: the
base is placed by :func:`stance.model.posture.reference_posture` so that both soles rest
flat on the floor. Joints the state does not name stay at 0.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from stance.errors import DescriptionError


def _few(names: list[str], n: int = 4) -> str:
    return ", ".join(names[:n]) + (f", ... ({len(names)} joints)" if len(names) > n else "")


def reference_configuration(model: pin.Model, srdf: Path, name: str, source: str) -> np.ndarray:
    """Pinocchio q (nq,) of the SRDF's group_state ``name`` (see the module docstring)."""
    where = f"{source}: robot.srdf ({srdf.name})"
    from stance.model.urdf_fixes import read_xml  # the size cap, then the XML

    _, root = read_xml(srdf, f"robot.srdf ({srdf.name})", source)
    states = {s.get("name", ""): s for s in root.iter("group_state")}
    if name not in states:
        raise DescriptionError(
            f"{source}: robot.reference: {name!r} is not a group_state of {srdf.name}; valid: "
            f"{', '.join(sorted(states)) or 'none there'}, or 'auto'"
        )
    joints = [model.names[i] for i in range(2, model.njoints)]
    for j in states[name].iter("joint"):
        jn, values = j.get("name", ""), (j.get("value") or "").split()
        if jn == model.names[1]:
            continue  # the base: placed by stance
        if not model.existJointName(jn):
            raise DescriptionError(
                f"{where}: group_state {name!r} names joint {jn!r}, which the URDF does not "
                f"have; valid: {_few(joints)}"
            )
        nq = model.joints[model.getJointId(jn)].nq
        try:
            ok = len(values) == nq and all(np.isfinite([float(v) for v in values]))
        except ValueError:
            ok = False
        if not ok:
            raise DescriptionError(
                f"{where}: group_state {name!r}, joint {jn!r}: value {j.get('value')!r}; "
                f"valid: {nq} finite number(s)"
            )
    copy = pin.Model(model)
    pin.loadReferenceConfigurations(copy, str(srdf), False)
    q = np.array(copy.referenceConfigurations[name], dtype=float)
    q[:7] = [0, 0, 0, 0, 0, 0, 1]
    return q
