"""The pitfalls of real URDFs: each gets a stated fix (one note, logged) or a one-line error
naming the joint or link and what would be valid (issue 14).

Before Pinocchio parses the file (:func:`prepare_urdf`, on the XML):

* a ``continuous`` joint (Pinocchio would make it an unbounded revolute, two coordinates)
  becomes a ``revolute`` joint limited to [-pi, pi] (note);
* a ``mimic`` joint stays an independent joint (note): stance parses with Pinocchio's
  ``mimic=False``, so the law drives it like any joint outside the legs;
* a joint without an effort or velocity limit (absent, or 0) gets the robot file's
  ``[defaults]`` (note), or is refused naming the joint;
* ``floating`` and ``planar`` joints are refused (stance's root is the free flyer), and so
  are limits with ``lower >= upper``.

After it (:func:`fix_inertias`, on the model; Pinocchio has merged every fixed link into
its moving parent, so a massless sensor frame costs nothing):

* a moving body without mass (nothing merged into it) whose subtree carries mass gets
  :data:`MASSLESS_FRACTION` of the robot's mass (note); one whose whole subtree is
  massless is refused (the joint would move nothing: a singular mass matrix);
* principal moments below those of a solid sphere of radius :data:`MIN_RADIUS` and the
  body's mass are raised to them (note): MuJoCo refuses a moving body with a zero moment;
* principal moments that violate the triangle inequality (MuJoCo refuses them) are moved
  to the nearest that satisfy it (the Euclidean projection onto ``A + B = C``), in both
  engines alike (note); a negative moment is refused.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from stance.errors import DescriptionError
from stance.model.fields import LENGTH
from stance.model.urdf_file import check_name

MOVING = ("revolute", "prismatic", "continuous")
MASSLESS_FRACTION = 1e-6  # [-] of the total mass, for a massless intermediate body
MIN_RADIUS = 1e-3  # [m] the smallest moments are a solid sphere's of this radius
TRIANGLE_MARGIN = 1e-9  # [-] the projection lands this far (relative) inside the cone
MAX_XML_BYTES = 64 << 20  # [bytes] a URDF or SRDF
MAX_MOVING_JOINTS = 256  # the per-tick matrices are dense in the joints
MAX_LINK_MASS = 1e4  # [kg] a link heavier than a truck is an error, not a robot
MAX_MOMENT = 1e4  # [kg m^2] an inertia entry, likewise


@dataclass
class Prepared:
    """The URDF as Pinocchio will parse it."""

    text: str
    changed: bool
    root_link: str
    child_link: dict[str, str]  # joint -> the link it moves
    notes: list[str] = field(default_factory=list)
    file_order: list[str] = field(default_factory=list)  # moving joints, file order


def _float(el: ET.Element, key: str) -> float | None:
    v = el.get(key)
    if v is None:
        return None
    try:
        return float(v)
    except ValueError:
        return None


def read_xml(path: Path, what: str, source: str) -> tuple[str, ET.Element]:
    """A URDF's or SRDF's text and XML, its size checked before it is read (a sparse 2 GB
    file exhausted memory, issue 23)."""
    try:
        size = path.stat().st_size
        if size > MAX_XML_BYTES:
            raise DescriptionError(
                f"{source}: {what}: {path} is {size / 2**20:.0f} MiB; valid: at most "
                f"{MAX_XML_BYTES >> 20} MiB (the largest public humanoids' are under 1 MiB)"
            )
        text = path.read_text(encoding="utf-8")
        return text, ET.fromstring(text)
    except (OSError, UnicodeDecodeError, ET.ParseError) as exc:
        raise DescriptionError(f"{source}: {what}: {path} is not readable XML ({exc})") from None


def _numbers(
    el: ET.Element, key: str, n: int, where: str, what: str, bound: float = math.inf
) -> list[float] | None:
    raw = el.get(key)
    if raw is None:
        return None
    try:
        values = [float(x) for x in raw.split()]
    except ValueError:
        values = []
    if len(values) != n or not all(math.isfinite(v) and abs(v) <= bound for v in values):
        within = f", each within +-{bound:g} m" if math.isfinite(bound) else ""
        raise DescriptionError(
            f"{where}: {what} {key}={raw[:60]!r}; valid: {n} finite number"
            f"{'s' if n > 1 else ''}{within}"
        )
    return values


def check_numbers(root: ET.Element, where: str) -> None:
    """Every number Pinocchio and MuJoCo would take from the URDF is finite, and the masses,
    moments and axes are physical: a NaN mass was reported as an 8 kg robot, a 1e300 or a
    negative mass was "fixed" with a note, a zero axis moved nothing (issue 23); an origin
    is within :data:`~stance.model.fields.LENGTH` (a centre of mass at 1e300 m was a
    LinAlgError traceback, issue 23's fuzz tests)."""
    moving = 0
    for link in root.findall("link"):
        name = link.get("name", "")
        inertial = link.find("inertial")
        if inertial is None:
            continue
        origin = inertial.find("origin")
        if origin is not None:
            _numbers(origin, "xyz", 3, where, f"link {name!r}: inertial origin", LENGTH)
            _numbers(origin, "rpy", 3, where, f"link {name!r}: inertial origin")
        mass = inertial.find("mass")
        m = _numbers(mass, "value", 1, where, f"link {name!r}: mass") if mass is not None else None
        if m is not None and not 0.0 <= m[0] <= MAX_LINK_MASS:
            raise DescriptionError(
                f"{where}: link {name!r}: mass {m[0]:g} kg; valid: 0 .. {MAX_LINK_MASS:g} kg"
            )
        inertia = inertial.find("inertia")
        for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
            v = (
                _numbers(inertia, key, 1, where, f"link {name!r}: inertia")
                if inertia is not None
                else None
            )
            if v is not None and abs(v[0]) > MAX_MOMENT:
                raise DescriptionError(
                    f"{where}: link {name!r}: inertia {key}={v[0]:g} kg m^2; valid: at most "
                    f"{MAX_MOMENT:g} in magnitude"
                )
    for j in root.findall("joint"):
        name, kind = j.get("name", ""), j.get("type", "")
        origin = j.find("origin")
        if origin is not None:
            _numbers(origin, "xyz", 3, where, f"joint {name!r}: origin", LENGTH)
            _numbers(origin, "rpy", 3, where, f"joint {name!r}: origin")
        if kind not in MOVING:
            continue
        moving += 1
        axis_el = j.find("axis")
        axis = (
            _numbers(axis_el, "xyz", 3, where, f"joint {name!r}: axis")
            if axis_el is not None
            else None
        )
        if axis is not None and math.hypot(*axis) < 1e-9:
            raise DescriptionError(
                f"{where}: joint {name!r}: axis {' '.join(f'{a:g}' for a in axis)!r} has no "
                "direction; "
                "valid: a non-zero vector (e.g. '0 0 1')"
            )
        limit = j.find("limit")
        if limit is not None:
            for key in ("lower", "upper", "effort", "velocity"):
                _numbers(limit, key, 1, where, f"joint {name!r}: limit")
    if moving > MAX_MOVING_JOINTS:
        raise DescriptionError(
            f"{where}: {moving} moving joints; valid: at most {MAX_MOVING_JOINTS} (the largest "
            "public humanoids have under 60)"
        )


def prepare_urdf(path: Path, effort: float | None, velocity: float | None, source: str) -> Prepared:
    """Read the URDF's XML and fix or refuse its joints (see the module docstring)."""
    text, root = read_xml(path, "robot.urdf", source)
    where = f"{source}: robot.urdf ({path.name})"
    if root.tag != "robot":
        raise DescriptionError(f"{where}: root element <{root.tag}>; valid: <robot>")
    check_numbers(root, where)
    joints = root.findall("joint")
    links = [link.get("name", "") for link in root.findall("link")]
    child = {j.get("name", ""): j.find("child") for j in joints}
    child_link = {n: (c.get("link", "") if c is not None else "") for n, c in child.items()}
    roots = sorted(set(links) - set(child_link.values()))
    if len(roots) != 1:
        raise DescriptionError(
            f"{where}: {len(roots)} root links ({', '.join(roots[:4])}); valid: one tree"
        )
    out = Prepared(text, False, roots[0], child_link)
    for j in joints:
        name, kind = j.get("name", ""), j.get("type", "")
        if kind == "fixed":
            continue
        if kind not in MOVING:
            raise DescriptionError(
                f"{where}: joint {name!r} is {kind!r}; valid: revolute, continuous, prismatic "
                "or fixed (the base's free flyer is stance's)"
            )
        check_name(source, "joint", name)
        out.file_order.append(name)
        mimic = j.find("mimic")
        if mimic is not None:
            out.notes.append(
                f"joint {name!r} mimics {mimic.get('joint')!r} in the URDF: modelled as an "
                "independent joint (held by the law like the arms)"
            )
        limit = j.find("limit")
        if kind == "continuous":
            j.set("type", "revolute")
            if limit is None:
                limit = ET.SubElement(j, "limit")
            limit.set("lower", repr(-math.pi))
            limit.set("upper", repr(math.pi))
            out.changed = True
            out.notes.append(f"joint {name!r} is continuous: modelled as revolute in [-pi, pi]")
        if limit is None:
            raise DescriptionError(
                f"{where}: joint {name!r} has no <limit>; valid: <limit lower upper effort "
                "velocity> (urdfdom needs it)"
            )
        lo, hi = _float(limit, "lower") or 0.0, _float(limit, "upper") or 0.0
        if not lo < hi:
            raise DescriptionError(
                f"{where}: joint {name!r}: limits [{lo:g}, {hi:g}]; valid: lower < upper"
            )
        for key, default, unit in (("effort", effort, "N m"), ("velocity", velocity, "rad/s")):
            v = _float(limit, key)
            if v is not None and math.isfinite(v) and v > 0:
                continue
            if default is None:
                raise DescriptionError(
                    f"{where}: joint {name!r} has no {key} limit (got {limit.get(key)!r}); "
                    f"valid: <limit {key}=...> > 0, or [defaults] {key} in the robot file"
                )
            limit.set(key, repr(default))
            out.changed = True
            out.notes.append(f"joint {name!r}: no {key} limit in the URDF, {default:g} {unit}")
    if out.changed:
        out.text = ET.tostring(root, encoding="unicode")
    return out


def _principal(inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    eig, R = np.linalg.eigh(0.5 * (inertia + inertia.T))
    return eig, R


def fix_inertias(model: pin.Model, link_of: dict[int, str], source: str) -> list[str]:
    """Make every moving body's inertia one MuJoCo accepts, or refuse (module docstring).
    ``link_of``: joint id -> the URDF link it moves (for messages). Changes ``model``."""
    notes: list[str] = []
    total = sum(model.inertias[i].mass for i in range(1, model.njoints))
    subtree_mass = [0.0] * model.njoints
    for i in range(model.njoints - 1, 0, -1):  # children come after their parents
        subtree_mass[i] += model.inertias[i].mass
        if model.parents[i] > 0:
            subtree_mass[model.parents[i]] += subtree_mass[i]
    for i in range(1, model.njoints):
        I = model.inertias[i]
        link, joint = link_of.get(i, model.names[i]), model.names[i]
        m, c, Ic = float(I.mass), I.lever.copy(), np.array(I.inertia)
        if m <= 0:
            if subtree_mass[i] - m <= 0:
                raise DescriptionError(
                    f"{source}: link {link!r} (joint {joint!r}) has no mass and nothing below "
                    "it has any: the joint moves nothing; valid: an <inertial> with mass > 0, "
                    "or a fixed joint"
                )
            m = MASSLESS_FRACTION * total
            c, Ic = np.zeros(3), 0.4 * m * MIN_RADIUS**2 * np.eye(3)
            notes.append(
                f"link {link!r} has no mass: given {m:.3g} kg (a {MIN_RADIUS * 1e3:g} mm solid "
                f"sphere) at joint {joint!r}"
            )
        eig, R = _principal(Ic)
        if eig[0] < -1e-9 * max(1e-12, abs(eig[-1])):
            raise DescriptionError(
                f"{source}: link {link!r}: inertia has a negative principal moment "
                f"({eig[0]:.3g} kg m^2); valid: a positive-definite inertia"
            )
        floor = 0.4 * m * MIN_RADIUS**2
        low = eig < floor * (1 - 1e-9)
        fixed = np.where(low, floor, eig)
        if np.any(low):
            notes.append(
                f"link {link!r}: principal moments {_fmt(eig)} raised to at least {floor:.3g} "
                "kg m^2 (MuJoCo needs positive ones)"
            )
        a, b, cc = fixed  # ascending
        if a + b < cc * (1 - 1e-12):
            delta = (cc - a - b) / 3 + TRIANGLE_MARGIN * cc
            new = np.array([a + delta, b + delta, cc - delta])
            notes.append(
                f"link {link!r}: principal moments {_fmt(fixed)} violate the triangle "
                f"inequality (MuJoCo refuses them): projected to {_fmt(new)} kg m^2"
            )
            fixed = new
        if m != I.mass or np.any(fixed != eig):
            model.inertias[i] = pin.Inertia(m, c, R @ np.diag(fixed) @ R.T)
    return notes


def _fmt(x: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:.3g}" for v in x) + "]"
