"""Property tests (hypothesis): the URDF robot reader is total (issue 23, round three).

Generated cases, not only the examples of tests/test_urdf_pitfalls.py: the tiny biped of
tests/urdf/ (with its SRDF reference) and the Bioloid's own URDF export (with its feet and
servo tables), mutated on the XML: attribute values replaced by NaN, inf, -1, 0, 1e300, text
or nothing, attributes and elements deleted or duplicated, joint axes zeroed, joint types
changed, parent and child links renamed to missing links or to make loops, links renamed;
the robot file's feet put on one frame, the base or a missing frame; and random bytes spliced
into the text. Loading gives either a model or one StanceError line naming the robot file,
never another exception, never a hang (the deadline); a model that loads has finite
positive masses, finite inertias and a finite total mass, and its two feet on two legs.
"""

from __future__ import annotations

import copy
import functools
import math
import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.control import currently_in_test_context

from input_cases import dump_value
from stance.cli import main
from stance.errors import StanceError
from stance.model.build import RobotModel
from stance.model.description import default_robot_path
from stance.model.export import to_urdf

EXAMPLES = int(os.environ.get("STANCE_FUZZ_EXAMPLES", "300"))  # more: a longer hunt
FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=3000,  # [ms] a case parses one URDF (the Bioloid's: 18 joints, ~10 ms)
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
HERE = Path(__file__).with_name("urdf")

BIPED_FEET = """
[[foot]]
name = "left"
frame = @left
sole = [-0.04, 0.08, -0.03, 0.03]

[[foot]]
name = "right"
frame = @right
sole = [-0.04, 0.08, -0.03, 0.03]
"""
BIOLOID_FEET = """
[[foot]]
name = "right"
frame = @right
sole = [-0.05, 0.05, -0.03, 0.03]
contact_frame = "right_foot_tip"
sole_thickness = 0.0085

[[foot]]
name = "left"
frame = @left
sole = [-0.05, 0.05, -0.03, 0.03]
contact_frame = "left_foot_tip"
sole_thickness = 0.0085
"""


@functools.cache
def sources() -> dict[str, tuple[str, str, tuple[str, str]]]:
    """name -> (URDF text, robot-file text with @left/@right for the feet, their frames)."""
    gryma = default_robot_path().read_text()
    servos = gryma[gryma.index("[servo_bus]") :]
    srdf = (HERE / "biped.srdf").resolve()
    return {
        "biped": (
            (HERE / "biped.urdf").read_text(),
            f'[robot]\nname = "biped"\nurdf = "r.urdf"\nsrdf = "{srdf}"\nreference = "crouch"\n'
            + BIPED_FEET,
            ("l_sole", "r_sole"),
        ),
        "bioloid": (
            to_urdf(RobotModel.load().description),
            '[robot]\nname = "bioloid"\nurdf = "r.urdf"\n' + BIOLOID_FEET + "\n" + servos,
            ("left_sole", "right_sole"),
        ),
    }


NUMBERS = ["nan", "inf", "-inf", "-1", "0", "1e300", "-1e300", "1e-320", "1e5", "abc", "", " ",
           "0.5", "2", "1e-9", "-0"]  # fmt: skip
NAMES = ["", "base", "universe", "root", "missing", "a b", "l_sole", "right_sole", "x" * 300]
TYPES = ["revolute", "continuous", "prismatic", "fixed", "floating", "planar", "spherical", ""]
AXES = ["0 0 0", "1e-12 0 0", "0 0 -1", "1 1 1", "nan 0 1", "0 1", "1 0 0 0", "inf 0 0"]
values = st.one_of(
    st.sampled_from(NUMBERS),
    st.sampled_from(NAMES),
    st.lists(st.sampled_from(NUMBERS[:9] + ["0.1", "1"]), min_size=1, max_size=4).map(" ".join),
    st.text(max_size=8),
)
OPS = ("value", "value", "number", "number", "number", "drop-attribute", "delete", "duplicate",
       "axis", "type", "relink", "relink", "rename-link", "feet")  # fmt: skip


def _number_slot(root: ET.Element) -> list[tuple[ET.Element, str]]:
    """Every (element, attribute) of the URDF that holds numbers."""
    return [
        (el, k)
        for el in root.iter()
        for k, v in el.attrib.items()
        if v.split() and all(_is_float(x) for x in v.split())
    ]


def _is_float(x: str) -> bool:
    try:
        float(x)
        return True
    except ValueError:
        return False


@st.composite
def mutated(draw: st.DrawFn) -> tuple[str, str, str, tuple[str, str]]:
    """(source name, URDF text, robot-file text, feet frames) after 1-3 edits."""
    name = draw(st.sampled_from(sorted(sources())))
    text, robot_file, feet = sources()[name]
    root = ET.fromstring(text)
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(OPS))
        parent_of = {c: p for p in root.iter() for c in p}
        elements = [el for el in root.iter() if el is not root]
        joints, links = root.findall("joint"), root.findall("link")
        link_names = [ln.get("name", "") for ln in links]
        event(f"edit: {op}")
        if op in ("value", "drop-attribute"):
            with_attrs = [el for el in root.iter() if el.attrib]
            if not with_attrs:
                continue
            el = draw(st.sampled_from(with_attrs))
            key = draw(st.sampled_from(sorted(el.attrib)))
            if op == "value":
                el.set(key, draw(values))
            else:
                del el.attrib[key]
        elif op == "number":
            slots = _number_slot(root)
            if not slots:
                continue
            el, key = draw(st.sampled_from(slots))
            parts = el.get(key, "").split()
            parts[draw(st.integers(0, len(parts) - 1))] = draw(st.sampled_from(NUMBERS))
            el.set(key, " ".join(parts))
        elif op in ("delete", "duplicate") and elements:
            el = draw(st.sampled_from(elements))
            parent = parent_of[el]
            if op == "delete":
                parent.remove(el)
            else:
                parent.insert(list(parent).index(el), copy.deepcopy(el))
        elif op == "axis" and joints:
            j = draw(st.sampled_from(joints))
            axis = j.find("axis")
            if axis is None:
                axis = ET.SubElement(j, "axis")
            axis.set("xyz", draw(st.sampled_from(AXES)))
        elif op == "type" and joints:
            draw(st.sampled_from(joints)).set("type", draw(st.sampled_from(TYPES)))
        elif op == "relink" and joints:
            j = draw(st.sampled_from(joints))
            end = j.find(draw(st.sampled_from(["parent", "child"])))
            if end is not None:  # another link (a loop, two parents), a missing one, or itself
                other = j.find("child" if end.tag == "parent" else "parent")
                choices = [*link_names, "missing"]
                if other is not None:
                    choices.append(other.get("link", ""))
                end.set("link", draw(st.sampled_from(choices)))
        elif op == "rename-link" and links:
            draw(st.sampled_from(links)).set("name", draw(st.sampled_from(NAMES + ["renamed"])))
        elif op == "feet":
            frames = [*link_names, *(j.get("name", "") for j in joints), "missing", ""]
            left = draw(st.sampled_from([feet[0], feet[1], *frames]))
            right = draw(st.sampled_from([feet[1], left, *frames]))
            feet = (left, right)
    return name, ET.tostring(root, encoding="unicode"), robot_file, feet


@pytest.fixture(scope="module")
def folder() -> Path:
    return Path(tempfile.mkdtemp(prefix="stance-fuzz-urdf-"))


def _write(folder: Path, urdf: str | bytes, robot_file: str, feet: tuple[str, str]) -> Path:
    (folder / "r.urdf").write_bytes(urdf if isinstance(urdf, bytes) else urdf.encode())
    path = folder / "r.toml"
    text = robot_file.replace("@left", dump_value(feet[0])).replace("@right", dump_value(feet[1]))
    path.write_text(text, encoding="utf-8")
    return path


def _event(what: str) -> None:
    if currently_in_test_context():  # also called by the explicit examples
        event(what)


def load_total(path: Path) -> RobotModel | None:
    """The robot of ``path`` or None when refused in one line naming the robot file; a
    robot that loads has finite positive masses and inertias, a finite total mass and its
    feet on two legs that share no joint."""
    try:
        robot = RobotModel.load(path)
    except StanceError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg and msg.startswith(str(path)), msg
        _event("refused")
        return None
    _event("loaded")
    model = robot.model
    for i in range(1, model.njoints):
        inertia = model.inertias[i]
        assert math.isfinite(inertia.mass) and inertia.mass > 0, (model.names[i], inertia.mass)
        assert np.all(np.isfinite(inertia.lever)) and np.all(np.isfinite(inertia.inertia))
        assert np.all(np.isfinite(model.jointPlacements[i].translation))
    assert math.isfinite(robot.total_mass) and robot.total_mass > 0
    left, right = robot.feet.values()  # two legs, not one leg counted twice
    assert not set(left.leg_joints) & set(right.leg_joints), (left, right)
    return robot


def test_the_unmutated_sources_load(folder) -> None:
    """The start of every case: both robots load, with their own masses."""
    for name, (text, robot_file, feet) in sources().items():
        robot = load_total(_write(folder, text, robot_file, feet))
        assert robot is not None and robot.notes == (), name
        assert robot.total_mass == pytest.approx(9.0 if name == "biped" else 1.7, rel=0.2)


@FUZZ
@given(case=mutated())
def test_a_mutated_urdf_loads_or_is_one_line(case, folder) -> None:
    name, urdf, robot_file, feet = case
    event(f"source: {name}")
    load_total(_write(folder, urdf, robot_file, feet))


def _splice(data: bytes):
    return st.tuples(st.integers(0, len(data)), st.binary(max_size=24), st.integers(0, 8)).map(
        lambda t: data[: t[0]] + t[1] + data[t[0] + t[2] :]
    )


@FUZZ
@given(
    name=st.sampled_from(["biped", "bioloid"]),
    data=st.data(),
)
def test_urdf_bytes_load_or_are_one_line(name, data, folder) -> None:
    text, robot_file, feet = sources()[name]
    raw = text.encode()
    urdf = data.draw(
        st.binary(max_size=300) | _splice(raw) | st.integers(0, len(raw)).map(lambda n: raw[:n])
    )
    load_total(_write(folder, urdf, robot_file, feet))


# ----------------------------------------------------------- found by the generated cases


def _set(tag: str, name: str, child: str, key: str, value: str):
    def edit(root: ET.Element) -> None:
        el = next(e for e in root.iter(tag) if e.get("name") == name)
        el.find(child).set(key, value)  # type: ignore[union-attr]

    return edit


def _rename(tag: str, name: str, to: str):
    def edit(root: ET.Element) -> None:
        next(e for e in root.iter(tag) if e.get("name") == name).set("name", to)

    return edit


FOUND = [  # (id, URDF edit, feet frames, what the one line says)
    ("com-at-1e300", _set("link", "base", "inertial/origin", "xyz", "1e300 0 0.05"), None,
     "link 'base': inertial origin xyz='1e300 0 0.05'; valid: 3 finite numbers, each within "
     "+-10 m"),  # a traceback: Pinocchio's "3d inertia should be symmetric", or LinAlgError
    ("joint-at-1e300", _set("joint", "l_knee", "origin", "xyz", "0 0 -1e300"), None,  # loaded
     "joint 'l_knee': origin xyz='0 0 -1e300'; valid: 3 finite numbers, each within +-10 m"),
    ("feet-on-one-link", None, ("l_sole", "l_foot"),  # loaded: both feet on the left ankle
     "foot 'right': its leg (frame 'l_foot', joint 'l_ankle') shares joint 'l_hip' with the "
     "leg of foot 'left' (frame 'l_sole')"),
    ("foot-on-the-other-leg", None, ("l_sole", "l_shin"),
     "foot 'right': its leg (frame 'l_shin', joint 'l_knee') shares joint 'l_hip'"),
    ("leg-hung-from-a-leg", _set("joint", "l_hip", "parent", "link", "r_thigh"), None,
     "foot 'right': its leg (frame 'r_sole', joint 'r_ankle') shares joint 'r_hip' with the "
     "leg of foot 'left'"),  # loaded: the right hip moved both legs
    ("foot-frame-a-link-and-a-joint", _rename("joint", "l_sole_fix", "l_sole"), None,
     "frame 'l_sole' names 2 frames of the URDF"),  # Pinocchio's ValueError: several frames
]  # fmt: skip


@pytest.mark.parametrize("edit,feet,says", [c[1:] for c in FOUND], ids=[c[0] for c in FOUND])
def test_found_a_broken_biped_is_one_line(edit, feet, says, folder, capsys) -> None:
    text, robot_file, frames = sources()["biped"]
    root = ET.fromstring(text)
    if edit is not None:
        edit(root)
    path = _write(folder, ET.tostring(root, encoding="unicode"), robot_file, feet or frames)
    assert load_total(path) is None
    with pytest.raises(StanceError) as info:
        RobotModel.load(path)
    assert says in str(info.value), str(info.value)
    assert main(["model", "show", str(path)]) == 2
    assert capsys.readouterr().err == f"stance: error: {info.value}\n"
