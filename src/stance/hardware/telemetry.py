"""The play log: one CSV row per cycle, streamed while playing, and a JSON summary.

Columns: ``t`` [s] from the first streamed row's deadline (before it: from the
first write), ``phase`` (``start``, ``ramp``, ``settle``, ``play``, ``stop``,
``hold``, ``relax``), ``row`` (index in the phase's schedule, -1 when nothing
was sent), ``late_ms`` (send time after the deadline), then per servo joint:
``goal_J`` (tick sent; empty if none), ``present_J`` (tick read back),
``load_J`` (signed fraction of full torque, + = CCW), ``voltage_J`` [V],
``temperature_J`` [deg C] (empty where that servo was not read in that cycle).

The rows go to a temporary file beside ``PATH`` (``.NAME.tmp-*``), each
flushed to the kernel as soon as its reads are in (``FLUSH_ROWS`` = 1; one
write a cycle), and replace ``PATH`` when the play ends, however it
ends (fault, Ctrl-C, SIGTERM, SIGHUP): a previous log is never half
overwritten. Only a SIGKILL leaves the temporary file, holding every row up
to then. ``PATH.json`` (written the same way) has the summary: rates, timing,
the watch plan, the health table, the stop, and the servo map, so the ticks
can be turned back into radians (``stance compare`` does).
"""

from __future__ import annotations

import csv
import json
import os
import tempfile
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from stance.errors import OptionError
from stance.hardware.options import check_output_file
from stance.hardware.servo_map import ServoMap
from stance.hardware.watch import Sample
from stance.output_files import replacing
from stance.outputs import remove_stale

FLUSH_ROWS = 1  # every row reaches the file at once: a SIGKILL loses none before it
QUANTITIES = ("goal", "present", "load", "voltage", "temperature")


def columns(smap: ServoMap) -> list[str]:
    names = [c.joint for c in smap.channels]
    return ["t", "phase", "row", "late_ms"] + [f"{q}_{n}" for q in QUANTITIES for n in names]


def is_play_log(p: Path) -> bool:
    """A play or goto log stance wrote: its header (:func:`columns`)."""
    with p.open("rb") as fh:
        return fh.readline(4096).startswith(b"t,phase,row,late_ms,")


def is_play_summary(p: Path) -> bool:
    """The summary stance writes beside a log: a JSON object naming its log and rows."""
    if p.stat().st_size > 16 << 20:  # [bytes] a summary is kilobytes
        return False
    doc = json.loads(p.read_text(encoding="utf-8"))
    return isinstance(doc, dict) and {"log", "log_rows"} <= doc.keys()


def check_log_paths(
    path: str | Path, overwrite: bool = False, inputs: Sequence[str | Path] = ()
) -> tuple[Path, Path]:
    """The log and its summary beside it (``.json``), checked before anything moves: each
    is new, a previous log of stance's, or replaced with ``--overwrite``; never an input."""
    log = check_output_file(path, "--log", overwrite=overwrite, recognise=is_play_log,
                            inputs=inputs)  # fmt: skip
    if log.suffix == ".json":
        raise OptionError(
            f"--log {log}: the summary goes beside the log as .json (valid: a .csv name)"
        )
    summary = check_output_file(log.with_suffix(".json"), "--log", overwrite=overwrite,
                                recognise=is_play_summary, inputs=inputs)  # fmt: skip
    return log, summary


class PlayLog:
    """What was sent and read back, cycle by cycle (see the module docstring)."""

    def __init__(
        self,
        path: str | Path,
        smap: ServoMap,
        overwrite: bool = False,
        inputs: Sequence[str | Path] = (),
    ):
        self.path, self.summary_path = check_log_paths(path, overwrite, inputs)
        self.smap = smap
        self.index = {c.id: j for j, c in enumerate(smap.channels)}
        remove_stale(self.path.parent, self.path.name)  # what a killed play left
        prefix = f".{self.path.name}.tmp-{os.getpid()}-"  # remove_stale's name for it
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=prefix)
        self.tmp = Path(tmp)
        self.fh: TextIO | None = os.fdopen(fd, "w", newline="")
        self.writer = csv.writer(self.fh)
        self.writer.writerow(columns(smap))
        self.fh.flush()
        self.t0 = 0.0  # [s] time.monotonic() the t column counts from
        self.pending: list[object] | None = None
        self.rows = 0

    def row(
        self, now: float, phase: str, row: int, late: float, goals: dict[int, int] | None
    ) -> None:
        """Start the row of a cycle (the previous one is written out)."""
        self.commit()
        m = len(self.smap.channels)
        g: list[object] = [""] * m
        for sid, tick in (goals or {}).items():
            g[self.index[sid]] = int(tick)
        self.pending = [f"{now - self.t0:.6f}", phase, row, f"{late * 1e3:.3f}", *g]
        self.pending += [""] * (4 * m)

    def read_back(self, samples: dict[int, Sample]) -> None:
        """Fill in what the cycle's reads returned."""
        if self.pending is None:
            return
        m = len(self.smap.channels)
        for sid, s in samples.items():
            j = 4 + self.index[sid]
            self.pending[j + m] = s.position
            self.pending[j + 2 * m] = f"{s.load:+.3f}"
            self.pending[j + 3 * m] = f"{s.voltage:.1f}"
            self.pending[j + 4 * m] = s.temperature
        self.commit()  # the row is complete: on disk now, not at the next cycle

    def commit(self) -> None:
        if self.pending is None or self.fh is None:
            return
        self.writer.writerow(self.pending)
        self.pending = None
        self.rows += 1
        if self.rows % FLUSH_ROWS == 0:
            self.fh.flush()

    def close(self, summary: dict[str, Any]) -> None:
        """Write the last row, move the CSV into place, write the summary beside it."""
        self.commit()
        if self.fh is None:
            return
        self.fh.close()
        self.fh = None
        os.chmod(self.tmp, 0o644)
        os.replace(self.tmp, self.path)
        write_json(self.summary_path, {**summary, "log": str(self.path), "log_rows": self.rows})

    def discard(self) -> None:
        """Nothing happened: remove the temporary file, leave any previous log as it was."""
        if self.fh is not None:
            self.fh.close()
            self.fh = None
        self.tmp.unlink(missing_ok=True)


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float) and x != x:
        return None
    raise TypeError(f"not JSON: {type(x).__name__}")


def write_json(path: Path, doc: dict[str, Any]) -> None:
    """``doc`` as JSON at ``path``, via a temporary file in the same folder."""
    text = json.dumps(doc, indent=2, default=_jsonable) + "\n"
    with replacing(path, "--log") as tmp:
        tmp.write_text(text, encoding="utf-8")


def servo_map_summary(smap: ServoMap) -> list[dict[str, object]]:
    """The servo map as the summary stores it (ticks -> rad: sign x (tick - zero) x resolution)."""
    return [
        {
            "joint": c.joint,
            "id": c.id,
            "zero": c.zero,
            "sign": c.sign,
            "resolution": smap.resolution,
        }
        for c in smap.channels
    ]


@dataclass
class PlayReport:
    """The outcome of a play: rate and timing, final error, the fault and the stop if any."""

    rows: int = 0  # streamed rows sent
    ramp_rows: int = 0
    rate: float = 0.0  # [Hz] played
    rate_source: str = ""
    achieved_rate: float = 0.0  # [Hz]
    late_ms: dict[str, float] = field(default_factory=dict)  # p50, p99, max of send lateness
    cycle_ms: dict[str, float] = field(default_factory=dict)  # bus time per cycle
    watch: str = ""
    final_error: float | None = None  # [rad] max |present - last goal| after the hold
    fault: dict[str, object] | None = None
    stop: dict[str, object] | None = None
    retried_reads: list[str] = field(default_factory=list)
    speed_reset: bool = False
    t0: float = 0.0  # [s] time.monotonic() at row 0's deadline
    warnings: list[str] = field(default_factory=list)
    health: list[dict[str, object]] = field(default_factory=list)
    servo_settings: dict[str, int] | None = None  # what the file asked for and was written


def stats(values: list[float]) -> dict[str, float]:
    if not values:
        return {}
    a = np.array(values) * 1e3
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "max": a.max()}


def summary(
    port: str, smap: ServoMap, report: PlayReport, speed_scale: float, on_stop: str
) -> dict[str, Any]:
    """The JSON summary beside the log."""
    return {
        "robot": smap.robot,
        "port": port,
        **asdict(report),
        "speed_scale": speed_scale,
        "on_stop": on_stop,
        "servos": servo_map_summary(smap),
    }
