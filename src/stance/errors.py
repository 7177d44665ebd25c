"""One exception tree for stance.

Every message is one line that names the file (or object), the field and what
would be valid. The CLI prints ``str(error)`` and exits with ``error.exit_code``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator


class StanceError(Exception):
    """Base of every error stance raises on purpose."""

    exit_code = 2


class DescriptionError(StanceError):
    """A robot description file is malformed or physically invalid."""


class ScenarioError(StanceError):
    """A scenario file or override is malformed or out of range."""


class KinematicsError(StanceError):
    """A kinematic quantity is undefined (e.g. RPY at pitch = +-pi/2)."""


class SimulationError(StanceError):
    """A simulation diverged or violated its constraints beyond a threshold."""

    exit_code = 1


class HardwareError(StanceError):
    """The servo bus or a servo failed (missing port, silent servo, error bit)."""

    exit_code = 1


class TrajectoryFileError(StanceError):
    """A joint-trajectory file is malformed or unsafe to play."""


class OutputError(StanceError):
    """An output place is unsafe or impossible (a foreign folder, a directory given as a
    file, a device, an unwritable folder): refused before anything is written."""


class OutputWriteError(StanceError):
    """Writing an output failed midway (disk full, I/O error); nothing was replaced."""

    exit_code = 1


class BudgetError(StanceError):
    """A command would run or allocate more than its stated cap (steps, grid points)."""


class Terminated(KeyboardInterrupt):  # noqa: N818 (a signal, like KeyboardInterrupt)
    """SIGTERM or SIGHUP arrived: unwinds exactly like Ctrl-C (it is a KeyboardInterrupt,
    so every handler of Ctrl-C handles it too) and temporary outputs are removed; the CLI
    exits with 128 + signum."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


# The signals the CLI received while a command ran (SIGINT, SIGTERM, SIGHUP). Library code
# may turn the exception a signal raised into another one (numpy closing a half-written
# .npz raises ValueError); outputs refuse to commit and the CLI reports the signal
# whatever exception finally arrives.
_PENDING: list[int] = []


def note_signal(signum: int) -> None:
    _PENDING.append(signum)


def pending_signal() -> int | None:
    """The first signal received since :func:`clear_signals`, or None."""
    return _PENDING[0] if _PENDING else None


def clear_signals() -> None:
    _PENDING.clear()
    _DEFERRED.clear()


def raise_if_signalled() -> None:
    """Raise the exception of a signal received earlier (an output must not be committed
    after one, even when a library swallowed the exception it raised)."""
    sig = pending_signal()
    if sig is not None:
        raise KeyboardInterrupt if sig == 2 else Terminated(sig)


class PortError(StanceError):
    """A serial port that does not exist or is not a serial device (bad input, exit 2)."""


class HealthError(HardwareError):
    """A servo is not fit to move (limp, wheel mode, narrow limits, hot, low supply, ...)."""


class PoseFileError(StanceError):
    """A pose file (``stance robot teach`` / ``goto``) is malformed or names unknown joints."""


class MotionFileError(StanceError):
    """A RoboPlus ``.mtn`` motion file is malformed or does not fit the robot file."""


class OptionError(StanceError):
    """A command-line option is out of range or over a stated budget (exit 2)."""


@contextlib.contextmanager
def hold_signals() -> Iterator[None]:
    """Hold SIGINT, SIGTERM and SIGHUP (raised when the hold ends): for the few statements
    that must not be cut apart (creating a temporary folder and taking note of it).

    A signal mask cannot do this: the kernel delivers a process's signal to any thread that
    does not block it (OpenBLAS's workers among them) and Python then runs the handler in
    the main thread all the same. So the CLI's handler (:func:`stance.cli._on_signal`) asks
    :func:`signals_held`: while held it only notes the signal, and the hold's end raises it."""
    _HOLDS.append(1)
    try:
        yield
    finally:
        _HOLDS.pop()
        if not _HOLDS and _DEFERRED:
            sig = _DEFERRED[0]
            _DEFERRED.clear()
            raise KeyboardInterrupt if sig == 2 else Terminated(sig)


_HOLDS: list[int] = []  # one entry per hold_signals() open in this process
_DEFERRED: list[int] = []  # signals that arrived while held


def signals_held() -> bool:
    return bool(_HOLDS)


def defer_signal(signum: int) -> None:
    """A signal that arrived while held: raised when the hold ends."""
    _DEFERRED.append(signum)


class ClusterError(StanceError):
    """A Dask cluster could not be started or reached, or its workers cannot run stance."""

    exit_code = 1
