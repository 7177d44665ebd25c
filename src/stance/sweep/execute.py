"""Where a sweep's runs go: this process, a ``LocalCluster``, or an existing Dask cluster.

Batching: runs go to the workers in tasks of ``b = min(50, ceil(N / (8 W)))`` runs (N runs,
W worker threads; :func:`batch_size`), so that each worker gets about 8 tasks (the last
ones leave no worker idle for long) and a task lasts seconds, not minutes (progress, and an
interruption loses at most the tasks in flight), while Dask's per-task cost (about a
millisecond of scheduling and transfer) stays small against even 0.05 s runs; one task
also makes one Parquet part (:mod:`stance.sweep.store`).

A worker that dies (killed, out of memory, a crash in compiled code) takes its task with
it; Dask runs the task again elsewhere, and after ``allowed-failures`` such deaths
(1 on a cluster we start) gives up with ``KilledWorker``. A death also counts against every
task queued on that worker, so ``KilledWorker`` does not say which run did it: the task's
runs go again one by one, and a single run that still gets ``KilledWorker`` waits until
nothing else of the sweep is in flight and runs alone. Only a run that kills its worker
when it is the one task on the cluster becomes a ``lost`` row: every run gets its row,
whatever happens to the workers, and no run is lost for its neighbour's crash.
"""

from __future__ import annotations

import logging
import math
import uuid
import warnings
from collections import deque
from collections.abc import Callable, Iterator
from typing import Any, Protocol

from stance.errors import ClusterError, hold_signals
from stance.sweep.runner import Batch, Job, probe, run_batch

TASKS_PER_WORKER = 8
MAX_BATCH = 50
ALLOWED_FAILURES = 1  # deaths of a task's worker before it counts as lost (local clusters)
BatchFn = Callable[[Job, Batch], list[dict[str, Any]]]


def batch_size(n_runs: int, workers: int, requested: int | None = None) -> int:
    if requested:
        return requested
    return max(1, min(MAX_BATCH, math.ceil(n_runs / (TASKS_PER_WORKER * max(workers, 1)))))


def make_batches(runs: list[tuple[int, tuple[Any, ...]]], size: int) -> list[Batch]:
    return [Batch(k, tuple(runs[i : i + size])) for k, i in enumerate(range(0, len(runs), size))]


def failed_row(job: Job, index: int, values: tuple[Any, ...], status: str, why: str) -> dict:
    return (
        {"run": index}
        | dict(zip(job.columns, values, strict=True))
        | {
            "status": status,
            "error": why,
            "run_seconds": None,
            "worker": None,
        }
    )


def _forget_clusters(clusters: set[Any]) -> None:
    """Abandon clusters whose start failed or was cut short (outside the CLI, which holds
    its signals while a cluster starts): distributed's logs about them are silenced, and
    they are dropped from its exit-time list (at exit it closes them, and a cluster whose
    workers never ran fails that close with an AssertionError's traceback)."""
    from distributed.deploy.spec import SpecCluster

    if clusters:
        logging.getLogger("distributed").setLevel(logging.CRITICAL)
    for cluster in clusters:
        SpecCluster._instances.discard(cluster)


class Executor(Protocol):
    workers: int

    def describe(self) -> str: ...

    def results(self, job: Job, batches: list[Batch]) -> Iterator[tuple[Batch, list[dict]]]: ...

    def close(self) -> None: ...


class InProcess:
    """The runs one after the other in this process (no Dask)."""

    workers = 1

    def __init__(self, fn: BatchFn = run_batch):
        self.fn = fn

    def describe(self) -> str:
        return "in this process"

    def results(self, job: Job, batches: list[Batch]) -> Iterator[tuple[Batch, list[dict]]]:
        for b in batches:
            yield b, self.fn(job, b)

    def close(self) -> None:
        pass


class DaskExecutor:
    """Batches as Dask tasks on ``client``'s cluster (owned: closed with it)."""

    def __init__(
        self, client: Any, cluster: Any = None, fn: BatchFn = run_batch, owns_client: bool = True
    ):
        self.client, self.cluster, self.fn, self.owns_client = client, cluster, fn, owns_client
        info = client.scheduler_info(n_workers=-1)["workers"]
        self.workers = sum(int(w.get("nthreads", 1)) for w in info.values()) or 1
        self.n_processes = len(info)

    @classmethod
    def local(cls, n_workers: int, fn: BatchFn = run_batch, dashboard: bool = True):
        """A LocalCluster of ``n_workers`` processes, one thread each."""
        import dask
        from distributed import Client, LocalCluster
        from distributed.deploy.spec import SpecCluster

        before = set(SpecCluster._instances)
        executor = None
        try:
            # Ctrl-C or SIGTERM while the workers start would leave them half-started (their
            # tracebacks, leaked semaphores): under the CLI the signal waits for the start,
            # a second or two, and the cluster is then closed in order
            with hold_signals(), warnings.catch_warnings():
                # 8787 taken (another cluster): Dask serves the dashboard on a free port and
                # warns in four lines; the sweep prints the dashboard's address anyway
                warnings.filterwarnings("ignore", message="Port .* is already in use")
                with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES}):
                    cluster = LocalCluster(
                        n_workers=n_workers,
                        threads_per_worker=1,
                        processes=True,
                        silence_logs=logging.ERROR,
                        dashboard_address=":8787" if dashboard else None,
                    )
                executor = cls(Client(cluster), cluster, fn)
            return executor
        except BaseException as exc:
            if executor is not None:  # started; the signal held meanwhile came after
                executor.close()
                raise
            _forget_clusters(set(SpecCluster._instances) - before)
            if not isinstance(exc, Exception):
                raise
            raise ClusterError(
                f"--workers {n_workers}: the local Dask cluster did not start "
                f"({type(exc).__name__}: {exc})"
            ) from None

    @classmethod
    def connect(cls, address: str, fn: BatchFn = run_batch, timeout: float = 10.0):
        """The cluster of the scheduler at ``address`` (``tcp://host:port``), checked: it has
        workers and they run stance."""
        from distributed import Client

        try:
            client = Client(address, timeout=f"{timeout}s")
        except Exception as exc:
            raise ClusterError(
                f"--scheduler {address}: cannot connect ({type(exc).__name__}: {exc}); valid: "
                "the address `dask scheduler` prints, e.g. tcp://host:8786"
            ) from None
        try:
            client.wait_for_workers(1, timeout=60)
        except Exception:
            client.close()
            raise ClusterError(
                f"--scheduler {address}: no worker joined within 60 s; start `dask worker "
                f"{address}` on each machine (with stance installed)"
            ) from None
        return cls(client, None, fn)

    def probe(self) -> dict[str, dict[str, Any]]:
        """Each worker's stance version and compiled step (ClusterError if none runs it)."""
        try:
            return dict(self.client.run(probe))
        except Exception as exc:
            raise ClusterError(
                f"the Dask workers cannot run stance ({type(exc).__name__}: {exc}); install "
                "the same stance on every worker (README: sweeps on a cluster)"
            ) from None

    @property
    def dashboard(self) -> str | None:
        try:
            return str(self.client.dashboard_link)
        except Exception:
            return None

    def describe(self) -> str:
        where = "a local Dask cluster" if self.cluster is not None else "Dask scheduler"
        addr = self.client.scheduler.address
        return f"{where} {addr}: {self.n_processes} workers, {self.workers} threads"

    def results(self, job: Job, batches: list[Batch]) -> Iterator[tuple[Batch, list[dict]]]:
        from distributed import as_completed

        try:
            from distributed.scheduler import KilledWorker
        except ImportError:  # pragma: no cover - older distributed
            from distributed import KilledWorker

        prefix = f"stance-sweep-{uuid.uuid4().hex[:8]}-"
        owner: dict[str, tuple[Any, Batch]] = {}
        alone: set[str] = set()  # keys of tasks that ran with nothing else of ours in flight
        suspects: deque[tuple[Batch, str]] = deque()  # single runs waiting to run alone
        done = as_completed()

        def submit(b: Batch, tag: str) -> str:
            f = self.client.submit(self.fn, job, b, pure=False, key=prefix + tag)
            owner[f.key] = (f, b)
            done.add(f)
            return str(f.key)

        for b in batches:
            submit(b, str(b.index))
        try:
            for f in done:
                _, b = owner.pop(f.key)
                rows: list[dict] | None
                try:
                    rows = f.result()
                except KilledWorker as exc:
                    if len(b.runs) > 1:  # find the run that kills its worker: one by one
                        for i, run in enumerate(b.runs):
                            submit(Batch(b.index, (run,)), f"{b.index}-{i}")
                        rows = None
                    elif f.key not in alone:  # maybe a neighbour's crash: again, alone
                        suspects.append((b, f"{str(f.key).removeprefix(prefix)}-alone"))
                        rows = None
                    else:
                        why = f"KilledWorker: its worker died each time it ran it ({exc})"
                        rows = [failed_row(job, i, v, "lost", why) for i, v in b.runs]
                except Exception as exc:  # the task itself failed on the worker (an import)
                    why = f"{type(exc).__name__}: {exc}"
                    rows = [failed_row(job, i, v, "error", why) for i, v in b.runs]
                f.release()
                if not owner and suspects:
                    suspect, tag = suspects.popleft()
                    alone.add(submit(suspect, tag))
                if rows is not None:
                    yield b, rows
        finally:  # interrupted: what is still queued or running is dropped
            if owner:
                self.client.cancel([f for f, _ in owner.values()])

    def close(self) -> None:
        try:
            if self.owns_client:
                self.client.close()
        finally:
            if self.cluster is not None:
                self.cluster.close()
