"""Which scenario keys and command-line flags each motion reads: one table (issue 23).

Every motion reads the tables ``[scenario] [initial] [control] [contact] [mujoco] [qp]
[push]``; beyond them a motion reads its own table and no other motion's
(:data:`MOTION_TABLE`): the weight shift ``[trajectory]`` (eq. 5: dx, dy, dz, lower, t_f,
toward), the lift-foot motion ``[lift]``, the walk ``[walk]``. A key or a flag of another
motion's table would be accepted and then do nothing (``stance check walk --dx 0.3`` once
reported a move it never checked), so it is refused, in one line that names what the
motion does read: in a scenario file (:func:`check_tables`), as a flag of ``stance
simulate``, ``check`` or ``sweep`` (:data:`SCENARIO_FLAGS`, :func:`check_flags`) and as a
sweep's axis (:func:`check_key`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from stance.errors import ScenarioError
from stance.scenario_keys import TABLES

# the table each motion reads beyond the common ones (the only motion that reads it)
MOTION_TABLE = {"weight-shift": "trajectory", "lift-foot": "lift", "walk": "walk"}

# the flags that set a motion's keys: flag -> "table.key"
SCENARIO_FLAGS = {  # stance simulate, check and sweep (argparse dest: the flag's name)
    "--dx": "trajectory.dx",
    "--dy": "trajectory.dy",
    "--dz": "trajectory.dz",
    "--lower": "trajectory.lower",
    "--toward": "trajectory.toward",
    "--tf": "trajectory.t_f",
}
WALK_FLAGS = {  # stance walk
    "--steps": "walk.steps",
    "--stride": "walk.stride",
    "--lateral": "walk.lateral",
    "--turn": "walk.turn",
    "--step-time": "walk.step_time",
    "--dsp-ratio": "walk.dsp_ratio",
    "--swing-height": "walk.swing_height",
    "--leg-length": "walk.leg_length",
}
_WHERE = {  # how each motion's keys are given besides its scenario file
    "weight-shift": "stance simulate, check, sweep " + ", ".join(SCENARIO_FLAGS),
    "lift-foot": "a scenario file, or stance sweep --grid lift.KEY=...",
    "walk": "stance walk " + ", ".join(WALK_FLAGS) + "; stance sweep --walk --grid walk.KEY=...",
}


def owner(key: str) -> str | None:
    """The motion that alone reads ``key`` ("table.key", or "table.key.I"), or None when
    every motion reads it."""
    table = key.split(".")[0]
    return next((m for m, t in MOTION_TABLE.items() if t == table), None)


def applies(motion: str, key: str) -> bool:
    """Whether the ``motion`` reads ``key`` ("table.key")."""
    return owner(key) in (None, motion)


def valid_for(motion: str) -> str:
    """What the motion reads of the motions' tables, for a refusal."""
    table = MOTION_TABLE.get(motion)
    if table is None:
        return "no motion table"
    keys = ", ".join(f"{table}.{k}" for k in TABLES[table])
    return f"its [{table}] keys {keys} ({_WHERE[motion]})"


def refusal(given: str, key: str, motion: str, scenario: str) -> ScenarioError:
    """The one line for ``given`` (a flag and its value, an axis, a file's key) that sets
    ``key``, which ``motion`` does not read."""
    return ScenarioError(
        f"{given}: the {motion} motion (scenario {scenario!r}) does not read {key}, a "
        f"{owner(key)} key: it would change nothing; valid for {motion}: {valid_for(motion)}"
    )


def check_key(motion: str, key: str, given: str, scenario: str) -> None:
    """ScenarioError unless ``motion`` reads ``key``."""
    if not applies(motion, key):
        raise refusal(given, key, motion, scenario)


def check_flags(
    motion: str, values: Mapping[str, object], scenario: str, flags: Mapping[str, str]
) -> None:
    """ScenarioError for the first flag given (a value not None) in ``values`` (flag ->
    value) whose key (``flags``) the motion does not read."""
    for flag, value in values.items():
        if value is not None:
            check_key(motion, flags[flag], f"{flag} {_shown(value)}", scenario)


def check_tables(motion: str, tables: Iterable[str], source: str) -> None:
    """ScenarioError for the first table of a scenario file that ``motion`` does not read."""
    for table in tables:
        if not applies(motion, table):
            raise ScenarioError(
                f"{source}: [{table}]: the {motion} motion does not read the {owner(table)} "
                f"motion's table: it would change nothing; valid for {motion} (scenario."
                f"motion = {motion!r}): {valid_for(motion)}, or scenario.motion = "
                f"{owner(table)!r}"
            )


def _shown(value: object) -> str:
    if isinstance(value, tuple | list):
        return ",".join(f"{x:g}" if isinstance(x, float) else str(x) for x in value)
    return f"{value:g}" if isinstance(value, float) else str(value)
