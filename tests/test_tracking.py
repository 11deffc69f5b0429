"""Trackers against real stores: an SQLite file in tmp_path (lock contention included)
and a real ``mlflow server`` on 127.0.0.1 started and stopped by the test."""

from __future__ import annotations

import math
import shutil
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from nlsysid.tracking import FLOAT_MAX, MLflowTracker, NullTracker, Tracker, from_store
from tests import mlflow_server as servers

BIN = Path(sys.executable).parent


@pytest.fixture
def db(tmp_path, migrated_db):
    shutil.copy(migrated_db, tmp_path / "mlflow.db")
    return tmp_path / "mlflow.db"


def make(db: Path, name: str = "t") -> MLflowTracker:
    return MLflowTracker(
        f"sqlite:///{db}", name, artifact_location=str(db.parent / "art")
    )


def test_both_trackers_satisfy_the_protocol():
    assert isinstance(NullTracker(), Tracker)
    assert isinstance(
        MLflowTracker("sqlite:////nonexistent/x.db"), Tracker
    )  # lazy: no I/O


def test_inf_sentinel_maps_back():
    assert from_store(FLOAT_MAX) == math.inf
    assert from_store(-FLOAT_MAX) == -math.inf
    assert from_store(1.5) == 1.5
    assert math.isnan(from_store(math.nan))


def test_lookup_finds_only_finished_runs_and_kills_orphans(db):
    tr = make(db)
    assert tr.lookup("k1") is None
    tr.start_run(
        "orphan", {"job_key": "k1"}
    )  # a process "killed" here leaves it RUNNING
    orphan = tr.run_id
    tr2 = make(db)
    assert tr2.lookup("k1") is None  # RUNNING does not count as finished ...
    run = tr2.client.get_run(orphan)
    assert (
        run.info.status == "KILLED" and run.data.tags["orphaned"] == "true"
    )  # ... it is marked
    tr2.start_run("redo", {"job_key": "k1"})
    tr2.log_metrics({"test/rmse": math.inf, "test/nrmse": math.nan, "a": 2.0})
    tr2.end_run("FINISHED")
    got = make(db).lookup("k1")
    assert (
        got["test/rmse"] == math.inf
        and math.isnan(got["test/nrmse"])
        and got["a"] == 2.0
    )


def test_many_params_are_batched(db):
    tr = make(db)
    tr.start_run("r", {"job_key": "k"})
    tr.log_params(
        {f"p{i}": i for i in range(250)}
    )  # above MLflow's 100-per-batch limit
    tr.end_run()
    (run,) = tr.client.search_runs([tr.experiment_id])
    assert len(run.data.params) == 250


def test_two_trackers_create_one_experiment(db):
    a, b = make(db, "same"), make(db, "same")
    assert a.experiment_id == b.experiment_id


def test_writes_wait_for_a_locked_database(db):
    """Another connection holds SQLite's write lock for 2 s: the tracker's write waits
    (MLflow sets a 20 s busy timeout; our retries cover longer waits) and succeeds."""
    tr = make(db)
    tr.prepare()
    tr.start_run("r", {"job_key": "k"})
    held = threading.Event()

    def hold() -> None:
        con = sqlite3.connect(db, timeout=30, isolation_level=None)
        con.execute("BEGIN EXCLUSIVE")
        held.set()
        time.sleep(2.0)
        con.execute("COMMIT")
        con.close()

    th = threading.Thread(target=hold)
    th.start()
    held.wait(10)
    t0 = time.monotonic()
    tr.log_metrics({"x": 1.0})
    waited = time.monotonic() - t0
    tr.end_run()
    th.join()
    (run,) = tr.client.search_runs([tr.experiment_id])
    assert run.data.metrics["x"] == 1.0 and run.info.status == "FINISHED"
    assert waited > 1.0  # it really met the lock


def test_tracker_pickles_without_its_client(db):
    import pickle

    tr = make(db)
    tr.prepare()
    clone = pickle.loads(pickle.dumps(tr))
    assert clone._client is None and clone.lookup("nothing") is None


# ---------------------------------------------------------------------------- server


@pytest.fixture
def mlflow_server(tmp_path, migrated_db):
    """``mlflow server`` on a free port, SQLite backend in tmp_path; stopped afterwards."""
    shutil.copy(migrated_db, tmp_path / "server.db")
    with servers.running(
        tmp_path / "server.db",
        tmp_path / "server.log",
        artifacts=tmp_path / "server-art",
        timeout=90,
    ) as url:
        yield url


@pytest.mark.server
def test_a_job_logs_through_a_real_mlflow_server(tmp_path, mlflow_server):
    proc = subprocess.run(
        [
            str(BIN / "nlsysid-run"),
            "method=arx",
            "quick=true",
            "tracking=server",
            f"tracking.tracking_uri={mlflow_server}",
            f"paths.log_dir={tmp_path / 'logs'}",
            "task_name=server_test",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    client = MlflowClient(mlflow_server)
    exp = client.get_experiment_by_name("server_test")
    (run,) = client.search_runs([exp.experiment_id])
    assert run.info.status == "FINISHED" and run.data.tags["method"] == "arx"
    assert math.isfinite(run.data.metrics["test/rmse"])
    arts = {a.path for a in client.list_artifacts(run.info.run_id)}
    assert {"config.yaml", "predictions.csv", "summary.json"} <= arts
    # inf through the REST API, and skip-on-rerun against the server
    tr = MLflowTracker(mlflow_server, "server_test")
    tr.start_run("inf", {"job_key": "inf-key"})
    tr.log_metrics({"test/rmse": math.inf})
    tr.end_run()
    assert tr.lookup("inf-key")["test/rmse"] == math.inf
    assert tr.lookup(run.data.tags["job_key"]) is not None
