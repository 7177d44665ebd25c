"""Serve an emulated AX-12A bus on a pseudo-terminal, and drive it from tests.

The unmodified ``dynamixel_sdk.PortHandler`` opens the pty's slave path as if
it were ``/dev/ttyUSB0``. The server reads the master side.

Waking up on time. A process blocked in ``select`` on a virtual machine can
take milliseconds to wake, and an emulator that answers late looks like a
silent servo. Two remedies were measured on the project's 2-core VM while
other jobs loaded it (300 READs with 50 Hz-like idle gaps, see
``docs/hardware.md``): busy-polling the emulator *and* the SDK's spinning
client starve each other (p50 8 to 16 ms a READ), while blocking on both sides
answers in p50 0.08 ms, max 8.5 ms with two extra CPU hogs. So by default the
server blocks in ``select`` and wakes on the host's bytes, and the tolerance is
a stated timeout margin instead: :class:`stance.hardware.bus.Bus` waits
``PTY_MARGIN`` (50 ms) beyond the bus time on a pseudo-terminal. ``spin``
(``--spin-ms``) busy-polls for that long after each byte, for machines where
waking is the bottleneck. Replies scheduled by the byte timing (``realtime``)
are always waited for by spinning, so they leave on time.

Control channel (``--control``): one JSON object a line on stdin, one JSON
reply a line on stdout; the first line written is ``{"port": PATH}``. Ops:
``status``, ``log``, ``fault``, ``clear_faults``, ``reset``, ``set``, ``table``,
``realtime``, ``stop``. :class:`EmulatorProcess` is the Python side of it and
the test fixture.
"""

from __future__ import annotations

import argparse
import errno
import fcntl
import json
import math
import os
import pty
import select
import signal
import subprocess
import sys
import time
import tty
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from stance.errors import Terminated
from stance.hardware.emulator import AxBusModel, Fault, GoalRecord
from stance.hardware.servo_map import ServoMap
from stance.hardware.session import servo_description
from stance.hardware.twin_options import add_twin_arguments


def _nonblocking(fd: int) -> None:
    fcntl.fcntl(fd, fcntl.F_SETFL, fcntl.fcntl(fd, fcntl.F_GETFL) | os.O_NONBLOCK)


class PtyServer:
    """The emulated bus behind a pseudo-terminal."""

    def __init__(self, model: AxBusModel, *, spin: float = 0.0):
        self.model = model
        self.spin = spin  # [s] keep busy-polling this long after the last byte (0: never)
        self.master = -1
        self.port = ""
        self.plug()
        self.queue: list[tuple[float, bytes]] = []  # status packets not yet due
        self.last_rx = -1e9
        self.attached = False
        self.dropped = 0  # reply bytes the host's buffer had no room for
        self.stop_requested = False  # set by a control "stop" request
        self.idle = 0.05  # [s] the longest wait for a byte while a host is attached

    def plug(self) -> None:
        """A new pseudo-terminal (at start, and after an ``unplug`` fault on reset)."""
        self.master, slave = pty.openpty()
        self.port = os.ttyname(slave)
        tty.setraw(slave)  # raw before any host opens it; pyserial sets raw too
        os.close(slave)
        _nonblocking(self.master)

    def close(self) -> None:
        if self.master >= 0:
            os.close(self.master)
        self.master = -1

    def pump(self, now: float) -> None:
        """Read what the host sent, let the model answer, send what is due."""
        if self.model.unplugged or self.master < 0:  # the adapter is gone: its tty hangs up
            self.close()
            self.queue.clear()
            self.attached = False
            return
        try:
            data = os.read(self.master, 4096)
            self.attached = True
        except BlockingIOError:
            data, self.attached = b"", True
        except OSError as exc:  # EIO: no process has the slave open
            if exc.errno != errno.EIO:
                raise
            data, self.attached = b"", False
            self.queue.clear()
        if data:
            self.last_rx = now
            self.queue.extend(self.model.receive(data, now))
            self.queue.sort(key=lambda item: item[0])
        while self.queue and self.queue[0][0] <= now:
            self._send(self.queue.pop(0)[1])

    def _send(self, data: bytes) -> None:
        try:
            n = os.write(self.master, data)
        except OSError:
            n = 0
        self.dropped += len(data) - n

    def busy(self, now: float) -> bool:
        """Whether to keep polling without sleeping."""
        if self.queue:
            return True
        return self.attached and now - self.last_rx < self.spin

    def serve(self, should_stop: Callable[[], bool], control: ControlChannel | None = None) -> None:
        """Run until ``should_stop()``; with ``control``, answer its requests in between."""
        while not (self.stop_requested or should_stop()):
            now = time.monotonic()
            self.model.advance_to(now)  # the physics twin: its simulation to the bus time
            self.pump(now)
            if control is not None:
                control.poll(self)
            if self.busy(now) or self.model.behind:
                continue
            fds = [self.master] if self.attached and self.master >= 0 else []
            if control is not None:
                fds.append(control.fd_in)
            timeout = self.idle if self.attached or self.master < 0 else 0.002
            select.select(fds, [], [], timeout)


class ControlChannel:
    """JSON-lines requests on a file descriptor, replies on another."""

    def __init__(self, fd_in: int, fd_out: int):
        self.fd_in, self.fd_out = fd_in, fd_out
        _nonblocking(fd_in)
        self.pending = b""
        self.stopped = False

    def send(self, obj: dict[str, Any]) -> None:
        data = (json.dumps(obj) + "\n").encode()
        while data:
            try:
                data = data[os.write(self.fd_out, data) :]
            except BlockingIOError:
                select.select([], [self.fd_out], [], 0.1)

    def poll(self, server: PtyServer) -> None:
        try:
            chunk = os.read(self.fd_in, 65536)
        except BlockingIOError:
            return
        if not chunk:  # the controlling process went away
            self.stopped = True
            return
        self.pending += chunk
        while b"\n" in self.pending:
            line, self.pending = self.pending.split(b"\n", 1)
            try:
                self.send(handle_request(server, json.loads(line)))
            except Exception as exc:  # a bad request must not kill the bus
                self.send({"ok": False, "error": f"{type(exc).__name__}: {exc}"})
            if self.stopped:
                return


def handle_request(server: PtyServer, req: dict[str, Any]) -> dict[str, Any]:
    """Answer one control request (see the module docstring)."""
    model, now, op = server.model, time.monotonic(), req.get("op")
    twin = getattr(model, "twin", None)
    if op == "status":
        st = model.stats
        return {
            **({"twin": twin.timing(), "fell": twin.touch_other} if twin is not None else {}),
            "ok": True,
            "port": server.port,
            "goal_packets": st.goal_packets,
            "packets": st.packets,
            "checksum_errors": st.checksum_errors,
            "attached": server.attached,
            "dropped": server.dropped,
            "realtime": model.realtime,
        }
    if op == "log":
        return {
            "ok": True,
            "goals": [asdict(g) for g in model.goal_log],
            "faults": [{**asdict(r.fault), "t": r.t, "packet": r.packet} for r in model.fault_log],
        }
    if op == "fault":
        fault = Fault(
            kind=req["kind"],
            servo_id=int(req["id"]),
            after_goals=int(req.get("after_goals", 0)),
            delay=float(req.get("delay", 0.0)),
            value=float(req.get("value", 0.0)),
        )
        model.inject(fault, now)
        getattr(model, "refresh", lambda: None)()  # the twin reads its tables again
        return {"ok": True}
    if op == "clear_faults":
        model.clear_faults()
        getattr(model, "refresh", lambda: None)()  # the twin reads its tables again
        return {"ok": True}
    if op == "reset":
        model.reset(now)
        server.queue.clear()
        if server.master < 0:  # unplugged: plug a new adapter in
            server.plug()
        if "realtime" in req:
            model.realtime = bool(req["realtime"])
        return {"ok": True, "port": server.port}
    if op == "set":
        model.servo(int(req["id"])).set(req["field"], int(req["value"]))
        getattr(model, "refresh", lambda: None)()  # the twin reads its tables again
        return {"ok": True}
    if op == "table":
        s = model.servo(int(req["id"]))
        s.advance(now)
        return {"ok": True, "table": list(s.table)}
    if op == "realtime":
        model.realtime = bool(req["on"])
        return {"ok": True}
    if op == "stop":
        server.stop_requested = True
        return {"ok": True}
    own = getattr(model, "control", None)  # the physics twin's (push)
    reply = own(req, now) if own is not None else None
    return reply or {"ok": False, "error": f"unknown op {op!r}"}


# ----------------------------------------------------------------------------- client side


class EmulatorProcess:
    """An emulated bus in a child process, controlled over its stdin/stdout.

    A separate process, like a real bus: the host under test does not share a
    GIL with the servos. Usage::

        with EmulatorProcess(realtime=False) as emu:
            bus = PortHandler(emu.port) ...
            emu.inject("silent", 13, after_goals=20)
            goals = emu.goals()            # {id: [GoalRecord, ...]}
    """

    def __init__(
        self,
        robot: str | Path | None = None,
        *,
        realtime: bool = False,
        supply_voltage: float | None = None,
        spin: float = 0.0,
        extra: Sequence[str] = (),
        stop_timeout: float = 2.0,
    ):
        """``extra``: more options (``--physics``); ``stop_timeout`` [s]: :meth:`close`'s wait."""
        self.stop_timeout = stop_timeout
        cmd = [sys.executable, "-m", "stance.hardware.emulator_server", "--control", *extra]
        cmd += ["--spin-ms", str(spin * 1000.0)]
        if robot is not None:
            cmd += ["--robot", str(robot)]
        if realtime:
            cmd.append("--realtime")
        if supply_voltage is not None:
            cmd += ["--supply-voltage", str(supply_voltage)]
        self.proc = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1
        )
        first = self._readline()
        self.port: str = first["port"]

    def _readline(self) -> dict[str, Any]:
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"emulator exited (code {self.proc.poll()})")
        out: dict[str, Any] = json.loads(line)
        return out

    def request(self, op: str, **kw: Any) -> dict[str, Any]:
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps({"op": op, **kw}) + "\n")
        self.proc.stdin.flush()
        reply = self._readline()
        if not reply.get("ok"):
            raise RuntimeError(f"emulator: {reply.get('error')}")
        return reply

    # convenience
    def status(self) -> dict[str, Any]:
        return self.request("status")

    def reset(self, realtime: bool | None = None) -> None:
        kw = {} if realtime is None else {"realtime": realtime}
        self.port = self.request("reset", **kw)["port"]

    def inject(
        self,
        kind: str,
        servo_id: int,
        after_goals: int = 0,
        delay: float = 0.0,
        value: float = 0.0,
    ) -> None:
        """A fault of ``kind`` (see :mod:`stance.hardware.emulator`) on one servo."""
        self.request(
            "fault", kind=kind, id=servo_id, after_goals=after_goals, delay=delay, value=value
        )

    def set(self, servo_id: int, field: str, value: int) -> None:
        self.request("set", id=servo_id, field=field, value=value)

    def table(self, servo_id: int) -> list[int]:
        table: list[int] = self.request("table", id=servo_id)["table"]
        return table

    def goal_records(self) -> list[GoalRecord]:
        return [GoalRecord(**g) for g in self.request("log")["goals"]]

    def goals(self) -> dict[int, list[GoalRecord]]:
        """The goal positions each servo took, per ID, in arrival order."""
        out: dict[int, list[GoalRecord]] = {}
        for g in self.goal_records():
            out.setdefault(g.servo_id, []).append(g)
        return out

    def faults(self) -> list[dict[str, Any]]:
        faults: list[dict[str, Any]] = self.request("log")["faults"]
        return faults

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.request("stop")
            except (RuntimeError, BrokenPipeError, OSError):
                pass
            try:
                self.proc.wait(timeout=self.stop_timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for f in (self.proc.stdin, self.proc.stdout):
            if f is not None:
                f.close()

    def __enter__(self) -> EmulatorProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ----------------------------------------------------------------------------- command line


FAULT_HELP = (
    "KIND:ID[:VALUE][@AFTER_GOALS], KIND one of silent, corrupt[:N], drop[:N], overload, "
    "overheating, delay:MS, limp, block, load:FRACTION, temperature:C, voltage:V, "
    "reboot[:MS deaf], unplug, stuck[:TICK], sag:V_PER_S, heat:C_PER_S, wrong_id[:ID], "
    "late[:MS], garble[:N]"
)


def parse_fault(spec: str) -> Fault:
    """``KIND:ID[:VALUE][@AFTER_GOALS]``, e.g. ``silent:13@50``, ``delay:9:40``, ``corrupt:7:1``.

    VALUE: delay, late [ms]; reboot: how long it is deaf [ms]; corrupt and drop: how many
    replies (default all); load: signed fraction of full torque; temperature [deg C];
    voltage [V]; stuck: the tick it cannot pass; sag [V/s]; heat [deg C/s at full load];
    wrong_id: the ID its replies carry.
    """
    head, _, after = spec.partition("@")
    parts = head.split(":")
    try:
        if len(parts) > 3:
            raise ValueError("too many fields")
        kind, ident = parts[0], int(parts[1])
        value = float(parts[2]) if len(parts) > 2 else 0.0
        if not math.isfinite(value):
            raise ValueError(f"VALUE {parts[2]} is not finite")
        if kind in ("delay", "late", "reboot"):
            return Fault(kind, ident, int(after) if after else 0, delay=value / 1000.0)
        return Fault(kind, ident, int(after) if after else 0, value=value)
    except (IndexError, ValueError) as exc:
        why = str(exc).split("; valid:")[0]  # an unknown kind lists the kinds: once here
        raise ValueError(f"--fault {spec!r}: {why}; valid: {FAULT_HELP}") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", default=None, help="robot file (TOML); default: embedded")
    parser.add_argument(
        "--realtime",
        action="store_true",
        help="wait the real byte time of the baud rate and the servos' return delay",
    )
    parser.add_argument(
        "--supply-voltage", type=float, default=None, help="[V] default: the robot file's"
    )
    parser.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="KIND:ID[:MS][@N]",
        help=f"inject a fault: {FAULT_HELP} (after the N-th goal packet); repeatable",
    )
    parser.add_argument(
        "--spin-ms",
        type=float,
        default=0.0,
        help="busy-poll this long after each byte instead of blocking [ms] (default 0)",
    )
    parser.add_argument(
        "--control", action="store_true", help="JSON-lines control on stdin/stdout (for tests)"
    )
    add_twin_arguments(parser.add_argument_group("physics twin (stance.hardware.physics_twin)"))


def run(args: argparse.Namespace) -> int:
    """Serve until Ctrl-C (or a ``stop`` request with ``--control``)."""
    if args.physics:
        from stance.hardware.twin_log import run_twin

        return run_twin(args, sys.modules[__name__])
    if args.start_pose or args.stay or args.align or args.plan or args.push:
        raise ValueError("--start-pose, --stay, --align, --plan, --push: only with --physics")
    desc = servo_description(args.robot)
    smap = ServoMap.from_description(desc)
    assert desc.servo_bus is not None
    volts = args.supply_voltage if args.supply_voltage else desc.servo_bus.supply_voltage
    now = time.monotonic()
    model = AxBusModel.from_servo_map(smap, volts, realtime=args.realtime, now=now)
    for f in [parse_fault(s) for s in args.fault]:
        try:
            model.inject(f, now)
        except KeyError:
            raise ValueError(f"--fault: no servo with ID {f.servo_id} on this robot") from None
    server = PtyServer(model, spin=args.spin_ms / 1000.0)
    control = ControlChannel(sys.stdin.fileno(), sys.stdout.fileno()) if args.control else None
    if control is not None:
        control.send({"port": server.port})
    else:
        print(
            f"emulated {smap.model} bus: {len(model.servos)} servos (IDs "
            f"{', '.join(str(i) for i in sorted(smap.ids))}) on {server.port}",
            flush=True,
        )
        print(f"use: stance robot scan --port {server.port}   (Ctrl-C to stop)", flush=True)

    def stop() -> bool:
        return control is not None and control.stopped

    try:
        server.serve(stop, control)
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
    return 0


def _terminated(signum: int, frame: object) -> None:
    raise Terminated(signum)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stance.hardware.emulator_server")
    add_arguments(parser)
    args = parser.parse_args(argv)
    if args.control:  # the parent decides when we stop; Ctrl-C in its terminal is for it
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _terminated)
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
