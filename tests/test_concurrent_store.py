"""Several sweeps on one SQLite store at once (issue 25, items 2 and 3).

The sweeps are real ``nlsysid-run -m`` processes started together in one directory
(default paths, so one ``logs/mlflow.db``); the lock tests use real processes too. The
sweeps are ``slow`` (CI runs them from ``.ci/run``); the lock tests take a second.
"""

from __future__ import annotations

import itertools
import multiprocessing as mp
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from nlsysid import store_locks

BIN = Path(sys.executable).parent


# ---------------------------------------------------------------------------- locks


def _hold(db: str, key: str, ready) -> None:  # (a child process, killed by the test)
    store_locks.claim(Path(db), key)
    ready.set()
    time.sleep(30)


def test_a_claim_waits_for_its_holder_and_is_freed_when_the_holder_dies(tmp_path):
    db = tmp_path / "mlflow.db"
    ctx = mp.get_context("fork")
    ready = ctx.Event()
    child = ctx.Process(target=_hold, args=(str(db), "k1", ready))
    child.start()
    try:
        assert ready.wait(30)
        assert store_locks.claim(db, "k2")  # another job: free at once
        waited: list[float] = []
        t0 = time.monotonic()
        # the holder is killed (as kill -9 or scancel would) a moment later
        killer = ctx.Process(target=_kill_later, args=(child.pid, 0.5))
        killer.start()
        free = store_locks.claim(db, "k1", on_wait=lambda: waited.append(t0))
        killer.join()
        assert not free and waited  # it waited, then got the claim
        assert time.monotonic() - t0 >= 0.4
    finally:
        child.kill()
        child.join(10)
        store_locks.release(db)


def _kill_later(pid: int, seconds: float) -> None:
    time.sleep(seconds)
    os.kill(pid, signal.SIGKILL)


def test_the_schema_lock_is_one_holder_at_a_time(tmp_path):
    db = tmp_path / "mlflow.db"
    ctx = mp.get_context("fork")
    out = ctx.Queue()
    procs = [ctx.Process(target=_in_lock, args=(str(db), out)) for _ in range(3)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(30)
    spans = sorted(out.get(timeout=5) for _ in procs)
    # no two holders overlap in time
    assert all(a[1] <= b[0] for a, b in itertools.pairwise(spans)), spans


def _in_lock(db: str, out) -> None:
    with store_locks.schema_lock(Path(db)):
        t0 = time.time()
        time.sleep(0.2)
        out.put((t0, time.time()))


def test_a_store_under_a_missing_folder_is_not_locked(tmp_path):
    with store_locks.schema_lock(tmp_path / "no" / "such" / "mlflow.db"):
        pass  # opening such a store fails with MLflow's own message, not the lock's
    assert not (tmp_path / "no").exists()


# ---------------------------------------------------------------------------- sweeps


def _start(cwd: Path, *overrides: str) -> subprocess.Popen:
    return subprocess.Popen(
        [str(BIN / "nlsysid-run"), "-m", "quick=true", *overrides],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def _finish(procs: list[subprocess.Popen]) -> list[str]:
    outs = [p.communicate(timeout=600)[0] for p in procs]
    for p, out in zip(procs, outs, strict=True):
        assert p.returncode == 0, out[-4000:]
        assert "Traceback" not in out, out[-4000:]
    return outs


def _runs(cwd: Path) -> list:
    client = MlflowClient(f"sqlite:///{cwd / 'logs' / 'mlflow.db'}")
    exp = client.get_experiment_by_name("dev_quick")
    return [] if exp is None else client.search_runs([exp.experiment_id])


@pytest.mark.slow
def test_two_sweeps_started_at_once_on_a_new_store_both_finish(tmp_path):
    # item 2: the schema was created by both ("table ... already exists"), losing one
    procs = [
        _start(tmp_path, "method=arx", "seed=0,1"),
        _start(tmp_path, "method=arx", "seed=2,3"),
    ]
    _finish(procs)
    runs = _runs(tmp_path)
    assert sorted(r.data.tags["seed"] for r in runs) == ["0", "1", "2", "3"]
    assert {r.info.status for r in runs} == {"FINISHED"}


@pytest.mark.slow
def test_two_identical_sweeps_at_once_run_each_job_once(tmp_path):
    # item 3: both ran most jobs, and each marked the other's live runs orphaned. The
    # store exists already, so this is about the jobs, not the schema (item 2)
    (tmp_path / "logs").mkdir()
    MlflowClient(f"sqlite:///{tmp_path / 'logs' / 'mlflow.db'}").search_experiments()
    procs = [_start(tmp_path, "method=arx", "seed=0,1") for _ in range(2)]
    outs = _finish(procs)
    runs = _runs(tmp_path)
    assert sorted(r.data.tags["seed"] for r in runs) == ["0", "1"]  # one run a job
    assert {r.info.status for r in runs} == {"FINISHED"}
    assert not any(r.data.tags.get("orphaned") for r in runs)
    # each job was run by one sweep and skipped by the other
    assert sum(o.count("already finished: skipped") for o in outs) == 2
