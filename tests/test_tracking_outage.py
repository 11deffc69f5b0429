"""A tracking server that stops answering (issue 25, item 4), with real processes.

* A single run against a server that is not there fails with one line, within the
  bounded HTTP retries (MLflow's own retries waited about 250 s).
* A sweep whose server dies for good after its first job: every job that did not finish
  is named at the end and recorded in ``<sweep dir>/failed_jobs.jsonl``; once a server
  is back on the same store, the same command completes exactly the missing jobs.

``slow`` (a real ``mlflow server``, started twice): CI runs them from ``.ci/run``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from tests import mlflow_server

BIN = Path(sys.executable).parent
pytestmark = pytest.mark.slow


def _server(tmp_path: Path, port: int) -> subprocess.Popen:
    """``mlflow server`` on ``port`` over ``tmp_path/server.db``, once it answers."""
    proc, _ = mlflow_server.start(
        tmp_path / "server.db",
        tmp_path / "server.log",
        port=port,
        artifacts=tmp_path / "server-art",
        timeout=180,
    )
    return proc


def _kill(proc: subprocess.Popen) -> None:
    mlflow_server.stop(proc, hard=True)


def _finished_seeds(tmp_path: Path) -> list[str]:
    client = MlflowClient(f"sqlite:///{tmp_path / 'server.db'}")
    exp = client.get_experiment_by_name("dev_quick")
    runs = [] if exp is None else client.search_runs([exp.experiment_id])
    return sorted(r.data.tags["seed"] for r in runs if r.info.status == "FINISHED")


def test_a_single_run_without_its_server_fails_in_bounded_time_with_one_line(tmp_path):
    uri = f"http://127.0.0.1:{mlflow_server.free_port()}"  # nothing listens there
    args = ["quick=true", "tracking=server", f"tracking.tracking_uri={uri}"]
    proc = subprocess.run(
        [str(BIN / "nlsysid-run"), *args],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,  # MLflow's own retries took about 250 s
    )
    assert proc.returncode == 2, proc.stderr[-3000:]
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert "tracking.tracking_uri" in lines[0] and uri in lines[0]
    assert "did not answer" in lines[0]


def test_a_sweep_whose_server_dies_names_every_unfinished_job_and_resumes(tmp_path):
    port = mlflow_server.free_port()
    command = [
        str(BIN / "nlsysid-run"),
        "-m",
        "method=arx",
        "seed=0,1,2",
        "quick=true",
        "tracking=server",
        f"tracking.tracking_uri=http://127.0.0.1:{port}",
    ]
    server = _server(tmp_path, port)
    try:
        sweep = subprocess.Popen(
            command,
            cwd=tmp_path,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        # the server dies for good once the first job has finished
        deadline = time.monotonic() + 300
        while not _finished_seeds(tmp_path) and time.monotonic() < deadline:
            assert sweep.poll() is None, sweep.communicate()[0][-3000:]
            time.sleep(0.2)
        _kill(server)
        out = sweep.communicate(timeout=300)[0]
    finally:
        _kill(server)
        if sweep.poll() is None:
            sweep.kill()
    assert _finished_seeds(tmp_path) == ["0"], out[-3000:]
    assert sweep.returncode == 1, out[-3000:]
    assert "2 of 3 jobs did not finish" in out, out[-3000:]
    named = [ln for ln in out.split("did not finish")[1].splitlines() if "  job " in ln]
    assert len(named) == 2, out[-3000:]
    assert "seed=1 " in named[0] and "seed=2 " in named[1]
    assert all("did not answer" in ln for ln in named)
    assert "FAILED" in out  # each job's own line, not "done"
    (record,) = tmp_path.glob("logs/dev_quick/multirun/*/failed_jobs.jsonl")
    entries = [json.loads(line) for line in record.read_text().splitlines()]
    assert sorted(e["job"] for e in entries) == [1, 2]
    assert all("did not answer" in e["error"] for e in entries)

    # a server again on the same store and port: the same command resumes
    server = _server(tmp_path, port)
    try:
        again = subprocess.run(
            command, cwd=tmp_path, capture_output=True, text=True, timeout=300
        )
    finally:
        _kill(server)
    assert again.returncode == 0, (again.stdout + again.stderr)[-3000:]
    assert _finished_seeds(tmp_path) == ["0", "1", "2"]  # none lost, none twice
