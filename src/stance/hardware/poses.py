"""Named poses: joint angles [rad] by name, in a TOML file.

``stance robot teach`` writes it, ``stance robot goto NAME`` reads it::

    # stance robot teach: joint angles [rad] by pose name
    [robot]
    name = "bioloid"

    [poses.crouch]
    r_hip_pitch = -0.6
    r_knee = 1.1
    ...

A pose may name a subset of the servo joints (at ``goto`` the others keep
where they are, clipped into their limits). The reader is total: any bytes give the poses or one
:class:`PoseFileError` line naming the file, the pose, the joint and what would
be valid; every angle must lie within the joint's effective limits.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from pathlib import Path

import numpy as np

from stance.errors import PoseFileError
from stance.hardware.servo_map import ServoMap
from stance.hardware.trajectory_file import text_position
from stance.output_files import replacing

MAX_POSE_FILE_BYTES = 1 << 20
NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.-]{0,63}")
Pose = dict[str, float]


def _parse(src: str) -> dict[str, object]:
    try:
        size = os.stat(src).st_size
        if not Path(src).is_file():
            raise PoseFileError(f"{src}: not a regular file (valid: a .toml pose file)")
        if size > MAX_POSE_FILE_BYTES:
            raise PoseFileError(f"{src}: {size} bytes, more than a pose file may have (1 MiB)")
        text = Path(src).read_bytes().decode("utf-8-sig")
        return tomllib.loads(text)
    except FileNotFoundError:
        raise PoseFileError(f"{src}: no such pose file (stance robot teach writes one)") from None
    except OSError as exc:
        raise PoseFileError(f"{src}: cannot read it ({exc.strerror})") from None
    except UnicodeDecodeError:
        data = Path(src).read_bytes()
        bad = text_position(data)
        where = f"{bad[0]}: byte 0x{data[bad[1]]:02X}" if bad else "a byte"
        raise PoseFileError(f"{src}: {where} is not UTF-8 text (valid: TOML)") from None
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise PoseFileError(f"{src}: not valid TOML: {exc}") from None


def load_poses(path: str | Path, smap: ServoMap) -> dict[str, Pose]:
    """The poses of a file, checked against the robot's servo joints and their limits."""
    src = str(path)
    data = _parse(src)
    unknown = sorted(set(data) - {"robot", "poses"})
    if unknown:
        raise PoseFileError(f"{src}: {unknown[0]}: unknown table (valid: robot, poses)")
    poses = data.get("poses")
    if not isinstance(poses, dict) or not poses:
        raise PoseFileError(f"{src}: poses: missing or empty (valid: [poses.NAME] tables)")
    channels = {c.joint: c for c in smap.channels}
    out: dict[str, Pose] = {}
    for name, pose in poses.items():
        where = f"{src}: poses.{name}"
        if not NAME.fullmatch(name):
            raise PoseFileError(f"{where}: not a valid name (valid: letters, digits, _ . -)")
        if not isinstance(pose, dict) or not pose:
            raise PoseFileError(f"{where}: must be a table of joint = angle [rad]")
        out[name] = {}
        for joint, q in pose.items():
            c = channels.get(joint)
            if c is None:
                raise PoseFileError(
                    f"{where}.{joint}: not a servo joint of {smap.robot} (valid: "
                    f"{', '.join(channels)})"
                )
            if isinstance(q, bool) or not isinstance(q, int | float) or not math.isfinite(q):
                raise PoseFileError(f"{where}.{joint}: {q!r} is not a finite angle [rad]")
            if not c.lower <= q <= c.upper:
                raise PoseFileError(
                    f"{where}.{joint}: {q:.4f} rad is outside its limits "
                    f"[{c.lower:.4f}, {c.upper:.4f}] rad"
                )
            out[name][joint] = float(q)
    return out


def pose_vector(pose: Pose, present: np.ndarray, smap: ServoMap) -> np.ndarray:
    """The pose as angles of every servo joint [rad]: the listed joints from it, the others
    where they are (``present``) clipped into their limits, as the ramp of ``play`` does."""
    held = np.clip(present, smap.lower, smap.upper)
    return np.array([pose.get(c.joint, float(q)) for c, q in zip(smap.channels, held, strict=True)])


def write_poses(path: str | Path, poses: dict[str, Pose], robot: str) -> None:
    """Write ``poses`` (atomically: :func:`stance.output_files.replacing`)."""
    out = Path(path)
    lines = ["# stance robot teach: joint angles [rad] by pose name", "[robot]"]
    lines.append(f'name = "{robot}"')
    for name, pose in poses.items():
        lines += ["", f"[poses.{name}]"] + [
            f"{j} = {round(q, 6) + 0.0:.6f}" for j, q in pose.items()
        ]
    with replacing(out, "--poses") as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
