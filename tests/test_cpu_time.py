"""The fit's CPU time: logged by every job, carried into the runs frame, and what the
paper's timing claims (Remark 1, Remark 3) are decided on; wall time only reported."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from nlsysid.config import compose
from nlsysid.experiment import METRICS, run_one
from nlsysid.plants import PAPER_PLANTS
from nlsysid.replication import claims
from nlsysid.replication.inputs import Inputs
from nlsysid.replication.labels import PROTOCOLS
from nlsysid.replication.runs import METRICS as RUN_METRICS
from nlsysid.replication.runs import RUN_COLUMNS, load_runs
from nlsysid.tracking import MLflowTracker

CELLS = [(p, e) for p in PAPER_PLANTS for e in ("step", "prbs")]
#: per method: (wall, CPU) seconds of the fit. Wall and CPU disagree on purpose: by wall
#: time kSINDYc is slowest and N3ARX fastest (as when a competing load slows one job),
#: by CPU time kSINDYc is fastest and N3ARX slowest
TAGS = {"plant": "cstr", "excitation": "step", "method": "arx", "protocol": "paper"}
TIMES = {"ksindyc": (30.0, 1.0), "nl2sq": (20.0, 5.0), "n3arx": (10.0, 50.0)}


def _runs(cpu: bool = True, seeds=(0, 1), change=None) -> pd.DataFrame:
    rows = []
    for pr in PROTOCOLS:
        for p, e in CELLS:
            for m, (wall, c) in TIMES.items():
                for s in seeds:
                    row = {
                        "protocol": pr,
                        "plant": p,
                        "excitation": e,
                        "method": m,
                        "seed": s,
                        "status": "ok",
                        "train_fraction": 0.7,
                        "noise_snr": math.inf,
                        "test_rmse": 1.0,
                        "test_fit_percent": 95.0,
                        "time_fit_s": wall + 0.1 * s,
                        "model_complexity": 4.0,
                    }
                    if cpu:
                        row["time_fit_cpu_s"] = c + 0.1 * s
                    if change is not None:
                        change(row)
                    rows.append(row)
    return pd.DataFrame(rows)


def _judge(name: str, runs: pd.DataFrame):
    return getattr(claims, name)(Inputs.of(runs))


@pytest.mark.parametrize("name", ["claim_remark1_time", "claim_remark3_time"])
def test_timing_claims_are_decided_on_cpu_time_not_wall_time(name):
    v = _judge(name, _runs())
    assert set(v.verdicts.values()) == {"replicated"}, v.why
    assert all(w.startswith("holds in 10 of 10") for w in v.why.values()), v.why
    # the evidence shows both clocks, CPU first
    cols = list(v.evidence.columns)
    assert "kSINDYc fit CPU" in cols and "kSINDYc fit wall" in cols
    assert cols.index("N3ARX fit CPU") < cols.index("kSINDYc fit wall")
    row = v.evidence.iloc[0]
    assert row["kSINDYc fit CPU"] == "1.05 ± 0.071 s"
    assert row["kSINDYc fit wall"] == "30.1 ± 0.071 s"


@pytest.mark.parametrize(
    ("name", "method", "cpu"),
    [("claim_remark1_time", "n3arx", 2.0), ("claim_remark3_time", "ksindyc", 10.0)],
)
def test_one_cell_breaking_on_cpu_time_breaks_the_claim(name, method, cpu):
    def change(row):
        if (row["plant"], row["excitation"], row["method"]) == ("cstr", "prbs", method):
            row["time_fit_cpu_s"] = cpu

    v = _judge(name, _runs(change=change))
    assert set(v.verdicts.values()) == {"not replicated"}
    assert all(w.startswith("holds in 9 of 10") for w in v.why.values()), v.why


@pytest.mark.parametrize("name", ["claim_remark1_time", "claim_remark3_time"])
def test_a_store_without_cpu_time_says_not_available(name):
    v = _judge(name, _runs(cpu=False))  # runs.csv of an older store: no column at all
    assert set(v.verdicts.values()) == {"not testable"}
    assert all("CPU fit time not available in 10 of 10" in w for w in v.why.values())
    assert set(v.evidence["holds"]) == {"not available"}
    assert set(v.evidence["kSINDYc fit CPU"]) == {"not available"}
    assert v.evidence["kSINDYc fit wall"].iloc[0] == "30.1 ± 0.071 s"


def test_a_run_lacking_cpu_time_in_one_cell_is_not_available_there():
    def change(row):
        if (row["plant"], row["method"], row["seed"]) == ("cstr", "nl2sq", 1):
            row["time_fit_cpu_s"] = math.nan  # e.g. one run from before the metric

    v = _judge("claim_remark3_time", _runs(change=change))
    assert set(v.verdicts.values()) == {"not testable"}
    assert all("not available in 2 of 10" in w for w in v.why.values()), v.why


def test_failed_runs_are_not_counted_as_missing_cpu_time():
    def change(row):
        if (row["plant"], row["method"], row["seed"]) == ("cstr", "nl2sq", 1):
            row.update(status="failed", time_fit_s=math.nan, time_fit_cpu_s=math.nan)

    v = _judge("claim_remark3_time", _runs(change=change))
    assert set(v.verdicts.values()) == {"replicated"}, v.why


def test_a_job_logs_the_fits_cpu_time():
    assert "time/fit_cpu_s" in METRICS
    m = run_one(compose(["method=arx", "quick=true", "tracking=none"]))
    assert math.isfinite(m["time/fit_cpu_s"]) and m["time/fit_cpu_s"] > 0


def _one_run(tmp_path, migrated_db, metrics: dict[str, float]) -> pd.DataFrame:
    """The runs frame of a store holding one run that logged ``metrics``."""
    db = tmp_path / "mlflow.db"
    db.write_bytes(migrated_db.read_bytes())
    uri = f"sqlite:///{db}"
    tracker = MLflowTracker(uri, "t", artifact_location=str(tmp_path / "art"))
    tracker.start_run("r", {**TAGS, "seed": "0", "status": "ok"})
    tracker.log_metrics(metrics)
    tracker.end_run()
    return load_runs(uri)


def test_the_runs_frame_carries_cpu_time(tmp_path, migrated_db):
    metrics = {"test/rmse": 0.1, "time/fit_s": 0.5, "time/fit_cpu_s": 0.25}
    runs = _one_run(tmp_path, migrated_db, metrics)
    assert RUN_METRICS["time/fit_cpu_s"] == "time_fit_cpu_s"
    assert "time_fit_cpu_s" in RUN_COLUMNS  # so runs.csv has it
    assert runs["time_fit_cpu_s"].iloc[0] == 0.25


def test_an_old_run_without_the_cpu_metric_reads_as_nan(tmp_path, migrated_db):
    runs = _one_run(tmp_path, migrated_db, {"test/rmse": 0.1, "time/fit_s": 0.5})
    assert runs["time_fit_s"].iloc[0] == 0.5
    assert math.isnan(runs["time_fit_cpu_s"].iloc[0])
