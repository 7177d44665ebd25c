"""Issue 24: commands that move nothing move nothing; the servos' own protection is checked."""

from __future__ import annotations

import time

from stance.cli import main


def _word(table: list[int], address: int) -> int:
    return table[address] + 256 * table[address + 1]


def test_restore_torque_limit_moves_no_joint(capsys, emulator, smap) -> None:
    # what an alarm shutdown leaves mid-motion: Torque Enable 1, an old goal far away, speed 0
    goal = int(smap.to_ticks(_knee_pose(smap, 1.295))[smap.ids.index(13)])
    emulator.set(13, "torque_limit", 0)
    emulator.set(13, "goal_position", goal)
    emulator.set(13, "moving_speed", 0)
    emulator.set(13, "torque_enable", 1)
    before = _word(emulator.table(13), 36)
    rc = main(["robot", "check", "--port", emulator.port, "--restore-torque-limit"])
    out, _ = capsys.readouterr()
    time.sleep(0.3)
    table = emulator.table(13)
    assert abs(_word(table, 36) - before) <= 1, out  # the knee did not move
    assert _word(table, 34) == 1023 and table[24] == 0  # restored, torque off
    assert _word(table, 30) == before  # a later torque on holds it where it is
    assert 1 <= _word(table, 32) <= int(smap.speed_units([0.3])[0])  # bounded Moving Speed
    assert rc == 0 and "restored: servo ID 13 (r_knee): Torque Limit 0 -> 1023" in out
    assert "torque off" in out and "nothing moved" in out


def _knee_pose(smap, q_knee: float):
    import numpy as np

    q = np.zeros(len(smap.ids))
    q[smap.ids.index(13)] = q_knee
    return q
