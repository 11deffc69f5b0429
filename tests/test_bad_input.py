"""Bad input and faults through the real commands (issue 25, items 1, 5, 6 and 7).

Every case runs the console command as a user would (a real Hydra command line, a real
SQLite MLflow store, real processes) in a fresh working directory under ``tmp_path``, so
the default paths (``paths.root_dir: ${hydra:runtime.cwd}``) are the ones exercised. The
README's "Bad input and faults" table lists each case with the test that covers it.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from nlsysid.config import ConfigError, build, compose
from nlsysid.tracking import FLOAT_MAX

BIN = Path(sys.executable).parent
TASK = "bad_input"


def cli(*args: str, cwd: Path, timeout: float = 300) -> tuple[int, str, str]:
    """Run a console command in ``cwd``: ``(exit status, stdout, stderr)``."""
    proc = subprocess.run(
        [str(BIN / args[0]), *args[1:]],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    return proc.returncode, proc.stdout, proc.stderr


def one_line_error(code: int, out: str, err: str, *words: str) -> str:
    """Assert exit status 2 and a single stderr line naming ``words``; return it."""
    assert code == 2, out[-2000:] + err[-2000:]
    assert "Traceback" not in out + err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def runs(db: Path, task: str = TASK) -> list:
    client = MlflowClient(f"sqlite:///{db}")
    exp = client.get_experiment_by_name(task)
    return [] if exp is None else client.search_runs([exp.experiment_id])


# ---------------------------------------------------------------------------- item 1


def sweep_in(cwd: Path, *overrides: str) -> str:
    """``nlsysid-run -m <overrides>`` in ``cwd``, default paths: its output (it must
    succeed)."""
    code, out, err = cli("nlsysid-run", "-m", *overrides, cwd=cwd)
    assert code == 0, (out + err)[-4000:]
    return out + err


@pytest.mark.e2e
def test_readme_submitit_command_with_default_paths(tmp_path):
    # the README's form, paths.log_dir left at its default (./logs of the cwd)
    out = sweep_in(
        tmp_path,
        "plant=cstr",
        "method=ksindyc,sindyc",
        "seed=0",
        "quick=true",
        "hydra/launcher=submitit_local",
    )
    assert "HydraConfig was not set" not in out
    assert "sweep of 2 jobs" in out  # Progress resolved the sweep directory
    done = runs(tmp_path / "logs" / "mlflow.db", "dev_quick")
    assert sorted((r.data.tags["method"], r.info.status) for r in done) == [
        ("ksindyc", "FINISHED"),
        ("sindyc", "FINISHED"),
    ]
    (sweep,) = (tmp_path / "logs" / "dev_quick" / "multirun").iterdir()
    assert (sweep / ".submitit").is_dir()


@pytest.mark.e2e
def test_default_path_multirun_counts_its_jobs(tmp_path):
    out = sweep_in(tmp_path, "method=arx", "seed=0,1", "quick=true", "tracking=none")
    assert "raised InterpolationResolutionError" not in out  # Hydra's warning
    assert "job 1 of 2" in out and "2 of 2 finished" in out
    assert "of ?" not in out


# ---------------------------------------------------------------------------- item 5

#: overrides | the key the message must name: the whole config is checked before any
#: job; composed and built here, the command-line runs below go through nlsysid-run
BAD_CONFIGS = [
    (row.split("|")[0].split(), row.split("|")[1].strip())
    for row in """
quick=no                                            | quick
quick=off                                           | quick
quick=maybe                                         | quick
quick=1                                             | quick
validate_sweep=maybe                                | validate_sweep
artifacts.figure=no                                 | artifacts.figure
+artifacts.table=true                               | artifacts.table
+nosuchtopkey=1                                     | nosuchtopkey
task_name=                                          | task_name
tags=paper                                          | tags
max_failures=0                                      | max_failures
+tracking.foo=1                                     | tracking.foo
tracking=none +tracking.foo=1                       | tracking.foo
tracking.tracking_uri=5                             | tracking.tracking_uri
seed=-1                                             | seed
excitation.kind=foo                                 | excitation.kind
excitation=step excitation.t_step_fraction=1.5      | t_step_fraction
canm.band=2                                         | canm.band
canm.point=foo                                      | canm.point
protocol.train_fraction=1.5                         | protocol.train_fraction
noise=snr20 noise.snr_db=inf                        | noise.snr_db
method=n3arx method.solver=foo                      | method.solver
""".strip().splitlines()
]


@pytest.mark.parametrize(("overrides", "key"), BAD_CONFIGS)
def test_a_bad_value_is_refused_naming_its_key(overrides, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        build(compose(overrides))


def test_sindyc_degree_outside_the_documented_range_is_refused():
    with pytest.raises(ConfigError, match=r"method\.degree"):
        build(compose(["method=sindyc", "method.degree=7"]))


def test_good_booleans_still_compose():
    for text, value in (("true", True), ("false", False)):
        cfg = compose([f"quick={text}"])
        build(cfg)
        assert cfg.quick is value


@pytest.mark.parametrize(
    ("args", "key"),
    [
        (("quick=no",), "quick"),
        (("-m", "quick=maybe", "seed=0,1"), "quick"),
        (("+nosuchtopkey=1",), "nosuchtopkey"),
        (("-m", "+nosuchtopkey=1"), "nosuchtopkey"),
    ],
)
def test_the_command_refuses_a_bad_value_before_any_job(tmp_path, args, key):
    code, out, err = cli("nlsysid-run", *args, "method=arx", cwd=tmp_path)
    line = one_line_error(code, out, err, "invalid config, no job started")
    assert line.split("no job started: ")[1].startswith(f"{key}: ")
    assert not (tmp_path / "logs" / "mlflow.db").exists()  # no store, no job


# ---------------------------------------------------------------------------- item 6


def test_canm_negative_seed(tmp_path):
    one_line_error(
        *cli("nlsysid-canm", "--seed", "-3", "--plants", "cstr", cwd=tmp_path),
        "--seed",
    )


def test_canm_csv_under_a_file(tmp_path):
    (tmp_path / "afile").write_text("")
    one_line_error(
        *cli("nlsysid-canm", "--csv", "afile/t.csv", "--plants", "cstr", cwd=tmp_path),
        "--csv",
    )


def test_replicate_report_into_a_new_folder(tmp_path):
    out = tmp_path / "new" / "folder"
    code, _, err = cli("nlsysid-replicate", "report", "--out", str(out), cwd=tmp_path)
    assert code == 0, err[-3000:]
    assert (out / "REPORT.md").is_file() and (out / "metrics.json").is_file()


def test_replicate_out_under_a_file(tmp_path):
    (tmp_path / "afile").write_text("")
    one_line_error(
        *cli("nlsysid-replicate", "report", "--out", "afile/x", cwd=tmp_path), "--out"
    )


def test_replicate_plain_path_tracking_uri(tmp_path):
    one_line_error(
        *cli("nlsysid-replicate", "--tracking-uri", str(tmp_path), cwd=tmp_path),
        "--tracking-uri",
    )


@pytest.mark.e2e
def test_cascaded_tanks_bad_csv(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    one_line_error(
        *cli(
            "nlsysid-cascaded-tanks",
            "--data-dir",
            str(bad),
            "--out",
            str(tmp_path / "ct"),
            cwd=tmp_path,
        ),
        "--data-dir",
        "missing column",
    )


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("tracking.tracking_uri=foo://bar", "tracking.tracking_uri"),
        (
            "tracking.tracking_uri=sqlite:///{tmp}/afile/mlflow.db",
            "tracking.tracking_uri",
        ),
        ("tracking.experiment_name=", "tracking.experiment_name"),
    ],
)
def test_single_run_with_an_unusable_tracking_store(tmp_path, override, key):
    (tmp_path / "afile").write_text("")
    code, out, err = cli(
        "nlsysid-run",
        "method=arx",
        "quick=true",
        override.format(tmp=tmp_path),
        cwd=tmp_path,
    )
    one_line_error(code, out, err, key, "no job started")


# ---------------------------------------------------------------------------- item 7

FAILING = (  # a valid config whose fit fails: 2 training samples for ARX's parameters
    "method=arx",
    "quick=true",
    "protocol=chronological",
    "protocol.train_fraction=0.001",
)


def job_command(logs: Path, *overrides: str) -> tuple[str, ...]:
    return ("nlsysid-run", *overrides, f"paths.log_dir={logs}", f"task_name={TASK}")


ORPHAN = f"""
import os, signal, sys
from nlsysid.config import compose, job_key
from nlsysid.tracking import MLflowTracker
logs = sys.argv[1]
cfg = compose(["method=arx", "quick=true", "paths.log_dir=" + logs, "task_name={TASK}"])
tr = MLflowTracker("sqlite:///" + logs + "/mlflow.db", "{TASK}")
tr.start_run("orphan", {{"job_key": job_key(cfg), "status": "running"}})
os.kill(os.getpid(), signal.SIGKILL)  # as a job killed mid-work leaves its run
"""


@pytest.mark.e2e
def test_an_orphan_marked_killed_is_not_counted_as_running(tmp_path, migrated_db):
    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / "mlflow.db").write_bytes(migrated_db.read_bytes())
    proc = subprocess.run([sys.executable, "-c", ORPHAN, str(logs)], timeout=120)
    assert proc.returncode == -9
    (orphan,) = runs(logs / "mlflow.db")
    assert orphan.info.status == "RUNNING"
    code, _, err = cli(*job_command(logs, "method=arx", "quick=true"), cwd=tmp_path)
    assert code == 0, err[-3000:]
    by_id = {r.info.run_id: r for r in runs(logs / "mlflow.db")}
    assert len(by_id) == 2
    old = by_id[orphan.info.run_id]
    assert old.info.status == "KILLED" and old.data.tags["orphaned"] == "true"
    assert old.data.tags["status"] == "killed"
    client = MlflowClient(f"sqlite:///{logs / 'mlflow.db'}")
    exp = client.get_experiment_by_name(TASK).experiment_id
    live = client.search_runs([exp], filter_string="tags.status = 'running'")
    assert live == []  # the README's filters no longer count it


@pytest.mark.e2e
def test_failed_jobs_are_retried_unless_capped(tmp_path, migrated_db):
    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / "mlflow.db").write_bytes(migrated_db.read_bytes())

    def failed_runs() -> int:
        return sum(r.info.status == "FAILED" for r in runs(logs / "mlflow.db"))

    for n in (1, 2):  # the default (max_failures=null): every resume runs it again
        code, out, err = cli(*job_command(logs, "-m", *FAILING), cwd=tmp_path)
        assert code == 0, err[-3000:]
        assert failed_runs() == n
    code, out, err = cli(
        *job_command(logs, "-m", *FAILING, "max_failures=2"), cwd=tmp_path
    )
    assert code == 0, err[-3000:]
    assert failed_runs() == 2  # capped: no third FAILED run
    assert "not run again: 2 FAILED run(s) in the store" in out + err


@pytest.mark.e2e
def test_a_diverged_rmse_is_stored_as_the_largest_float_and_read_back_as_inf(
    tmp_path, migrated_db
):
    from nlsysid.replication.runs import load_runs

    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / "mlflow.db").write_bytes(migrated_db.read_bytes())
    code, _, err = cli(
        *job_command(logs, "method=arx", "quick=true", "method.divergence_factor=1e-6"),
        cwd=tmp_path,
    )
    assert code == 0, err[-3000:]
    (run,) = runs(logs / "mlflow.db")
    assert run.data.tags["status"] == "diverged"
    # MLflow's SQL store cannot hold inf (sanitize_metric_value): the largest float
    assert run.data.metrics["test/rmse"] == FLOAT_MAX
    frame = load_runs(f"sqlite:///{logs / 'mlflow.db'}", [TASK])
    assert frame["test_rmse"].tolist() == [math.inf]
