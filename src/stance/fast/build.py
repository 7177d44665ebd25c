"""Build the compiled step: one g++ call on ``stance_fast.cpp`` against the headers that the
``pin`` (Pinocchio, boost), ``proxsuite`` and ``cmeel-eigen`` wheels ship under
``site-packages/cmeel.prefix``, and linked against the ``mujoco`` wheel's own libmujoco (its
headers and library, found where the package is; the MuJoCo engine's substeps,
cpp/mujoco_step.hpp), with that folder as its run path.

The library goes to ``src/stance/fast/build/`` (ignored by git), or to
``$STANCE_FAST_DIR``; its file name carries a tag hashed from the source, the flags
and the Pinocchio version, so a stale build is never loaded. ``python -m stance.fast
build`` runs it; a second run with nothing changed does nothing.
"""

from __future__ import annotations

import functools
import hashlib
import os
import platform
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from stance.errors import StanceError

SOURCE = Path(__file__).with_name("stance_fast.cpp")
HEADERS = tuple(sorted(Path(__file__).with_name("cpp").glob("*.h*")))
CXX_FLAGS = ("-O3", "-std=c++17", "-fPIC", "-shared", "-DNDEBUG")
# Pinocchio's CMake target exports these (its joint variant has more than 20 types).
DEFINES = (
    "-DBOOST_MPL_LIMIT_LIST_SIZE=30",
    "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
    "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
    "-DBOOST_FUSION_INVOKE_MAX_ARITY=12",
)


class BuildError(StanceError):
    """The compiled step could not be built (no compiler, no headers, compile error)."""

    exit_code = 1

    def __init__(self, message: str, log: str = ""):
        super().__init__(message)
        self.log = log  # the compiler's full output, if it ran


def _first_error(stderr: str) -> str:
    for line in stderr.splitlines():
        if "error" in line:
            return f"{SOURCE.name}: compilation failed: {line.strip()}"
    return f"{SOURCE.name}: compilation failed (see the compiler output)"


@dataclass(frozen=True)
class BuildResult:
    path: Path  # the shared library
    built: bool  # False: it was already there
    seconds: float  # compile wall time [s] (0 when not built)


def _version(dist: str) -> str:
    try:
        from importlib.metadata import version

        return version(dist)
    except Exception:  # noqa: BLE001 - any packaging problem: no version in the tag
        return "unknown"


def _pinocchio_version() -> str:
    return _version("pin")


def mujoco_dirs() -> tuple[Path, Path] | None:
    """(the mujoco wheel's include folder, its libmujoco shared library), if found."""
    import importlib.util

    spec = importlib.util.find_spec("mujoco")
    if spec is None or spec.origin is None:
        return None
    pkg = Path(spec.origin).parent
    libs = sorted(pkg.glob("libmujoco.so*")) + sorted(pkg.glob("libmujoco*.dylib"))
    if not (pkg / "include" / "mujoco" / "mujoco.h").is_file() or not libs:
        return None
    return pkg / "include", libs[0]


def cmeel_include() -> Path | None:
    """``site-packages/cmeel.prefix/include`` holding pinocchio/, boost/ and eigen3/, if any."""
    for key in ("platlib", "purelib"):
        p = Path(sysconfig.get_paths()[key]) / "cmeel.prefix" / "include"
        if (p / "pinocchio").is_dir():
            return p
    return None


def native() -> bool:
    """Compile for this CPU (``-march=native``) unless ``STANCE_FAST_PORTABLE=1``."""
    return os.environ.get("STANCE_FAST_PORTABLE", "") not in ("1", "true", "yes")


def _cpu_flags() -> str:
    """The CPU's feature flags: a native build is only ever loaded on the same kind of CPU."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return line
    except OSError:
        pass
    return platform.processor() or platform.machine()


def flags() -> tuple[str, ...]:
    return CXX_FLAGS + (("-march=native",) if native() else ()) + DEFINES + _lto(None)


def _lto(jobs: int | None) -> tuple[str, ...]:
    """GCC's link-time optimisation, its code generation in ``jobs`` parallel partitions:
    the one translation unit builds in 3.3 min instead of 4.3 on 2 cores (AMD EPYC). In the
    tag as plain ``-flto`` (the job count changes no code); none for another compiler."""
    if not _is_gcc():
        return ()
    return ("-flto" if jobs is None else f"-flto={jobs}", "-flto-partition=balanced")


def _is_gcc() -> bool:
    cxx = compiler()
    return cxx is not None and _gcc(cxx)


@functools.cache
def _gcc(cxx: str) -> bool:
    """``cxx --version`` names GCC (asked once per compiler and process)."""
    try:
        out = subprocess.run([cxx, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return False
    first = out.stdout.splitlines()[0] if out.stdout else ""
    return "clang" not in first.lower() and ("g++" in first or "GCC" in first)


def _jobs() -> int:
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(cpus or 1, 8))


def tag() -> str:
    """Hash of the sources, the flags, the Pinocchio, proxsuite and MuJoCo versions (their
    headers are compiled in, libmujoco linked) and, for a native build, the CPU's flags (12 hex digits)."""
    h = hashlib.sha256()
    for p in (SOURCE, *HEADERS):
        h.update(p.read_bytes())
    h.update(" ".join(flags()).encode())
    h.update(_pinocchio_version().encode())
    h.update(_version("proxsuite").encode())
    h.update(_version("mujoco").encode())
    if native():
        h.update(_cpu_flags().encode())
    return h.hexdigest()[:12]


def output_dir() -> Path:
    env = os.environ.get("STANCE_FAST_DIR")
    return Path(env) if env else Path(__file__).with_name("build")


def library_path() -> Path:
    """Where the library of the current source lives (it may not exist)."""
    return output_dir() / f"libstance_fast-{tag()}.so"


def compiler() -> str | None:
    return os.environ.get("CXX") or shutil.which("g++") or shutil.which("c++")


def command(out: Path) -> list[str]:
    """The compile command line for ``out``."""
    inc = cmeel_include()
    cxx = compiler()
    if cxx is None:
        raise BuildError("no C++ compiler found (set CXX or install g++); valid: g++ >= 9")
    if inc is None or not (inc / "eigen3" / "Eigen").is_dir():
        raise BuildError(
            "Pinocchio/Eigen headers not found under site-packages/cmeel.prefix/include; "
            "valid: pip install 'stance[fast]' (pin and cmeel-eigen)"
        )
    if not (inc / "proxsuite" / "proxqp" / "dense" / "dense.hpp").is_file():
        raise BuildError(
            f"proxsuite's headers not found under {inc}; valid: pip install proxsuite "
            "(its wheel ships them, for the compiled QP law)"
        )
    mj = mujoco_dirs()
    if mj is None:
        raise BuildError(
            "MuJoCo's headers or libmujoco not found in the mujoco package; valid: pip "
            "install mujoco (its wheel ships both, for the MuJoCo engine's compiled substeps)"
        )
    mj_inc, mj_lib = mj
    base = [f for f in flags() if not f.startswith("-flto")] + list(_lto(_jobs()))
    return [cxx, *base, f"-I{inc}", f"-I{inc / 'eigen3'}", f"-I{mj_inc}", str(SOURCE),
            str(mj_lib), f"-Wl,-rpath,{mj_lib.parent}", "-o", str(out)]  # fmt: skip


def build(force: bool = False, verbose: bool = False) -> BuildResult:
    """Compile the library unless the current one exists; returns where it is."""
    out = library_path()
    if out.is_file() and not force:
        return BuildResult(out, False, 0.0)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=".tmp-", suffix=".so")
    os.close(fd)
    cmd = command(Path(tmp))
    if verbose:
        print(" ".join(cmd), file=sys.stderr)
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise BuildError(_first_error(proc.stderr), proc.stderr)
        os.chmod(tmp, 0o755)
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    for old in out.parent.glob("libstance_fast-*.so"):
        if old != out:
            old.unlink(missing_ok=True)
    return BuildResult(out, True, time.perf_counter() - t0)
