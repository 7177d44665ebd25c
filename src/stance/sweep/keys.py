"""The keys a sweep may vary, and their values.

* every key of a scenario file by its file name, ``table.key`` (``trajectory.dx``,
  ``control.kp``, ``contact.kd``, ``scenario.engine``, ``qp.torso_height``, ...): the list is
  the scenario reader's own table (:data:`stance.scenario_keys.TABLES`), so a table added there
  (``[walk]``) is a sweep axis at once; one element of a list-valued key as ``key.I``
  (``lift.step.0``), or one number for all of it where the scenario takes one
  (``walk.stride``);
* short aliases (:data:`ALIASES`): ``dx``, ``dy``, ``dz``, ``lower``, ``t_f``, ``duration``,
  ``dt``, ``law``, ``engine``, ``actuation``, ``robot``;
* model perturbations (:mod:`stance.perturb`): ``robot.<joint>.mass_scale``,
  ``robot.<joint>.damping_scale``, ``robot.<joint>.armature_scale``, and
  ``robot.friction_scale`` (the floor's friction coefficient, ``[mujoco] friction``, times
  the scale, for the simulated world only).

A value is typed by its scenario field: a number, a whole number, ``true``/``false``, or a
name; a robot file is made absolute (the workers may run elsewhere in the tree), and
``embedded`` names the embedded robot's file.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stance.errors import ScenarioError
from stance.model.description import default_robot_path
from stance.perturb import QUANTITIES
from stance.scenario import Scenario
from stance.scenario_keys import TABLES

ALIASES = {
    "dx": "trajectory.dx",
    "dy": "trajectory.dy",
    "dz": "trajectory.dz",
    "lower": "trajectory.lower",
    "t_f": "trajectory.t_f",
    "duration": "scenario.duration",
    "dt": "scenario.dt",
    "law": "control.law",
    "engine": "scenario.engine",
    "actuation": "control.actuation",
    "robot": "scenario.robot",
}
FRICTION_SCALE = "robot.friction_scale"
_FIELD_TYPES = {f.name: str(f.type) for f in dataclasses.fields(Scenario)}


def scenario_keys() -> dict[str, str]:
    """``"table.key"`` -> Scenario field, for every key a scenario file may hold."""
    return {f"{t}.{k}": field for t, keys in TABLES.items() for k, field in keys.items()}


@dataclass(frozen=True)
class Key:
    """One sweep axis' key: ``name`` as given, ``canonical`` as the scenario file spells it."""

    name: str
    canonical: str
    field: str | None = None  # the Scenario field (scenario keys)
    index: int | None = None  # an element of a list-valued field
    joint: str | None = None  # a perturbation of this joint's body
    quantity: str | None = None  # mass_scale | damping_scale | armature_scale | friction_scale

    @property
    def kind(self) -> str:
        """'float', 'int', 'bool', 'str', 'path' (a robot file) or 'float|str' (a number or
        a name: ``control.goal_rate``)."""
        if self.field is None:
            return "float"
        t = _FIELD_TYPES[self.field]
        if t.startswith("tuple"):  # an element, or one number for the whole (walk.stride)
            return "int" if "int" in t else "float"
        if self.field == "robot":
            return "path"
        if set(t.split(" | ")) == {"float", "str"}:  # a rate or a name (control.goal_rate)
            return "float|str"
        return {"float": "float", "int": "int", "bool": "bool"}.get(t, "str")

    @property
    def is_perturbation(self) -> bool:
        return self.quantity is not None and self.quantity != "friction_scale"


def valid_keys_line() -> str:
    """Every valid key, for a one-line refusal."""
    names = [*ALIASES, *scenario_keys(), FRICTION_SCALE]
    names += [f"robot.<joint>.{q}" for q in QUANTITIES]
    return ", ".join(names)


def resolve_key(text: str, flag: str) -> Key:
    """The Key of ``text`` (see the module docstring), or ScenarioError listing the valid."""
    keys = scenario_keys()
    canonical = ALIASES.get(text, text)
    if canonical in keys:
        return Key(text, canonical, field=keys[canonical])
    head, _, last = canonical.rpartition(".")
    if head in keys and last.isdigit() and _FIELD_TYPES[keys[head]].startswith("tuple"):
        return Key(text, canonical, field=keys[head], index=int(last))
    if canonical == FRICTION_SCALE:
        return Key(text, canonical, quantity="friction_scale")
    parts = canonical.split(".")
    if len(parts) == 3 and parts[0] == "robot" and parts[2] in QUANTITIES and parts[1]:
        return Key(text, canonical, joint=parts[1], quantity=parts[2])
    raise ScenarioError(f"{flag} {text}: unknown key; valid: {valid_keys_line()}")


def parse_value(key: Key, text: str, flag: str) -> Any:
    """One value of ``key`` from the command line's text."""
    kind = key.kind
    t = text.strip()
    if kind == "float|str":  # a number where it is one, else the name as given
        try:
            x = float(t)
        except ValueError:
            return t
        if not math.isfinite(x):
            raise ScenarioError(f"{flag} {key.name}={text}: {t!r} is not a finite number")
        return x
    if kind in ("float", "int"):
        try:
            x = float(t)
        except ValueError:
            x = math.nan
        if not math.isfinite(x) or (kind == "int" and x != int(x)):
            what = "a whole number" if kind == "int" else "a finite number"
            raise ScenarioError(f"{flag} {key.name}={text}: {t!r} is not {what}")
        return int(x) if kind == "int" else x
    if kind == "bool":
        if t.lower() not in ("true", "false"):
            raise ScenarioError(f"{flag} {key.name}={text}: {t!r}; valid: true or false")
        return t.lower() == "true"
    if kind == "path":
        if not t:
            raise ScenarioError(f"{flag} {key.name}={text}: empty; valid: a robot file's path")
        return str(default_robot_path() if t == "embedded" else Path(t).resolve())
    return t


def typed(key: Key, value: Any, flag: str) -> Any:
    """A value given from Python (a number, a bool, a name) checked against ``key``'s type."""
    if isinstance(value, str):
        return parse_value(key, value, flag)
    kind = key.kind
    if kind == "bool" and isinstance(value, bool | int):
        return bool(value)
    numeric = kind in ("float", "int", "float|str")
    if numeric and isinstance(value, int | float) and not isinstance(value, bool):
        return parse_value(key, repr(value), flag)
    raise ScenarioError(f"{flag} {key.name}: got {value!r}; valid: a {kind} value")


# the walk's keys that change how long it lasts (a walk's duration follows them)
WALK_TIMING = {"walk_steps", "walk_step_time", "walk_dsp_ratio", "walk_start_time"}
WALK_TIMING |= {"walk_end_time"}


def apply(base: Scenario, params: dict[Key, Any]) -> tuple[Scenario, Scenario, dict]:
    """(the scenario as designed, the simulated world's scenario, perturbation scales) of
    one run: scenario keys replaced in both (validated again); ``robot.friction_scale``
    scales the world's friction only; ``robot.<joint>.*`` give ``{(joint, quantity): scale}``
    for :func:`stance.perturb.perturbed`.

    As ``stance simulate --tf/--dt``: a ``t_f`` beyond the duration extends it, and a ``dt``
    that the control period is no multiple of makes it the control period, unless the
    duration or the control period is itself given; as ``stance walk``, a walk whose steps
    or timing change lasts the new walk unless the duration is given."""
    over: dict[str, Any] = {}
    scales: dict[tuple[str, str], float] = {}
    friction = 1.0
    for key, value in params.items():
        if key.field is None:
            if key.quantity == "friction_scale":
                friction = float(value)
            else:
                scales[(str(key.joint), str(key.quantity))] = float(value)
        elif key.index is not None:
            current = list(over.get(key.field, getattr(base, key.field)))
            if not 0 <= key.index < len(current):
                raise ScenarioError(
                    f"{key.name}: index {key.index} of a list of {len(current)}; valid: "
                    f"0..{len(current) - 1}"
                )
            current[key.index] = value
            over[key.field] = tuple(current)
        else:
            over[key.field] = value
    if "t_f" in over and "duration" not in over and over["t_f"] > base.duration:
        over["duration"] = over["t_f"]
    if "dt" in over and "control_dt" not in over and over["dt"] > 0:
        ratio = base.control_dt / over["dt"]
        if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            over["control_dt"] = over["dt"]
    designed = base.with_overrides(**over) if over else base
    if designed.motion == "walk" and "duration" not in over and WALK_TIMING & over.keys():
        from stance.walk.plan import gait_of  # as `stance walk`: the run lasts the walk

        designed = designed.with_overrides(duration=gait_of(designed).duration)
    if not 0.0 < friction <= 100.0:
        raise ScenarioError(f"{FRICTION_SCALE}: got {friction!r}; valid: a number in (0, 100]")
    world = designed.with_overrides(mj_friction=designed.mj_friction * friction)
    return designed, (world if friction != 1.0 else designed), scales
