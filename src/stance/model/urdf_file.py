"""The robot file of a URDF robot: a few lines of TOML next to (or pointing into) a URDF.

```toml
[robot]
name = "talos"                     # optional: the URDF's robot name
urdf = "pkg://example-robot-data/robots/talos_data/robots/talos_reduced.urdf"
srdf = "pkg://example-robot-data/robots/talos_data/srdf/talos.srdf"   # optional
reference = "half_sitting"         # an SRDF reference configuration, or "auto"
friction = 0.8                     # optional: sole on floor (default: the scenario's)
crouch = 0.1                       # optional: the "auto" posture's knee bend

[defaults]                         # optional: for joints whose URDF lacks them
effort = 100.0                     # [N m] a joint without an effort limit gets this
velocity = 5.0                     # [rad/s]
armature = 0.0                     # [kg m^2] added to every joint (URDF has none)

[[foot]]
name = "left"
frame = "left_sole_link"           # a URDF link or joint frame at the sole, z up
sole = [-0.105, 0.105, -0.065, 0.065]  # x_min, x_max, y_min, y_max in that frame [m]
sole_z = 0.0                       # optional: the sole plane's height in that frame
contact_frame = "left_sole_link"   # optional: the contact frame (default: sole centre)
sole_thickness = 0.0               # optional: the MuJoCo sole box's thickness [m]
```

Paths (``urdf``, ``srdf``) are relative to the robot file, absolute, or
``pkg://DISTRIBUTION/PATH``: the file ``PATH`` inside an installed Python distribution
(``pip install DISTRIBUTION``), found in the distribution's file list by its trailing path
(example-robot-data installs its robots under ``cmeel.prefix/share/example-robot-data/``),
so one robot file works wherever the package is installed. ``[servo_bus]``,
``[servos]`` and ``[servo_safety]`` are those of a GRyMA robot file (``robots/bioloid.toml``), for servo
actuation and the hardware.
"""

from __future__ import annotations

import importlib.metadata as md
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stance.errors import DescriptionError
from stance.model.fields import DEFAULT_CROUCH, NAME_PATTERN, NAME_RULE, TableReader, short

PKG = "pkg://"
TOP_KEYS = {"robot", "defaults", "foot", "servo_bus", "servos", "servo_safety"}
ROBOT_KEYS = {"name", "urdf", "srdf", "reference", "friction", "crouch"}
FOOT_KEYS = {"name", "frame", "sole", "sole_z", "contact_frame", "sole_thickness"}
AUTO = "auto"


@dataclass(frozen=True)
class FootSpec:
    """A ``[[foot]]`` table: the sole rectangle in a frame of the URDF."""

    name: str
    frame: str
    sole: tuple[float, float, float, float]  # x_min, x_max, y_min, y_max [m]
    sole_z: float  # [m] the sole plane in that frame
    contact_frame: str | None  # None: the sole's centre
    sole_thickness: float  # [m]


@dataclass(frozen=True)
class RobotFile:
    """What a URDF robot file says (paths resolved)."""

    source: str
    name: str | None
    urdf: Path
    srdf: Path | None
    reference: str
    friction: float | None
    crouch: float
    effort: float | None  # [defaults]
    velocity: float | None
    armature: float
    feet: tuple[FootSpec, ...]
    top: TableReader  # for [servo_bus] / [servos], read once the joints are known


def resolve(ref: str, base: Path, where: str, source: str) -> Path:
    """The file a robot file names: relative to the robot file's folder, absolute, or
    ``pkg://DISTRIBUTION/PATH`` (see the module docstring). It must be a regular file."""
    if ref.startswith(PKG):
        dist_name, _, rel = ref[len(PKG) :].partition("/")
        if not dist_name or not rel:
            raise DescriptionError(
                f"{source}: {where}: got {ref!r}; valid: pkg://DISTRIBUTION/PATH/TO/FILE"
            )
        try:
            dist = md.distribution(dist_name)
        except md.PackageNotFoundError:
            raise DescriptionError(
                f"{source}: {where}: Python package {dist_name!r} is not installed (pip "
                f"install {dist_name}); valid: an installed distribution, or a file path"
            ) from None
        hits = [f for f in dist.files or () if str(f) == rel or str(f).endswith("/" + rel)]
        if len(hits) != 1:
            what = "no file" if not hits else f"{len(hits)} files"
            raise DescriptionError(
                f"{source}: {where}: {what} of {dist_name} ends with {rel!r}; valid: the "
                "trailing path of exactly one installed file"
            )
        path = Path(str(dist.locate_file(hits[0])))
    else:
        path = Path(ref) if Path(ref).is_absolute() else base / ref
    if not path.is_file():
        raise DescriptionError(
            f"{source}: {where}: {path} is not a file; valid: a path relative to the robot "
            "file, an absolute one, or pkg://DISTRIBUTION/PATH"
        )
    return path


def _foot(raw: Any, i: int, source: str) -> FootSpec:
    label = raw.get("name") if isinstance(raw, dict) else None
    shown = isinstance(label, str) and NAME_PATTERN.fullmatch(label)
    r = TableReader(raw, f"foot[{i}]" + (f" ({label})" if shown else ""), source)
    r.check_keys(FOOT_KEYS)
    sole = r.vector("sole", 4, range_="length")
    if not (sole[0] < sole[1] and sole[2] < sole[3]):
        r.fail(r.key("sole"), f"got {list(sole)}; valid: [x_min, x_max, y_min, y_max], min < max")
    r.within("sole", max(sole[1] - sole[0], sole[3] - sole[2]), "sole_size")
    frame = r.string("frame")
    contact = r.string("contact_frame") if r.has("contact_frame") else None
    return FootSpec(
        name=r.name("name"),
        frame=frame,
        sole=sole,  # type: ignore[arg-type]
        sole_z=r.number("sole_z", 0.0, range_="length"),
        contact_frame=contact,
        sole_thickness=r.number("sole_thickness", 0.0, range_="sole_thickness"),
    )


def read_robot_file(data: dict[str, Any], path: Path) -> RobotFile:
    """Check the tables of a URDF robot file (one-line errors naming the field)."""
    source = str(path)
    top = TableReader(data, "", source)
    top.check_keys(TOP_KEYS)
    robot = TableReader(top.get("robot"), "robot", source)
    robot.check_keys(ROBOT_KEYS)
    name = robot.name("name") if robot.has("name") else None
    urdf = resolve(robot.string("urdf"), path.parent, "robot.urdf", source)
    srdf = None
    if robot.has("srdf"):
        srdf = resolve(robot.string("srdf"), path.parent, "robot.srdf", source)
    reference = robot.string("reference", AUTO)
    if reference != AUTO and srdf is None:
        robot.fail(
            "robot.reference",
            f"got {short(reference)} but no robot.srdf; valid: 'auto' or "
            "the name of a group_state of the SRDF",
        )
    friction = robot.number("friction", range_="sole_friction") if robot.has("friction") else None
    crouch = robot.number("crouch", DEFAULT_CROUCH, range_="crouch")
    defaults = TableReader(top.get("defaults", {}), "defaults", source)
    defaults.check_keys({"effort", "velocity", "armature"})
    effort = defaults.number("effort", range_="effort") if defaults.has("effort") else None
    velocity = defaults.number("velocity", range_="velocity") if defaults.has("velocity") else None
    armature = defaults.number("armature", 0.0, range_="armature")
    feet = tuple(_foot(raw, i, source) for i, raw in enumerate(top.tables("foot")))
    names = [f.name for f in feet]
    if len(set(names)) != len(names):
        top.fail("foot", f"foot names {names} repeat; valid: a unique name per foot")
    frames = [f.frame for f in feet]
    for k, f in enumerate(feet):
        if f.frame in frames[:k]:  # issue 23: both feet on one frame diverged at 0.064 s
            other = feet[frames.index(f.frame)].name
            top.fail(
                "foot",
                f"feet {other!r} and {f.name!r} are both on frame {f.frame!r}; valid: a frame "
                "of its own for each foot",
            )
    return RobotFile(
        source,
        name,
        urdf,
        srdf,
        reference,
        friction,
        crouch,
        effort,
        velocity,
        armature,
        feet,
        top,
    )


def check_name(source: str, what: str, name: str) -> None:
    """A URDF name stance writes into its own files (MJCF, logs) must be an identifier."""
    if not NAME_PATTERN.fullmatch(name) or name in ("universe", "root"):
        raise DescriptionError(
            f"{source}: {what} {short(name)}: valid: {NAME_RULE}, not 'universe' or 'root' "
            "(rename it in the URDF)"
        )


def finite(x: float) -> bool:
    return math.isfinite(x) and abs(x) < 1e300  # Pinocchio's "no limit" is the largest double
