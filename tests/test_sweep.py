"""Sweeps through the real console command (``nlsysid-run -m``) into real SQLite MLflow
stores in tmp_path: completeness, skip-on-rerun, SIGKILL and restart, the joblib
launcher with two workers, submitit's local executor, and grid validation.

The grid: 2 plants × 2 methods × 2 seeds in quick mode (short horizons)."""

from __future__ import annotations

import itertools
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hydra import initialize_config_dir
from mlflow.tracking import MlflowClient

from nlsysid.config import CONF_DIR, compose, job_key

# end-to-end sweeps through the real command: .ci/run runs them apart (-m e2e)
pytestmark = pytest.mark.e2e

RUN = Path(sys.executable).with_name("nlsysid-run")
PLANTS, METHODS, SEEDS = ("cstr", "bioreactor"), ("arx", "nl2sq"), (0, 1)
GRID = [
    f"plant={','.join(PLANTS)}",
    f"method={','.join(METHODS)}",
    f"seed={','.join(map(str, SEEDS))}",
    "quick=true",
]
TASK = "sweep_test"
REQUIRED = (
    "test/rmse",
    "test/nrmse",
    "test/fit_percent",
    "train/rmse",
    "canm/delta0",
    "time/fit_s",
    "time/simulate_s",
    "data/n_train",
    "model/complexity",
)


def new_store(root: Path, migrated_db: Path) -> Path:
    logs = root / "logs"
    logs.mkdir(parents=True)
    shutil.copy(migrated_db, logs / "mlflow.db")
    return logs


def command(logs: Path, *extra: str) -> list[str]:
    return [str(RUN), "-m", *GRID, f"paths.log_dir={logs}", f"task_name={TASK}", *extra]


def run_cli(args: list[str], cwd: Path, timeout: float = 300) -> tuple[int, str]:
    """Run ``args`` (a command line) in ``cwd``: its exit status and its output."""
    proc = subprocess.run(
        args, cwd=cwd, capture_output=True, text=True, timeout=timeout
    )
    return proc.returncode, proc.stdout + proc.stderr


def sweep(logs: Path, *extra: str, timeout: float = 300) -> str:
    code, out = run_cli(command(logs, *extra), logs.parent, timeout)
    assert code == 0, out[-4000:]
    return out


def runs(logs: Path) -> list:
    client = MlflowClient(f"sqlite:///{logs / 'mlflow.db'}")
    exp = client.get_experiment_by_name(TASK)
    return (
        [] if exp is None else client.search_runs([exp.experiment_id], max_results=1000)
    )


def finished(logs: Path) -> dict[str, dict[str, float]]:
    """FINISHED runs by job key (asserting each key once)."""
    done = [r for r in runs(logs) if r.info.status == "FINISHED"]
    keys = [r.data.tags["job_key"] for r in done]
    assert len(keys) == len(set(keys)), "duplicate finished runs"
    return {r.data.tags["job_key"]: r.data.metrics for r in done}


def stable(metrics: dict[str, float]) -> dict[str, float]:
    return {k: v for k, v in metrics.items() if not k.startswith("time/")}


@pytest.fixture(scope="module")
def expected_keys() -> set[str]:
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF_DIR)):
        return {
            job_key(compose([f"plant={p}", f"method={m}", f"seed={s}", "quick=true"]))
            for p in PLANTS
            for m in METHODS
            for s in SEEDS
        }


@pytest.fixture(scope="module")
def sequential(tmp_path_factory, migrated_db):
    logs = new_store(tmp_path_factory.mktemp("sequential"), migrated_db)
    out = sweep(logs)
    return logs, out, finished(logs)


# ---------------------------------------------------------------------------- basic launcher


def test_sweep_records_every_job_once(sequential, expected_keys):
    logs, out, done = sequential
    assert set(done) == expected_keys and len(runs(logs)) == 8
    for metrics in done.values():
        assert set(REQUIRED) <= set(metrics)
        assert all(math.isfinite(metrics[k]) for k in REQUIRED)
    tags = {
        (r.data.tags["plant"], r.data.tags["method"], r.data.tags["seed"])
        for r in runs(logs)
    }
    assert tags == {(p, m, str(s)) for p in PLANTS for m in METHODS for s in SEEDS}
    # progress: job k of n, elapsed, estimate left
    assert "job 1 of 8 started" in out and "8 of 8 finished" in out and "left" in out
    # one composition per plant and method (the seeds are plain values), each started
    # from the check's snapshot
    assert "the launcher starts 4 from the check's composition" in out


def job_configs(logs: Path) -> dict[str, str]:
    """Every job's ``.hydra/config.yaml`` by job number, ``logs`` written as LOGS (of
    the first sweep into ``logs``)."""
    sweep_dir = min((logs / TASK / "multirun").iterdir())
    return {
        d.name: (d / ".hydra" / "config.yaml").read_text().replace(str(logs), "LOGS")
        for d in sweep_dir.iterdir()
        if (d / ".hydra").is_dir()
    }


def test_rerunning_the_sweep_adds_no_run(sequential, expected_keys):
    logs, _, done = sequential
    out = sweep(logs)
    assert out.count("already finished: skipped") == 8
    assert len(runs(logs)) == 8 and finished(logs) == done


def test_sweep_killed_midway_completes_what_is_missing(
    tmp_path, migrated_db, sequential, expected_keys
):
    logs = new_store(tmp_path, migrated_db)
    proc = subprocess.Popen(
        command(logs),
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its own process group, killed as a whole
    )
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            st = (
                [r.info.status for r in runs(logs)]
                if (logs / "mlflow.db").exists()
                else []
            )
            if st.count("FINISHED") >= 2 and "RUNNING" in st:
                break
            time.sleep(0.1)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(30)
    at_kill = runs(logs)
    n_done = sum(r.info.status == "FINISHED" for r in at_kill)
    orphans = [r.info.run_id for r in at_kill if r.info.status == "RUNNING"]
    assert 2 <= n_done < 8 and orphans, "the kill did not land mid-sweep"

    out = sweep(logs)
    assert out.count("already finished: skipped") == n_done
    done = finished(logs)
    assert set(done) == expected_keys  # nothing lost, no duplicates
    by_id = {r.info.run_id: r for r in runs(logs)}
    assert all(
        by_id[i].info.status == "KILLED" for i in orphans
    )  # orphans marked, redone
    assert len(by_id) == 8 + len(orphans)
    for k, m in done.items():
        assert stable(m) == pytest.approx(stable(sequential[2][k]), rel=1e-9)


# ---------------------------------------------------------------------------- launchers


def test_joblib_two_workers_into_one_store(
    tmp_path, migrated_db, sequential, expected_keys
):
    logs = new_store(tmp_path, migrated_db)
    out = sweep(logs, "hydra/launcher=joblib", "hydra.launcher.n_jobs=2")
    all_runs = runs(logs)
    assert len(all_runs) == 8 and all(r.info.status == "FINISHED" for r in all_runs)
    # jobs started from the check's snapshots (those this process checked) and jobs
    # the workers composed again record the same configs as the sequential sweep
    started = re.search(r"the launcher starts (\d+) from the check's composition", out)
    assert started and 1 <= int(started.group(1)) <= 4
    assert job_configs(logs) == job_configs(sequential[0])
    done = finished(logs)
    assert set(done) == expected_keys
    for k, m in done.items():
        assert stable(m) == pytest.approx(stable(sequential[2][k]), rel=1e-9)
    # the two workers really wrote concurrently: some runs overlap in time
    spans = sorted((r.info.start_time, r.info.end_time) for r in all_runs)
    assert any(b[0] < a[1] for a, b in itertools.pairwise(spans))


def test_joblib_sweep_into_a_new_store(tmp_path):
    # the sweeper migrates a new store while the workers check the jobs, then renames it
    logs = tmp_path / "logs"
    sweep(logs, "hydra/launcher=joblib", "hydra.launcher.n_jobs=2")
    assert len(finished(logs)) == 8
    assert not list(logs.glob(".mlflow.db.*"))


def test_jobs_from_snapshots_share_the_sweeps_timestamps(tmp_path):
    # without the progress callback nothing resolves ${now:...} before the check, so a
    # snapshot's own cache would give each job its own sweep directory
    code, out = run_cli(
        [
            str(RUN),
            "-m",
            "plant=cstr,bioreactor,three_tank",
            "method=arx",
            "quick=true",
            "tracking=none",
            "~hydra.callbacks.progress",
            f"hydra.sweep.dir={tmp_path}/sweeps/${{now:%H-%M-%S-%f}}",
        ],
        tmp_path,
    )
    assert code == 0, out[-4000:]
    assert "the launcher starts 3 from the check's composition" in out
    (sweep_dir,) = (tmp_path / "sweeps").iterdir()  # one directory for the sweep
    assert sorted(d.name for d in sweep_dir.iterdir() if d.is_dir()) == ["0", "1", "2"]


def test_submitit_local_executor(tmp_path, migrated_db, sequential):
    logs = new_store(tmp_path, migrated_db)
    code, out = run_cli(
        [
            str(RUN),
            "-m",
            "plant=cstr",
            "method=arx",
            "seed=0,1",
            "quick=true",
            "hydra/launcher=submitit_local",
            "hydra.launcher.timeout_min=5",
            f"paths.log_dir={logs}",
            f"task_name={TASK}",
        ],
        tmp_path,
    )
    assert code == 0, out[-4000:]
    # submitit composes every job itself: no snapshot is taken for it
    assert "the launcher starts 0 from the check's composition" in out
    done = finished(logs)
    assert len(done) == 2 and len(runs(logs)) == 2
    for k, m in done.items():
        assert stable(m) == pytest.approx(stable(sequential[2][k]), rel=1e-9)
    assert list((logs / TASK / "multirun").glob("*/.submitit"))


# ---------------------------------------------------------------------------- validation


def failed_sweep(root: Path, launcher: str, *grid: str) -> str:
    """Run a sweep that must fail before any work; its output, after asserting that no
    store (nor a half-made one) was created and no job started."""
    logs = root / "logs"
    extra = ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"]
    code, out = run_cli(
        [
            str(RUN),
            "-m",
            *grid,
            "quick=true",
            f"paths.log_dir={logs}",
            f"task_name={TASK}",
            *(extra if launcher == "joblib" else []),
        ],
        root,
        timeout=180,
    )
    assert code != 0
    assert not (logs / "mlflow.db").exists()  # no store, no job ran
    assert not list(logs.glob(".mlflow.db.*"))  # nor a half-made one
    assert "job 1 of" not in out and "Launching" not in out
    return out


@pytest.mark.parametrize("launcher", ["basic", "joblib"])
def test_a_bad_job_anywhere_in_the_grid_fails_before_any_work(tmp_path, launcher):
    # valid for the bioreactor (first job), invalid for the CSTR (PRBS low 90 > high 0.35)
    out = failed_sweep(
        tmp_path,
        launcher,
        "plant=bioreactor,cstr",
        "method=arx",
        "excitation.high=0.35",
    )
    assert "excitation.high" in out and "plant=cstr" in out


@pytest.mark.parametrize("launcher", ["basic", "joblib"])
def test_an_unknown_group_option_anywhere_fails_before_any_work(tmp_path, launcher):
    # reported as Hydra reports it (exit status 1); with joblib the store the sweeper
    # migrates during the check is not kept either
    out = failed_sweep(
        tmp_path, launcher, "plant=bioreactor,no_such_plant", "method=arx"
    )
    assert "Could not find 'plant/no_such_plant'" in out
