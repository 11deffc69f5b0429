"""A sweep on a real SLURM cluster: the README's command, one job cancelled with
``scancel``, and the same command again (issue 25, "Sweeps on a real SLURM cluster").

Needs a cluster that answers ``sinfo`` and ``sacct`` here: ``.ci/setup_slurm.sh``
starts a single-node one (CI runs it, then these tests, from ``.ci/run``); elsewhere the
tests skip. The jobs are quick ARX jobs; the store is the default SQLite one (one
machine, one file system).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

BIN = Path(sys.executable).parent
PARTITION = "debug"  # .ci/setup_slurm.sh's partition


def _cluster_up() -> bool:
    if shutil.which("sinfo") is None or shutil.which("sacct") is None:
        return False
    try:
        states = subprocess.run(
            ["sinfo", "-h", "-p", PARTITION, "-o", "%T"],
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.split()
        sacct = subprocess.run(["sacct", "-n", "-X"], capture_output=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return False
    return any(s in ("idle", "mixed", "allocated") for s in states) and (
        sacct.returncode == 0
    )


pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not _cluster_up(),
        reason="no SLURM cluster with accounting here (.ci/setup_slurm.sh starts one)",
    ),
]

#: the README's SLURM command, with the partition .ci/setup_slurm.sh makes and quick
#: ARX jobs; tracking is the default SQLite store
SWEEP = [
    "nlsysid-run",
    "-m",
    "method=arx",
    "seed=0,1,2",
    "quick=true",
    "hydra/launcher=slurm",
    f"hydra.launcher.partition={PARTITION}",
]


def _runs(db: Path) -> list:
    client = MlflowClient(f"sqlite:///{db}")
    exp = client.get_experiment_by_name("dev_quick")
    return [] if exp is None else client.search_runs([exp.experiment_id])


def _array_id(cwd: Path) -> str | None:
    """The SLURM array of the sweep under ``cwd`` (its submitit folder is named so)."""
    for folder in (cwd / "logs").glob("dev_quick/multirun/*/.submitit/*"):
        if "_" not in folder.name and folder.name.isdigit():
            return folder.name
    return None


def _cancel_a_running_job(cwd: Path, proc: subprocess.Popen, limit: float = 240) -> str:
    """``scancel`` the first job of the sweep that SLURM starts, at once (it is still
    importing: a job takes seconds to import and then seconds to run); its seed (the
    sweep's job k is array task k and seed k: one method, so the order is the
    command's)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < limit and proc.poll() is None:
        array = _array_id(cwd)
        running = (
            array
            and subprocess.run(
                ["squeue", "-h", "-r", "-j", array, "-t", "RUNNING", "-o", "%i"],
                capture_output=True,
                text=True,
                timeout=30,
            ).stdout.split()
        )
        if running:
            subprocess.run(["scancel", running[0]], check=True, timeout=30)
            return running[0].split("_")[1]
        time.sleep(0.1)
    pytest.fail(f"no job started within {limit} s: {proc.poll()=}")


def _state(job: str) -> str:
    out = subprocess.run(
        ["sacct", "-n", "-X", "-P", "-o", "State", "-j", job],
        capture_output=True,
        text=True,
        timeout=30,
    ).stdout
    return out.strip()


def test_readme_slurm_sweep_survives_a_cancelled_job_and_resumes(tmp_path):
    command = [str(BIN / SWEEP[0]), *SWEEP[1:]]
    log = (tmp_path / "first.log").open("w")
    proc = subprocess.Popen(command, cwd=tmp_path, stdout=log, stderr=subprocess.STDOUT)
    try:
        seed = _cancel_a_running_job(tmp_path, proc)
        code = proc.wait(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    first = (tmp_path / "first.log").read_text()
    array = _array_id(tmp_path)
    assert _state(f"{array}_{seed}").startswith("CANCELLED"), first[-3000:]
    # the sweep waited for the other jobs and named the cancelled one, with its record
    assert code == 1, first[-3000:]
    assert "1 of 3 jobs did not finish" in first, first[-3000:]
    assert f"seed={seed}" in first.split("did not finish")[1]
    (record,) = tmp_path.glob("logs/dev_quick/multirun/*/failed_jobs.jsonl")
    assert f"seed={seed}" in record.read_text()
    db = tmp_path / "logs" / "mlflow.db"
    done = {r.data.tags["seed"] for r in _runs(db) if r.info.status == "FINISHED"}
    assert done == {"0", "1", "2"} - {seed}

    # the same command again: the cancelled job runs, the others are skipped
    again = subprocess.run(
        command, cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert again.returncode == 0, (again.stdout + again.stderr)[-3000:]
    runs = _runs(db)
    finished = sorted(r.data.tags["seed"] for r in runs if r.info.status == "FINISHED")
    assert finished == ["0", "1", "2"]  # nothing lost, nothing run twice
    left = [r for r in runs if r.info.status != "FINISHED"]
    # the cancelled job's first run, if it had started one, is an orphan marked KILLED
    assert all(r.info.status == "KILLED" for r in left), [r.info for r in left]
    assert all(r.data.tags["seed"] == seed for r in left)
    assert all(r.data.tags.get("status") == "killed" for r in left)
