"""How fast can ``stance robot play`` go? Against the emulator, with and without byte timing.

For each configuration it measures, over ``--seconds`` each:

* ``cycle``: back-to-back play cycles (SYNC_WRITE of goal + speed to every
  servo, then one READ of 32..43 per servo: moving speed, torque limit, position,
  speed, load, voltage, temperature, what ``play`` watches), as fast as the bus allows -> the
  achievable rate; ``cycle_pos``: the same with READs of the position only
  (36+2), so the difference is what the watch costs;
* ``write``: SYNC_WRITEs alone (no read-back), 500 of them closed by one READ;
* ``play``: a real :func:`stance.hardware.player.play` at ``--rate`` -> the
  achieved rate and the lateness of each row (p50/p99/max).

and prints them beside the bus limit computed as in ``shared/data/bioloid.md``
(10 bits a byte at the baud rate, plus each servo's Return Delay Time), which
no real bus can beat. Without byte timing the emulator answers at once, so
that column measures the host (Python, the SDK, the pty), not the wire.

    .venv/bin/python bench/bench_play.py [--seconds 2] [--rate 50] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from stance.hardware import budget as bb
from stance.hardware import protocol as p
from stance.hardware.bus import Bus
from stance.hardware.emulator_server import EmulatorProcess
from stance.hardware.player import PlayOptions, play
from stance.hardware.servo_map import ServoMap
from stance.hardware.telemetry import PlayLog
from stance.hardware.trajectory_file import load_joint_trajectory, write_joint_trajectory
from stance.model.description import load_description


def bus_limit(smap: ServoMap, return_delay: float) -> dict[str, float]:
    """Rates the wire allows [Hz] (no host time, no adapter latency): a cycle with the
    watch reads (36+8), with position reads only (36+2), and writes alone."""
    bt = p.byte_time(smap.baudrate)
    m = len(smap.channels)
    w = bb.write_time(smap)
    return {
        "cycle": 1.0 / (w + m * bb.read_time(smap, p.WATCH_LENGTH, return_delay, 0.0, host=0.0)),
        "cycle_pos": 1.0 / (w + m * bb.read_time(smap, 2, return_delay, 0.0, host=0.0)),
        "write_goal_only": 1.0 / (p.sync_write_length(m, 2) * bt),
        "write": 1.0 / w,
    }


def cycles(bus: Bus, smap: ServoMap, seconds: float, length: int) -> float:
    """Back-to-back play cycles: one SYNC_WRITE of goal + speed, one READ 36+length each [Hz]."""
    goals = {c.id: c.zero for c in smap.channels}
    speeds = {c.id: 100 for c in smap.channels}
    n, t0 = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - t0) < seconds:
        bus.write_goals(goals, speeds)
        for i in smap.ids:
            bus.read_raw(i, p.ADDR_PRESENT, length)
        n += 1
    return n / elapsed


def writes(bus: Bus, smap: ServoMap, n: int) -> float:
    """``n`` SYNC_WRITEs then one READ, answered only once all were handled [Hz].

    Writes have no reply, so without the final READ the host would only
    measure how fast it fills the pty's buffer.
    """
    goals = {c.id: c.zero for c in smap.channels}
    speeds = {c.id: 100 for c in smap.channels}
    t0 = time.perf_counter()
    for _ in range(n):
        bus.write_goals(goals, speeds)
    assert bus.port is not None
    saved, bus.port.wait_ms = bus.port.wait_ms, 30_000.0
    try:
        bus.read_word(smap.ids[0], p.ADDR_PRESENT)
    finally:
        bus.port.wait_ms = saved
    return n / (time.perf_counter() - t0)


def trajectory(path: Path, names: list[str], seconds: float, rate: float) -> Path:
    t = np.arange(int(seconds * rate) + 1) / rate
    q = np.zeros((len(t), len(names)))
    q[:, names.index("r_knee")] = 0.3 * np.sin(np.pi * t / seconds) ** 2
    write_joint_trajectory(path, t, q, names)
    return path


def run_config(
    emu: EmulatorProcess, smap: ServoMap, names: list[str], cfg: dict, args: argparse.Namespace
) -> dict:
    emu.reset(realtime=cfg["realtime"])
    out = dict(cfg)
    with Bus(emu.port, names=smap.names_by_id(), spin=cfg["spin"]) as bus:
        bus.set_return_delay(smap.ids, cfg["return_delay"])
        out["cycle_hz"] = cycles(bus, smap, args.seconds, p.WATCH_LENGTH)
        out["cycle_pos_hz"] = cycles(bus, smap, args.seconds, 2)
        out["write_hz"] = writes(bus, smap, 500)
        with tempfile.TemporaryDirectory() as tmp:
            traj = load_joint_trajectory(
                trajectory(Path(tmp) / "t.csv", names, args.seconds, args.rate), names
            )
            log = PlayLog(Path(tmp) / "log.csv", smap)
            safety = load_description(None).servo_safety
            report = play(bus, smap, safety, traj, PlayOptions(rate=args.rate, ramp_speed=0.5), log)
            out["auto_rate_hz"] = bb.choose_rate(
                bus, smap, cfg["return_delay"], None, traj.rate
            ).rate
        out["play_hz"] = report.achieved_rate
        out["late_ms"] = report.late_ms
        out["bus_ms"] = report.cycle_ms
        bus.set_return_delay(smap.ids, 500e-6)
    out["limit"] = bus_limit(smap, cfg["return_delay"])
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="per measurement [s]")
    ap.add_argument("--rate", type=float, default=50.0, help="play rate to try [Hz]")
    ap.add_argument("--json", default=None, help="write the results here")
    args = ap.parse_args(argv)
    desc = load_description(None)
    smap = ServoMap.from_description(desc)
    configs = [
        {"realtime": rt, "return_delay": rd, "spin": spin}
        for rt in (False, True)
        for rd in (500e-6, 0.0)
        for spin in (False, True)
    ]
    results = []
    with EmulatorProcess() as emu:
        for cfg in configs:
            results.append(run_config(emu, smap, desc.joint_names, cfg, args))
            r = results[-1]
            lm, bm = r["late_ms"], r["bus_ms"]
            print(
                f"byte timing {'on ' if r['realtime'] else 'off'} | return delay "
                f"{r['return_delay'] * 1e6:3.0f} us | wait {'spin ' if r['spin'] else 'block'} | "
                f"cycle {r['cycle_hz']:6.1f} Hz (wire limit {r['limit']['cycle']:6.1f}; position "
                f"only {r['cycle_pos_hz']:6.1f}, limit {r['limit']['cycle_pos']:6.1f}) | "
                f"write-only {r['write_hz']:7.1f} Hz (limit {r['limit']['write']:6.1f}) | "
                f"play@{args.rate:g} {r['play_hz']:5.1f} Hz, late p50/p99/max "
                f"{lm['p50']:.2f}/{lm['p99']:.2f}/{lm['max']:.2f} ms, bus {bm['p50']:.2f} ms | "
                f"default rate {r['auto_rate_hz']:g} Hz",
                flush=True,
            )
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
