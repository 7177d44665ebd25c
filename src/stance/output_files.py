"""Output files that never destroy (the file half of :mod:`stance.outputs`'s rules).

Files (``model export -o FILE``, ``view --html``, the robot commands' logs and
conversions) go to a temporary file in the same folder, then ``os.replace``. A folder,
device, FIFO or socket is refused; an existing regular file is replaced only when stance
wrote it (``recognise``) or with ``--overwrite``. Refusals raise
:class:`~stance.errors.OutputError` (exit 2) before anything is written; a write that
fails midway raises :class:`~stance.errors.OutputWriteError` (exit 1), leaves no
temporary file and what was there untouched.
"""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from stance.errors import OutputError, OutputWriteError, hold_signals
from stance.outputs import _check_parent, _kind_of_node, _resolve, _umask, remove_stale

Recognise = Callable[[Path], bool]  # True: stance wrote that file (it may be replaced)


def check_output_file(
    path: str | os.PathLike[str],
    flag: str = "-o",
    *,
    overwrite: bool = False,
    recognise: Recognise | None = None,
) -> Path:
    """Validate an output file before any work: the resolved path, or OutputError (exit 2).

    Refuses a folder, a device, a FIFO or a socket; an existing regular file unless
    ``recognise(path)`` says stance wrote it or ``overwrite``; a missing or unwritable
    folder.
    """
    if str(path) == "":
        raise OutputError(f"{flag}: empty path; give a file name")
    target = _resolve(path, flag)
    if os.path.lexists(target):
        mode = os.stat(target).st_mode
        if not stat.S_ISREG(mode):
            raise OutputError(
                f"{flag} {path}: is {_kind_of_node(mode)}; give a regular file name "
                "(a new one, or one stance wrote)"
            )
        check_replace(target, f"{flag} {path}", overwrite, recognise)
    _check_parent(target, flag, str(path), create=False)
    return target


def check_replace(existing: Path, shown: str, overwrite: bool, recognise: Recognise | None) -> None:
    """The rule for an existing regular file: replaced only when ``recognise`` says stance
    wrote it, or with ``--overwrite``; else OutputError naming ``shown`` (flag and path)."""
    if overwrite or (recognise is not None and _safe_recognise(recognise, existing)):
        return
    raise OutputError(
        f"{shown}: exists and was not written by stance; add --overwrite to replace it, or "
        "choose another name"
    )


def _safe_recognise(recognise: Recognise, p: Path) -> bool:
    try:
        return bool(recognise(p))
    except (OSError, ValueError):
        return False


def starts_with(*prefixes: bytes, lines: int = 2, within: int = 4096) -> Recognise:
    """A ``recognise`` predicate: one of the file's first ``lines`` lines (in its first
    ``within`` bytes) starts with one of ``prefixes``, where stance puts its mark (after an
    XML declaration or a doctype). A file that merely quotes the mark further down (a page
    about stance, issue 23) is not stance's."""

    def recognise(p: Path) -> bool:
        with p.open("rb") as fh:
            head = fh.read(within)
        first = head.removeprefix(b"\xef\xbb\xbf").splitlines()[:lines]
        return any(line.lstrip().startswith(x) for line in first for x in prefixes)

    return recognise


@contextmanager
def atomic_file(
    path: str | os.PathLike[str],
    flag: str = "-o",
    *,
    overwrite: bool = False,
    recognise: Recognise | None = None,
) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically
    (``os.replace``), with the old file's permissions or those of a plain ``open()``; the
    replace rule (:func:`check_output_file`) is checked before and again at the end.

    Unlike :func:`atomic_folder`, a file is committed after a signal that the body
    survived (an interrupted play still writes its log of what was sent)."""
    target = check_output_file(path, flag, overwrite=overwrite, recognise=recognise)

    def recheck() -> None:
        check_output_file(path, flag, overwrite=overwrite, recognise=recognise)

    with replacing(target, flag, shown=path, recheck=recheck) as tmp:
        yield tmp


@contextmanager
def replacing(
    path: str | os.PathLike[str],
    flag: str = "-o",
    *,
    shown: str | os.PathLike[str] | None = None,
    recheck: Callable[[], None] | None = None,
) -> Iterator[Path]:
    """:func:`atomic_file` for a path its caller has checked by its own rule (the robot
    commands': :func:`stance.hardware.options.check_output_file`): a temporary file
    ``.NAME.tmp-PID-*`` beside it (one a killed process left is removed by the next
    writer, :func:`stance.outputs.remove_stale`), then ``os.replace``; a failed write
    (a full disk, ``ulimit -f``) is one line (:class:`OutputWriteError`) and leaves the
    previous file as it was."""
    target = Path(path)
    remove_stale(target.parent, target.name)
    tmp: Path | None = None
    try:
        with hold_signals():  # a signal now would leave the file behind
            fd, name = tempfile.mkstemp(
                dir=target.parent, prefix=f".{target.name}.tmp-{os.getpid()}-"
            )
            tmp = Path(name)
        os.close(fd)
        yield tmp
        if recheck is not None:
            recheck()
        try:
            mode = stat.S_IMODE(os.stat(target).st_mode)
        except FileNotFoundError:
            mode = 0o666 & ~_umask()
        os.chmod(tmp, mode)
        os.replace(tmp, target)
    except OSError as exc:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        raise OutputWriteError(
            f"{flag} {shown if shown is not None else path}: writing failed "
            f"({exc.strerror or exc}); nothing was replaced"
        ) from None
    except BaseException:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        raise


def write_text(
    path: str | os.PathLike[str],
    text: str,
    flag: str = "-o",
    *,
    overwrite: bool = False,
    recognise: Recognise | None = None,
) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through :func:`atomic_file`."""
    with atomic_file(path, flag, overwrite=overwrite, recognise=recognise) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)
