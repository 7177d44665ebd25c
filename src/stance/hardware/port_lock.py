"""One program drives a bus: the port's exclusive lock, and the failures of a port.

``lock_port`` takes an exclusive ``flock`` on the opened device (what pyserial's
``exclusive=True`` takes; every stance command respects it), then TIOCEXCL, so that
other programs' opens fail with EBUSY (root's excepted). A second user is refused
in one line naming the holders, found in ``/proc`` (Linux).
"""

from __future__ import annotations

import fcntl
import os
import termios
from pathlib import Path
from typing import Any

from stance.errors import HardwareError


class PortGone(HardwareError):
    """The serial device itself failed (unplugged adapter, lost power): nothing more can be
    sent or read."""


class PortBusy(HardwareError):
    """Another program holds the port (its exclusive lock)."""


def port_users(device: str) -> str:
    """The processes that have ``device`` open, as 'pid N: command', from /proc (Linux)."""
    found = []
    for entry in Path("/proc").glob("[0-9]*"):
        try:
            if not any(os.readlink(fd) == device for fd in (entry / "fd").iterdir()):
                continue
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode().strip()
        except OSError:
            continue
        found.append(f"pid {entry.name}: {cmd[:80]}" if cmd else f"pid {entry.name}")
    return "; ".join(found) or "its pid is not known"


def strerror(exc: BaseException) -> str:
    args = exc.args
    if len(args) == 2 and isinstance(args[0], int):  # termios.error, OSError: (errno, text)
        return f"{args[1]}, errno {args[0]}"
    return str(exc) or type(exc).__name__


def lock_port(port: Any, path: str, device: str) -> None:
    """Lock the SDK port just opened (closing it and raising PortBusy if another holds it)."""
    fd = port.ser.fileno()
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        port.closePort()
        raise PortBusy(
            f"port {path}: in use by another program ({port_users(device)}); "
            "one program drives a bus at a time: wait for it to end or stop it"
        ) from None
    try:
        fcntl.ioctl(fd, termios.TIOCEXCL)
    except OSError:  # not a tty: the lock alone
        pass
