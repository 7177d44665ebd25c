"""Fixtures of the hardware tests: an emulated AX-12A bus in a child process.

One emulator process serves the whole session (starting one costs ~0.2 s);
each test gets it reset to power-on state (no faults, empty logs, servos at
their zero ticks, no byte timing). It runs in its own process, as a real bus
would, so the SDK client under test shares no interpreter lock with it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from stance.hardware.emulator_server import EmulatorProcess
from stance.hardware.servo_map import ServoMap
from stance.hardware.trajectory_file import write_joint_trajectory
from stance.model.description import RobotDescription, load_description


@pytest.fixture(scope="session")
def desc() -> RobotDescription:
    return load_description(None)


@pytest.fixture(scope="session")
def smap(desc: RobotDescription) -> ServoMap:
    return ServoMap.from_description(desc)


@pytest.fixture(scope="session")
def emulator_process() -> Iterator[EmulatorProcess]:
    with EmulatorProcess() as emu:
        yield emu


@pytest.fixture
def emulator(emulator_process: EmulatorProcess) -> EmulatorProcess:
    """The session's emulator, reset to power-on state, byte timing off."""
    emulator_process.reset(realtime=False)
    return emulator_process


@pytest.fixture
def hw_rng() -> np.random.Generator:
    return np.random.default_rng(5)


TrajectoryWriter = Callable[..., Path]


@pytest.fixture
def write_trajectory(tmp_path: Path, desc: RobotDescription) -> TrajectoryWriter:
    """``write_trajectory(duration=1.0, rate=50.0, name=...)``: a smooth motion from q = 0.

    Knees bend and hips pitch (both signs of servo) and a hip yaw turns (odd
    zero tick), starting and ending at rest, well inside limits and speeds;
    ``scale`` multiplies every amplitude (at most 3 over 1.5 s: knee 1.2 rad).
    """

    def write(
        duration: float = 1.0, rate: float = 50.0, name: str = "traj.csv", scale: float = 1.0
    ) -> Path:
        names = desc.joint_names
        t = np.arange(int(round(duration * rate)) + 1) / rate
        s = np.sin(np.pi * t / duration) ** 2  # 0 -> 1 -> 0
        q = np.zeros((len(t), len(names)))
        for joint, amp in {
            "r_knee": 0.4,
            "l_knee": 0.3,
            "r_hip_pitch": -0.2,
            "l_hip_pitch": -0.25,
            "r_hip_yaw": 0.1,
            "l_hip_yaw": -0.1,
            "r_shoulder_pitch": 0.3,
        }.items():
            q[:, names.index(joint)] = scale * amp * s
        path = tmp_path / name
        write_joint_trajectory(path, t, q, names)
        return path

    return write


@pytest.fixture(scope="session")
def full_rate(smap: ServoMap) -> float:
    """The rate at which the emulator's bus (no byte timing) reads every servo every cycle."""
    from stance.hardware import budget as bb
    from stance.hardware import protocol as p

    return bb.sustainable_rate(
        smap, bb.read_time(smap, p.WATCH_LENGTH, bb.FACTORY_RETURN_DELAY, 0.0)
    )
