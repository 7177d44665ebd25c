"""Servo goals as robot play sends them (issue 25, :mod:`stance.run.goal_stream`): the rate
the player chooses for the robot file's bus, by hand; rows held between their arrivals, in
whole ticks, with the Moving Speed the player writes; the feedforward's smoothing."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from stance.errors import OptionError
from stance.hardware import schedule
from stance.hardware.servo_map import ServoMap
from stance.model.build import RobotModel
from stance.run.goal_stream import GoalStream, bus_timing
from stance.run.reference import rate_limited, smoothed_goals
from stance.servo import ServoBank, ServoParams


@pytest.fixture(scope="module")
def robot():
    return RobotModel.load(None)


def _with_bus(desc, **bus):
    return dataclasses.replace(desc, servo_bus=dataclasses.replace(desc.servo_bus, **bus))


def test_the_rate_is_robot_plays_for_the_robot_files_bus_by_hand(robot):
    """18 servos at 1 Mbps, 10 bits a byte: the SYNC_WRITE of goal and speed is 8 + 5 x 18 =
    98 bytes (0.98 ms); a watch READ 8 + 18 bytes (0.26 ms) + the return delay + the
    adapter's latency + 0.2 ms of host; a cycle may fill 70 % of the period."""
    desc = robot.description
    for delay_us, latency_ms, read_ms in ((500, 0, 0.96), (0, 0, 0.46), (500, 1, 1.96)):
        d = _with_bus(desc, return_delay_us=delay_us, latency_ms=latency_ms)
        cycle = 0.98e-3 + 18 * read_ms * 1e-3
        timing = bus_timing(d, None)
        assert timing.rate == np.floor(0.7 / cycle)  # 38, 75 and 19 Hz
        assert timing.delay == pytest.approx(0.2e-3 + latency_ms * 1e-3 + 0.98e-3)
    assert bus_timing(desc, None).rate == 38.0
    assert bus_timing(desc, 100.0).rate == 100.0
    with pytest.raises(OptionError, match="--goal-rate 2000: valid: 0"):
        bus_timing(desc, 2000.0)


def test_rows_are_held_whole_ticks_with_the_players_moving_speed(robot):
    """A 1 s ramp of every joint by 0.5 rad at 1 kHz played at 20 Hz: between two arrivals
    the servos hold one row; the row is the player's own (schedule.plan), in whole ticks,
    its Moving Speed 1.5 x the row's speed; nothing arrives before the first write is on
    the wire."""
    desc = robot.description
    n = robot.n_joints
    t = np.arange(1001) * 1e-3
    goals = np.outer(t, np.full(n, 0.5))
    timing = dataclasses.replace(bus_timing(desc, 20.0), delay=0.002)
    stream = GoalStream(desc, t, goals, timing)
    smap = ServoMap.from_description(desc)
    sched = schedule.plan(stream_traj(desc, t, goals), smap, 20.0, 1.0)
    assert np.array_equal(stream.sched.ticks, sched.ticks) and stream.rows_sent == 21
    file_goal = goals[0]
    g, speed = stream.at(0.001, file_goal)
    assert speed is None and np.array_equal(g, file_goal)  # row 0 not there yet
    for k in (0, 5, 20):
        for dt in (0.0021, 0.049):
            g, speed = stream.at(k / 20 + dt, file_goal)
            j = min(k, 20)
            want = smap.to_rad(sched.ticks[j])
            assert np.allclose(g[smap.columns], want, atol=1e-12)
            ticks = g[smap.columns] / smap.resolution
            signs = np.array([c.sign for c in smap.channels])
            zero = np.array([c.zero for c in smap.channels])
            assert np.allclose(zero + signs * ticks, np.rint(zero + signs * ticks))
            assert np.allclose(speed[smap.columns], sched.speed[j] * smap.speed_unit)
    step = 0.5 / 20  # rad per row
    assert sched.speed[5] * smap.speed_unit == pytest.approx(1.5 * step * 20, abs=smap.speed_unit)


def stream_traj(desc, t, goals):
    from stance.hardware.trajectory_file import JointTrajectory

    return JointTrajectory("x", tuple(desc.joint_names), t, goals, np.arange(len(t)) + 2)


def test_a_servo_set_point_moves_at_the_moving_speed_it_is_given(robot):
    p = ServoParams.from_bus(robot.description.servo_bus)
    bank = ServoBank(p, np.zeros(3))
    speed = np.array([1.0, 2.0, np.inf])
    for _ in range(100):
        bank.drive(np.ones(3), np.zeros(3), 1e-3, speed)
    assert bank.setpoint == pytest.approx([0.1, 0.2, 1.0])


def test_the_feedforward_smoothing_removes_a_tick_to_tick_alternation_without_lag(robot):
    """A centred moving average over an even number of ticks cancels a period-2 chatter
    exactly and passes a ramp unchanged (no lag); the plan itself is not touched."""
    k = np.arange(400)
    joints = np.outer(k * 1e-5, np.ones(robot.n_joints))  # inside every joint's limits
    offset = 0.01 + 1e-5 * k[:, None] + 0.005 * (-1.0) ** k[:, None]
    goals = smoothed_goals(robot, joints, joints + offset, 52)
    inner = slice(30, 370)  # the ends are held
    assert np.allclose(goals[inner] - joints[inner], 0.01 + 1e-5 * (k[inner, None] - 0.5))
    chatter = np.abs(np.diff(goals[inner] - joints[inner], 2, axis=0)).max()
    assert chatter < 1e-12


def test_the_goals_rate_limiter_holds_every_step_and_leaves_slower_goals_alone():
    t = np.arange(200) * 1e-3
    goals = np.column_stack([np.sin(2 * np.pi * 5 * t), 0.1 * t])  # 31.4 and 0.1 rad/s
    out = rate_limited(goals, np.array([3.0, 3.0]), 1e-3)
    assert np.abs(np.diff(out, axis=0)).max(axis=0) == pytest.approx([3e-3, 1e-4])
    assert np.array_equal(out[:, 1], goals[:, 1]) and out[0, 0] == goals[0, 0]


def test_the_plan_and_the_player_share_one_loaded_speed(robot):
    """The QP's bound for a robot on servos and the player's check come from the same
    numbers: ``servo.loaded_speed`` is the servo map's ``velocity_loaded`` (3.24 rad/s at
    9 V for the AX-12A), joint for joint."""
    from stance.servo import loaded_speed

    smap = ServoMap.from_description(robot.description)
    assert np.allclose(loaded_speed(robot.description)[smap.columns], smap.velocity_loaded)
    assert smap.velocity_loaded[0] == pytest.approx(0.7 * 59 * 2 * np.pi / 60 * 9 / 12)
