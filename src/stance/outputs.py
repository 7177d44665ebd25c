"""Outputs that never destroy: run folders and files, written atomically, refused when unsafe.

Run folders (``simulate``, ``walk``, ``sweep``, ``compare --out``) are written into a temporary
sibling ``.NAME.tmp-PID-XXXX`` and swapped in at the end (``renameat2(RENAME_EXCHANGE)``
on Linux, else two renames). Each carries the marker ``.stance-run`` (JSON: kind,
version, time, pid, host, the files stance wrote). An existing folder is used when
empty, replaced when it is a previous run of the same kind holding only the files its
marker lists, replaced when it is a run of another kind only with ``--overwrite``, and
refused otherwise (a folder with any file stance did not write is never replaced). Runs
of earlier versions (no marker) count when they hold only :data:`LEGACY_FILES`. The
root, the home folder, the current folder and the folders above it are refused. A
temporary sibling left by a SIGKILL is removed by the next run into the same place when
its marker names this host and a process that no longer exists.

Files (``model export -o FILE``, the play log): :mod:`stance.output_files`, by the same
rules.

Refusals raise :class:`~stance.errors.OutputError` (exit 2) before anything is written;
a write that fails midway raises :class:`~stance.errors.OutputWriteError` (exit 1) and
leaves what was there untouched.
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import json
import os
import re
import shutil
import socket
import stat
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from stance import __version__
from stance.errors import OutputError, OutputWriteError, hold_signals, raise_if_signalled

MARKER = ".stance-run"
# Files stance wrote before the marker existed: (files that must be there, all allowed).
LEGACY_FILES: dict[str, tuple[frozenset[str], frozenset[str]]] = {
    "simulate": (
        frozenset({"summary.json"}),
        frozenset(
            {
                "summary.json",
                "log.npz",
                "joint_trajectory.csv",
                *(f"{n}.png" for n in ("views", "zmp", "tracking", "forces")),
                "motion.gif",
            }
        ),
    ),
    "sweep": (frozenset({"sweep.csv"}), frozenset({"sweep.csv", "sweep.png"})),
    "compare": (frozenset({"compare.json"}), frozenset({"compare.json", "compare.png"})),
}


# ----------------------------------------------------------------------------- places


def _protected(p: Path) -> str | None:
    """Why ``p`` (resolved) must never be replaced, or None."""
    if p == Path(p.anchor):
        return "the root folder"
    try:
        if p == Path.home().resolve():
            return "your home folder"
    except (RuntimeError, KeyError, OSError):
        pass
    cwd = Path.cwd().resolve()
    if p == cwd:
        return "the current folder"
    if p in cwd.parents:
        return "a folder above the current folder"
    return None


_NODES = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISCHR, "a device"),
    (stat.S_ISBLK, "a device"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISREG, "a file"),
)


def _kind_of_node(mode: int) -> str:
    return next((what for test, what in _NODES if test(mode)), "not a regular file")


def _resolve(path: str | os.PathLike[str], flag: str) -> Path:
    p = Path(path)
    if str(path) == "":
        p = Path(".")
    if p.is_symlink() and not p.exists():
        raise OutputError(f"{flag} {path}: a symbolic link to a missing place; give a real path")
    try:
        return p.resolve()
    except (OSError, RuntimeError) as exc:  # a symlink loop, an unreadable folder
        raise OutputError(f"{flag} {path}: cannot resolve it ({exc}); give another path") from None


def _check_parent(target: Path, flag: str, shown: str, create: bool) -> None:
    """The folder that will hold ``target`` exists (or can be made) and is writable."""
    folder = target.parent
    while not os.path.lexists(folder):
        if not create:
            raise OutputError(
                f"{flag} {shown}: folder {folder} does not exist (valid: a file in an "
                "existing folder)"
            )
        folder = folder.parent
    if not folder.is_dir():
        raise OutputError(f"{flag} {shown}: {folder} is a file, not a folder; choose another path")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(f"{flag} {shown}: cannot write in {folder} (permission denied)")


# ----------------------------------------------------------------------------- markers


def _host() -> str:
    return socket.gethostname()


def read_marker(folder: Path) -> dict[str, Any] | None:
    """The marker of a stance run folder, or None when absent or not stance's."""
    p = folder / MARKER
    try:
        if not p.is_file() or p.stat().st_size > 1 << 20:
            return None
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not (
        isinstance(doc, dict)
        and doc.get("stance") == "run"
        and isinstance(doc.get("kind"), str)
        and isinstance(doc.get("files"), list)
        and all(isinstance(f, str) for f in doc["files"])
    ):
        return None
    return doc


def _write_marker(folder: Path, kind: str, files: list[str], complete: bool) -> None:
    doc = {
        "stance": "run",
        "kind": kind,
        "version": __version__,
        "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "pid": os.getpid(),
        "host": _host(),
        "complete": complete,
        "files": files,
    }
    (folder / MARKER).write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")


def _few(names: list[str], n: int = 3) -> str:
    shown = ", ".join(repr(x) for x in names[:n])
    return shown + (f" and {len(names) - n} more" if len(names) > n else "")


def classify_folder(folder: Path, kind: str) -> tuple[str, str]:
    """('empty' | 'same' | 'other' | 'foreign', detail) for an existing folder."""
    try:
        entries = list(os.scandir(folder))
    except OSError as exc:
        return "foreign", f"cannot be listed ({exc.strerror})"
    names = {e.name for e in entries}
    if not names:
        return "empty", ""
    not_plain = sorted(e.name for e in entries if not e.is_file(follow_symlinks=False))
    marker = read_marker(folder)
    if marker is not None:
        extra = sorted(names - set(marker["files"]) - {MARKER})
        if extra:
            return "foreign", f"holds files stance did not write ({_few(extra)})"
        if not_plain:
            return "foreign", f"holds {_few(not_plain)}, not written by stance"
        return ("same" if marker["kind"] == kind else "other"), marker["kind"]
    for k, (required, allowed) in LEGACY_FILES.items():
        if required <= names <= allowed and not not_plain:
            return ("same" if k == kind else "other"), k
    return "foreign", f"is not a stance run (no {MARKER} marker; it holds {_few(sorted(names))})"


# ----------------------------------------------------------------------------- folders


def check_output_folder(
    path: str | os.PathLike[str], kind: str, *, overwrite: bool = False, flag: str = "--out"
) -> Path:
    """Validate a run folder before any work: the resolved path, or OutputError (exit 2)."""
    target = _resolve(path, flag)
    why = _protected(target)
    if why:
        raise OutputError(
            f"{flag} {path}: is {why}; stance replaces its output folder as a whole, so "
            "give a folder of its own (e.g. runs/NAME)"
        )
    if os.path.lexists(target):
        mode = os.stat(target).st_mode
        if not stat.S_ISDIR(mode):
            raise OutputError(
                f"{flag} {path}: is {_kind_of_node(mode)}, not a folder; choose another "
                "folder or remove it"
            )
        if folder_in_use(target):
            raise OutputError(
                f"{flag} {path}: in use by a running stance ({_user_of(target)}); wait for it "
                "to end, or choose another folder"
            )
        verdict, detail = classify_folder(target, kind)
        if verdict == "foreign":
            hint = " (--overwrite replaces only previous stance runs)" if overwrite else ""
            raise OutputError(f"{flag} {path}: {detail}; choose another folder or remove it{hint}")
        if verdict == "other" and not overwrite:
            raise OutputError(
                f"{flag} {path}: holds a previous `stance {detail}` run; add --overwrite to "
                "replace it, or choose another folder"
            )
    _check_parent(target, flag, str(path), create=True)
    return target


def lock_folder(folder: Path, flag: str = "--out") -> int:
    """Take an exclusive lock on ``folder`` (``flock`` on the folder itself, so that it moves
    with the folder when it is swapped in) and return its descriptor; the lock lasts until
    the descriptor is closed or the process ends, however it ends (SIGKILL included). A
    folder another stance holds is refused in one line. A sweep holds its folder this way
    while it writes, so that a second sweep (a ``--resume`` beside it) or a run replacing the
    folder is refused instead of losing rows (issue 23)."""
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise OutputError(
            f"{flag} {folder}: in use by a running stance ({_user_of(folder)}); wait for it "
            "to end, or choose another folder"
        ) from None
    return fd


def folder_in_use(folder: Path) -> bool:
    """Another stance holds ``folder``'s lock (:func:`lock_folder`) right now."""
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)  # a shared lock taken for the look is released with it
    return False


def _user_of(folder: Path) -> str:
    marker = read_marker(folder)
    pid = marker.get("pid") if marker is not None else None
    kind = marker.get("kind") if marker is not None else None
    return f"`stance {kind}`, process {pid}" if pid is not None and kind else "another process"


@contextmanager
def atomic_folder(
    path: str | os.PathLike[str], kind: str, *, overwrite: bool = False, flag: str = "--out"
) -> Iterator[Path]:
    """Yield an empty temporary folder; on success it replaces ``path`` in one step.

    ``kind`` names the command ("simulate", "walk", "sweep", "compare"); see the module doc for
    which existing folders may be replaced. On any exception (KeyboardInterrupt and
    :class:`~stance.errors.Terminated` included) the temporary folder is removed and
    ``path`` is left as it was.
    """
    target = check_output_folder(path, kind, overwrite=overwrite, flag=flag)
    parent = target.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{flag} {path}: cannot create {parent} ({exc.strerror})") from None
    remove_stale(parent, target.name)
    swapped = False
    tmp: Path | None = None
    try:
        with hold_signals():  # a signal now would leave the folder behind, unmarked
            tmp = Path(tempfile.mkdtemp(dir=parent, prefix=f".{target.name}.tmp-{os.getpid()}-"))
        os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes 0700; a run folder is ordinary
        _write_marker(tmp, kind, [], complete=False)
        yield tmp
        files = sorted(e.name for e in os.scandir(tmp) if e.name != MARKER)
        _write_marker(tmp, kind, files, complete=True)
        check_output_folder(path, kind, overwrite=overwrite, flag=flag)  # unchanged meanwhile?
        raise_if_signalled()
        old = _swap_in(tmp, target)
        swapped = True
        if old is not None:
            _remove_run(old)
    except OSError as exc:
        if not swapped and tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        raise OutputWriteError(
            f"{flag} {path}: writing failed ({exc.strerror or exc}); "
            + ("the new run is in place" if swapped else "nothing was replaced")
        ) from None
    except BaseException:
        if not swapped and tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)  # our own temporary folder, nothing else
        raise


def _swap_in(tmp: Path, target: Path) -> Path | None:
    """Put ``tmp`` at ``target``; return where the previous folder went (or None)."""
    if not os.path.lexists(target):
        os.rename(tmp, target)
        return None
    if _exchange(tmp, target):
        return tmp  # tmp now holds the previous folder
    old = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.old-{os.getpid()}-"))
    os.rmdir(old)
    os.rename(target, old)
    os.rename(tmp, target)
    return old


_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux renameat2); False where the system lacks it."""
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EPERM):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _remove_run(folder: Path) -> None:
    """Delete a replaced run: only the files stance wrote there, then the folder if empty."""
    marker = read_marker(folder)
    if marker is not None:
        names = {*marker["files"], MARKER}
    else:
        names = set().union(*(allowed for _, allowed in LEGACY_FILES.values()))
    for name in names:
        p = folder / name
        if p.is_file() and not p.is_symlink() and p.parent == folder:
            p.unlink()
    try:
        folder.rmdir()
    except OSError:
        print(f"stance: note: kept {folder}: it holds files stance did not write", file=sys.stderr)


_STALE = re.compile(r"\.(tmp|old)-(\d+)-[A-Za-z0-9_]+")


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True
    return True


def remove_stale(parent: Path, name: str) -> list[Path]:
    """Remove ``.NAME.tmp-PID-*`` / ``.NAME.old-PID-*`` siblings left by a killed run: only
    when the naming pattern matches, the PID is dead, and (folders) the marker is stance's
    and names this host. Returns what was removed."""
    removed: list[Path] = []
    prefix = f".{name}."
    try:
        entries = list(os.scandir(parent))
    except OSError:
        return removed
    for e in entries:
        if not e.name.startswith(prefix):
            continue
        m = _STALE.fullmatch(e.name[len(prefix) - 1 :])
        if not m or _alive(int(m.group(2))):
            continue
        p = Path(e.path)
        if e.is_file(follow_symlinks=False) and m.group(1) == "tmp":
            p.unlink(missing_ok=True)  # a temporary file of atomic_file
            removed.append(p)
        elif e.is_dir(follow_symlinks=False):
            marker = read_marker(p)
            if marker is None:
                if not any(os.scandir(p)):
                    p.rmdir()
                    removed.append(p)
                continue
            if marker.get("host") != _host():
                continue
            if m.group(1) == "tmp" and marker.get("pid") != int(m.group(2)):
                continue
            if m.group(1) == "tmp":
                shutil.rmtree(p, ignore_errors=True)
            else:
                _remove_run(p)
            removed.append(p)
    return removed


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
