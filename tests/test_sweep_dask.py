"""stance sweep on Dask: a LocalCluster of 2 processes, a worker killed mid-sweep, a run
that kills its worker each time, and a scheduler and a worker started as their own
processes on localhost (the multi-machine recipe of the README, on one machine).

Rows from the workers equal :func:`stance.sim.simulate` in this process and ``stance
simulate``'s summary.json, to 1e-12. A few short runs each (0.1 s of the paper's weight
shift on the compiled step); nothing leaves localhost.
"""

from __future__ import annotations

import functools
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import cloudpickle
import numpy as np
import pandas as pd
import pytest

from stance.cli import main
from stance.model.build import RobotModel
from stance.scenario import load_scenario
from stance.sim import simulate
from stance.sweep import read_results
from stance.sweep.api import run_sweep
from stance.sweep.execute import DaskExecutor
from stance.sweep.plan import Definition, axis_from_values, prepare
from stance.sweep.runner import flatten, run_batch
from stance.sweep.store import SweepFolder

pytestmark = pytest.mark.slow(weight=1)  # minutes of simulation: scheduled first (conftest)

cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers get these functions

SHORT = ["--grid", "contact.joint_limits=false", "--grid", "duration=0.1", "--grid", "t_f=0.1"]
GRID = {"contact.joint_limits": False, "duration": 0.1, "t_f": 0.1}
IGNORED = ("wall_time_s", "run_seconds", "worker", "run", "status", "error")


def _short(**kw) -> object:
    return load_scenario("paper").with_overrides(joint_limits=False, duration=0.1, t_f=0.1, **kw)


def assert_row_equals(row: pd.Series, summary: dict) -> None:
    """Every summary column of a sweep row equals the summary's value, to 1e-12."""
    want = {k: v for k, v in flatten(summary).items() if k not in IGNORED}
    assert want, "nothing compared"
    for k, v in want.items():
        got = row[k]
        if isinstance(v, float):
            np.testing.assert_allclose(got, v, rtol=1e-12, atol=1e-12, err_msg=k)
        elif v is None:
            assert got is None or pd.isna(got), k
        else:
            assert got == v, (k, got, v)


def test_local_cluster_of_two_processes_equals_runs_one_by_one(tmp_path, capsys, compiled_library):
    out = tmp_path / "sw"
    argv = ["sweep", "--simulate", *SHORT, "--grid", "dx=0.01,0.03", "--grid", "dy=0,0.02",
            "--workers", "2", "--batch", "1", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "a local Dask cluster" in err and "2 workers" in err
    assert "Dask dashboard: http://" in err and "compiled step on 2 of 2" in err
    df = read_results(out)
    assert len(df) == 4 and (df["status"] == "ok").all() and df["step"].eq("compiled").all()
    pids = {w.split(":")[1] for w in df["worker"]}
    assert str(os.getpid()) not in pids  # they ran in the workers
    robot = RobotModel.load()
    for _, row in df.iterrows():
        assert_row_equals(row, simulate(_short(dx=row["dx"], dy=row["dy"]), robot).summary)
    # and `stance simulate` itself, for one of them
    sim_out = tmp_path / "one"
    sim = ["simulate", "--quiet", "--no-figures", "--dx", "0.03", "--dy", "0.02", "--tf", "0.1",
           "--duration", "0.1", "--out", str(sim_out)]  # fmt: skip
    path = tmp_path / "paper-no-limits.toml"  # the paper's, without joint limits
    text = Path(load_scenario("paper").source).read_text()
    path.write_text(text.replace("joint_limits = true", "joint_limits = false"))
    assert main([*sim[:1], str(path), *sim[1:]]) == 0
    summary = json.loads((sim_out / "summary.json").read_text())
    assert summary["step"] == "compiled"
    row = df[(df["dx"] == 0.03) & (df["dy"] == 0.02)].iloc[0]
    assert_row_equals(row, summary)


@pytest.fixture(scope="module")
def cluster():
    executor = DaskExecutor.local(2, dashboard=False)
    yield executor
    executor.close()


def _definition(n: int) -> Definition:
    axes = tuple(axis_from_values(k, v) for k, v in GRID.items())
    axes += (axis_from_values("dx", np.linspace(0.0, 0.03, n).tolist()),)
    return Definition(load_scenario("paper"), axes, simulate=True)


def _stall_once(flags: Path, job, batch):
    """Run 2's first attempt waits to be killed (its worker's pid in flags/pid)."""
    for i, _ in batch.runs:
        if i == 2 and not (flags / "stalled").exists():
            (flags / "stalled").write_text("")
            (flags / "pid").write_text(str(os.getpid()))
            time.sleep(120)
    return run_batch(job, batch)


def test_a_worker_killed_mid_sweep_loses_no_row(cluster, tmp_path, compiled_library):
    d = _definition(6)
    runs = prepare(d)
    flags = tmp_path / "flags"
    flags.mkdir()
    executor = DaskExecutor(
        cluster.client, fn=functools.partial(_stall_once, flags), owns_client=False
    )
    folder = SweepFolder.create(tmp_path / "sw", d.as_json(), len(runs))
    result: dict = {}
    thread = threading.Thread(
        target=lambda: result.update(frame=run_sweep(d, runs, executor, folder, batch=1))
    )
    thread.start()
    deadline = time.monotonic() + 120
    while not (flags / "pid").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    killed = int((flags / "pid").read_text())
    os.kill(killed, signal.SIGKILL)  # the worker process that runs run 2, mid-run
    thread.join(timeout=180)
    assert not thread.is_alive()
    df = result["frame"]
    assert df["run"].tolist() == list(range(6))
    assert (df["status"] == "ok").all(), df["error"].tolist()
    assert df.loc[2, "worker"].split(":")[1] != str(killed)  # run again elsewhere
    assert read_results(tmp_path / "sw")["run"].tolist() == list(range(6))


def _crash_on_run_1(job, batch):
    if any(i == 1 for i, _ in batch.runs):
        os.kill(os.getpid(), signal.SIGKILL)  # e.g. a segfault in compiled code
    return run_batch(job, batch)


def test_a_run_that_kills_its_worker_each_time_is_a_lost_row(cluster, tmp_path, compiled_library):
    d = _definition(4)
    runs = prepare(d)
    executor = DaskExecutor(cluster.client, fn=_crash_on_run_1, owns_client=False)
    folder = SweepFolder.create(tmp_path / "sw", d.as_json(), len(runs))
    df = run_sweep(d, runs, executor, folder, batch=2)  # runs 0 and 1 share a task
    assert df["run"].tolist() == [0, 1, 2, 3]
    assert df["status"].tolist() == ["ok", "lost", "ok", "ok"]  # run 0 went again alone
    assert "KilledWorker" in df.loc[1, "error"]
    # --resume runs the lost run again (a worker's death may not be the run's fault)
    folder = SweepFolder.resume(tmp_path / "sw", d.as_json())
    again = run_sweep(d, runs, cluster, folder)
    assert again["status"].tolist() == ["ok"] * 4


def _slow_crash_on_run_1(job, batch):
    time.sleep(0.3)  # long enough that the worker's other thread is mid-run at the crash
    return _crash_on_run_1(job, batch)


def test_a_run_beside_a_crashing_run_is_not_lost(tmp_path, compiled_library):
    """One worker with two threads: run 0 runs beside run 1 when run 1 kills the worker,
    each time (Dask counts a death against every task the worker holds, so both get
    ``KilledWorker``), yet only run 1 is lost: run 0 went again alone."""
    import dask
    from distributed import Client, LocalCluster

    from stance.sweep.execute import ALLOWED_FAILURES

    with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES}):
        cluster = LocalCluster(
            n_workers=1, threads_per_worker=2, processes=True, dashboard_address=None
        )
    two = DaskExecutor(Client(cluster), cluster, fn=_slow_crash_on_run_1)
    try:
        d = _definition(4)
        runs = prepare(d)
        folder = SweepFolder.create(tmp_path / "sw", d.as_json(), len(runs))
        df = run_sweep(d, runs, two, folder, batch=1)
    finally:
        two.close()
    assert df["status"].tolist() == ["ok", "lost", "ok", "ok"], df["error"].tolist()


def test_scheduler_and_worker_as_their_own_processes(tmp_path, capsys, compiled_library):
    """The README's multi-machine recipe on localhost: `dask scheduler`, `dask worker`,
    then `stance sweep --scheduler ADDRESS` and `stance tune --scheduler ADDRESS`."""
    file = tmp_path / "scheduler.json"
    logs = (tmp_path / "scheduler.log").open("w"), (tmp_path / "worker.log").open("w")
    sched = subprocess.Popen(
        [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
         "--no-dashboard", "--scheduler-file", str(file)],
        stdout=logs[0], stderr=subprocess.STDOUT,
    )  # fmt: skip
    worker = None
    try:
        deadline = time.monotonic() + 60
        while not file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        worker = subprocess.Popen(
            [sys.executable, "-m", "dask", "worker", address, "--nworkers", "1", "--nthreads",
             "1", "--no-dashboard"],
            stdout=logs[1], stderr=subprocess.STDOUT,
        )  # fmt: skip
        out = tmp_path / "sw"
        argv = ["sweep", "--simulate", *SHORT, "--grid", "dx=0.01,0.02", "--scheduler",
                address, "--out", str(out)]  # fmt: skip
        assert main(argv) == 0
        err = capsys.readouterr().err
        assert f"Dask scheduler {address}: 1 workers" in err
        df = read_results(out)
        assert (df["status"] == "ok").all() and df["worker"].nunique() == 1
        assert df["worker"][0].split(":")[1] != str(os.getpid())  # not in this process
        robot = RobotModel.load()
        for _, row in df.iterrows():
            assert_row_equals(row, simulate(_short(dx=row["dx"]), robot).summary)
        # stance tune on the same cluster: its trials are the worker's
        tune = tmp_path / "tune"
        argv = ["tune", "--trials", "2", "--steps", "2", "--perturb", "nominal:", "--population",
                "2", "--scheduler", address, "--out", str(tune), "--quiet"]  # fmt: skip
        assert main(argv) in (0, 1)  # 1: no trial met every constraint
        trials = pd.read_parquet(tune / "trials.parquet")
        assert list(trials["trial"]) == [0, 1] and (trials["status"] == "ok").all()
        assert (trials["worker"].str.split(":").str[1] != str(os.getpid())).all()
    finally:
        for p in (worker, sched):  # the processes this test started, by their id
            if p is not None:
                p.terminate()
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        for f in logs:
            f.close()


def test_no_scheduler_there_is_one_line(capsys):
    argv = ["sweep", "--simulate", *SHORT, "--scheduler", "tcp://127.0.0.1:9", "--quiet"]
    assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--scheduler tcp://127.0.0.1:9: cannot connect" in err[0]


def _children(pid: int) -> list[int]:
    """The child processes of ``pid``, started by any of its threads (Linux)."""
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux's /proc")
def test_ctrl_c_while_the_local_cluster_starts_is_one_line(tmp_path, compiled_library):
    """SIGINT once the cluster's first worker process exists (it starts, it has not yet
    registered): ``stance: interrupted``, exit 130, and nothing else: no traceback of a
    half-started worker or of distributed's exit-time close, no worker process left,
    nothing written (the signal waits for the start to end, then the cluster is closed)."""
    p = subprocess.Popen(
        [sys.executable, "-m", "stance.cli", "sweep", "--dx", "0:0.01:4", "--workers", "2",
         "--out", str(tmp_path / "sw")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while not _children(p.pid) and p.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    workers = _children(p.pid)
    assert workers, "no worker process was started"
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    lines = [line for line in err.splitlines() if not line.startswith("  ")]  # progress
    assert (p.returncode, lines) == (130, ["stance: interrupted"]), err
    assert not (tmp_path / "sw").exists(), err
    deadline = time.monotonic() + 30  # [s] the killed workers' exit, well under a second
    while [w for w in workers if Path(f"/proc/{w}").exists()] and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [w for w in workers if Path(f"/proc/{w}").exists()]
