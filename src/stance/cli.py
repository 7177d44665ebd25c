"""The ``stance`` command line.

Each command group lives beside the code it drives and registers itself here
with a ``register(subparsers)`` function that sets ``func`` on its parser.
Errors raised on purpose (:class:`StanceError`) are printed as one line, with
the error's exit code (:data:`EXIT_CODES`, shown in every command's ``--help``).
Anything else is a bug in stance and keeps its traceback.

SIGTERM and SIGHUP unwind like Ctrl-C (:class:`~stance.errors.Terminated` is a
``KeyboardInterrupt``), so every temporary output is removed on the way out.
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import textwrap
import threading
from collections.abc import Iterator, Sequence
from typing import Any, NoReturn

from stance.errors import (
    StanceError,
    Terminated,
    clear_signals,
    defer_signal,
    note_signal,
    pending_signal,
    signals_held,
)

EXIT_CODES = (
    "exit codes: 0 done; 1 the run failed (divergence, servo fault, bus too slow); "
    "2 the input or the command line is wrong (nothing was written); "
    "130 interrupted (Ctrl-C); 143 terminated (SIGTERM); 129 hung up (SIGHUP). "
    "Interrupted runs leave no partial output."
)


def _model_show(args: argparse.Namespace) -> int:
    from stance.model.show import show

    return show(args)


class _Parser(argparse.ArgumentParser):
    """Command-line mistakes are one line, like every other bad input (exit 2)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="stance",
        description="Double-support phase of biped robots: model, control, dynamics, ZMP, servos.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    model = sub.add_parser("model", help="inspect and export robot descriptions")
    msub = model.add_subparsers(dest="model_command", metavar="ACTION")
    msub.required = True
    show = msub.add_parser(
        "show", help="print the joint table, masses, feet, legs and the robot's posture"
    )
    show.add_argument(
        "robot",
        nargs="?",
        default=None,
        help="robot file (TOML: a GRyMA table or a URDF's); default: the embedded Bioloid",
    )
    show.set_defaults(func=_model_show)
    _register_optional(msub, "stance.model.export")

    for module in (
        "stance.checks",
        "stance.sim_cli",
        "stance.walk_cli",
        "stance.sweep",
        "stance.tune.cli",
        "stance.hardware.cli",
        "stance.report.compare",
        "stance.view.cli",
        "stance.bench_cli",
    ):
        _register_optional(sub, module)
    _add_epilog(parser)
    return parser


def _add_epilog(parser: argparse.ArgumentParser) -> None:
    """The exit-code contract at the end of every command's --help."""
    text = EXIT_CODES
    formatter = parser.formatter_class
    if isinstance(formatter, type) and issubclass(formatter, argparse.RawDescriptionHelpFormatter):
        text = textwrap.fill(text, 78)  # raw formatters print the epilog as it is
    if not (parser.epilog and "exit codes:" in parser.epilog):  # its own (robot ...) once
        parser.epilog = f"{parser.epilog}\n\n{text}" if parser.epilog else text
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in dict.fromkeys(action.choices.values()):  # aliases share a parser
                _add_epilog(sub)


def _register_optional(sub: argparse._SubParsersAction, module: str) -> None:
    """Let a module add its commands; modules not written yet are simply absent."""
    import importlib

    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name is None or not (module == exc.name or module.startswith(exc.name + ".")):
            raise  # a real missing dependency inside the module: let it show
        return
    mod.register(sub)


def one_line(text: str) -> str:
    """``text`` with newlines and other control characters escaped: one terminal line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def _on_signal(signum: int, frame: object) -> None:
    note_signal(signum)
    if signum != signal.SIGINT:
        for sig in _SIGNALS:  # a second SIGTERM or SIGHUP must not interrupt the clean-up
            signal.signal(sig, signal.SIG_IGN)
    if signals_held():  # raised when the hold ends (stance.errors.hold_signals)
        defer_signal(signum)
        return
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise Terminated(signum)


_SIGNALS = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n))


@contextlib.contextmanager
def _signals_unwind() -> Iterator[None]:
    """While a command runs, SIGTERM and SIGHUP raise Terminated and SIGINT raises
    KeyboardInterrupt, each noted (:func:`stance.errors.pending_signal`); the previous
    handlers come back afterwards."""
    clear_signals()
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.signal(sig, _on_signal) for sig in (signal.SIGINT, *_SIGNALS)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


class _StdoutGuard:
    """Standard output while a command runs, noting the error a write to it raised (so
    that a full device there is told from a file's failure)."""

    failed: OSError | None = None

    def __init__(self, stream: Any):
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except OSError as exc:
            _StdoutGuard.failed = exc
            raise

    def flush(self) -> None:
        try:
            self._stream.flush()
        except OSError as exc:
            _StdoutGuard.failed = exc
            raise

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


@contextlib.contextmanager
def _guarded_stdout() -> Iterator[None]:
    _StdoutGuard.failed = None
    real = sys.stdout
    sys.stdout = _StdoutGuard(real)  # type: ignore[assignment]
    try:
        yield
        sys.stdout.flush()  # a full device shows here at the latest, inside the guard
    finally:
        sys.stdout = real


def _output_failed(exc: OSError) -> int:
    """Standard output could not be written (a full device, a lost terminal): one line on
    standard error, exit 1, and no second failure at Python's own final flush."""
    print(f"stance: error: writing the output failed ({exc.strerror}); what the command "
          "wrote to files stands", file=sys.stderr)  # fmt: skip
    _stdout_to_devnull()
    return 1


def _stdout_to_devnull() -> None:
    """Python's final flush of a standard output that failed must not fail again."""
    import os

    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


def _signalled(signum: int) -> int:
    if signum == signal.SIGINT:
        print("stance: interrupted", file=sys.stderr)
        return 130
    name = signal.Signals(signum).name
    print(f"stance: terminated by {name}; no partial output left", file=sys.stderr)
    return 128 + signum


def main(argv: Sequence[str] | None = None) -> int:
    try:  # the subcommands' imports: a second or so in which a signal is only an interruption
        with _signals_unwind():
            parser = build_parser()
            args = parser.parse_args(argv)
    except KeyboardInterrupt as exc:  # Terminated too
        return _signalled(exc.signum if isinstance(exc, Terminated) else signal.SIGINT)
    try:
        return _run(args)
    finally:
        # the signals noted while the command ran are its exit code now: none is left to
        # stop what the caller does next (an output committed after main returned, in a
        # process that runs commands in turn, such as a test session)
        clear_signals()


def _run(args: argparse.Namespace) -> int:
    try:
        with _signals_unwind(), _guarded_stdout():
            rc = int(args.func(args) or 0)
    except StanceError as exc:
        sig = pending_signal()
        if sig is not None:
            return _signalled(sig)
        print(f"stance: error: {one_line(str(exc))}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt as exc:  # Terminated too
        return _signalled(exc.signum if isinstance(exc, Terminated) else signal.SIGINT)
    except BrokenPipeError:  # e.g. `stance robot scan | head`: the reader left, not an error
        _stdout_to_devnull()
        return 0
    except OSError as exc:
        if exc is _StdoutGuard.failed:  # standard output on a full device (`> /dev/full`)
            return _output_failed(exc)
        raise  # a file's error is its writer's to word (OutputWriteError); else a bug
    except Exception:
        sig = pending_signal()
        if sig is None:
            raise  # a bug in stance: keep its traceback
        return _signalled(sig)  # what a library made of the signal's exception
    sig = pending_signal()
    if sig is not None and sig in _SIGNALS:  # a swallowed SIGTERM or SIGHUP still ends it
        return _signalled(sig)
    return rc  # a command that handles Ctrl-C itself (robot emulate) chose its exit code


def entry() -> NoReturn:
    """The ``stance`` console script and ``python -m stance.cli``: :func:`main`'s code as the
    exit status. A command ended by a signal (its one line printed, its temporaries removed)
    exits at once, after flushing the standard streams (``os._exit``), without the
    interpreter's own exit: with it, about 1 run in 10 with Ctrl-C 0.1-0.4 s into the
    command's imports ended killed by SIGINT (exit -2) after the line and exit code 130 had
    been reached (measured in tests/test_signals.py; the cause inside the interpreter's exit
    is not established: CPython re-raises SIGINT at exit when it believes a KeyboardInterrupt
    went unhandled)."""
    rc = main()
    if rc in (128 + signal.SIGINT, *(128 + s for s in _SIGNALS)):
        import os

        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        os._exit(rc)
    sys.exit(rc)


if __name__ == "__main__":
    entry()
