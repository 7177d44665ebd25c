"""How a play stops: the stop policy, and signals turned into safe points.

``--on-stop`` chooses what happens when a play stops early, whatever the
reason (a servo fault, a watched bound, a late row, Ctrl-C, SIGTERM, SIGHUP):

* ``hold`` (default): the motion comes to rest along its own path over
  ``HOLD_DECEL`` (0.1 s: five rows at 50 Hz; a joint at 3 rad/s travels
  0.15 rad more instead of stopping dead), then every servo holds with torque on;
* ``decelerate[=T]``: the same over ``T`` seconds (default ``DECELERATE_TIME``,
  0.5 s), for fast motions;
* ``relax-after=S``: ``hold``, then torque off on every servo after ``S``
  seconds (to lower a robot held by hand, or to cool servos).

The stop goals follow the checked path (:func:`stance.hardware.schedule.decelerate`);
a servo that faulted gets no goal after its fault. After a *fault* (not a signal)
the end state is fixed (:meth:`stance.hardware.player.Player.fault_end`): the
faulted servo torque-off at once, the others held and watched for
``player.FAULT_HOLD`` (1 s; ``relax-after=S``: S), then torque off on every servo. The log is written in every
case. A second signal during the stop abandons it at the next safe point
(nothing more is sent). Signal handlers only set flags, checked before every
packet that moves a servo, so a goal is never on the bus without being in the log.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

from stance.errors import HardwareError, OptionError

HOLD_DECEL = 0.1  # [s] deceleration of the default policy
DECELERATE_TIME = 0.5  # [s] default of decelerate
MAX_DECEL = 2.0  # [s]
MAX_RELAX_AFTER = 60.0  # [s]
STOP_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")
POLICIES = "hold, decelerate[=T] (T in 0..2 s), relax-after=S (S in 0..60 s)"


@dataclass(frozen=True)
class StopPolicy:
    name: str  # "hold", "decelerate" or "relax-after"
    decel: float  # [s] deceleration along the path
    relax_after: float | None = None  # [s] torque off this long after the stop

    def describe(self) -> str:
        text = f"{self.name} (decelerate {self.decel:g} s"
        if self.relax_after is not None:
            text += f", torque off after {self.relax_after:g} s"
        return text + ")"


def parse_on_stop(text: str) -> StopPolicy:
    """``hold`` | ``decelerate[=T]`` | ``relax-after=S``; anything else is an OptionError."""
    name, _, value = text.partition("=")

    def seconds(top: float) -> float:
        try:
            v = float(value)
        except ValueError:
            v = math.nan
        if not (math.isfinite(v) and 0 <= v <= top):
            raise OptionError(f"--on-stop {text!r}: {value!r} is not a time in 0..{top:g} s")
        return v

    if name == "hold" and not value:
        return StopPolicy("hold", HOLD_DECEL)
    if name == "decelerate":
        return StopPolicy("decelerate", seconds(MAX_DECEL) if value else DECELERATE_TIME)
    if name == "relax-after" and value:
        return StopPolicy("relax-after", HOLD_DECEL, seconds(MAX_RELAX_AFTER))
    raise OptionError(f"--on-stop {text!r}: valid: {POLICIES}")


class Interrupted(HardwareError):
    """Ctrl-C, SIGTERM or SIGHUP during a motion; exits 128 + the signal's number, as every
    command does (130 Ctrl-C, 143 SIGTERM, 129 SIGHUP)."""

    def __init__(self, signame: str, message: str):
        super().__init__(message)
        self.signame = signame
        sig = getattr(signal, signame, signal.SIGINT)
        self.exit_code = 128 + int(sig)


class SignalFlag:
    """The stop signals, each turned into a flag checked at safe points."""

    def __init__(self) -> None:
        self.signame: str | None = None
        self.abandon = False  # a second signal: stop sending at once
        self.continued: float | None = None  # [s] time.monotonic() of the last SIGCONT

    def check(self) -> None:
        """Raise KeyboardInterrupt at a safe point if a signal came."""
        if self.signame is not None:
            raise KeyboardInterrupt


@contextmanager
def deferred_signals(flag: SignalFlag) -> Iterator[SignalFlag]:
    """While moving, SIGINT/SIGTERM/SIGHUP only set ``flag`` (a second one ``abandon``).

    Outside the main thread (library use from a thread) nothing is installed.
    """
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum: int, frame: object) -> None:
        if flag.signame is not None:
            flag.abandon = True
        else:
            flag.signame = signal.Signals(signum).name

    def continued(signum: int, frame: object) -> None:  # after Ctrl-Z / SIGSTOP: a late row
        flag.continued = time.monotonic()  # names it

    previous = {}
    for name in STOP_SIGNALS:
        sig = getattr(signal, name, None)
        if sig is not None:
            previous[sig] = signal.signal(sig, handler)
    if hasattr(signal, "SIGCONT"):
        previous[signal.SIGCONT] = signal.signal(signal.SIGCONT, continued)
    try:
        yield flag
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
