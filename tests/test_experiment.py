"""One job (``run_one``): metrics, seeds, outcomes, and what a run records in a real
SQLite MLflow store (compose API, in-process; tiny horizons through ``quick=true``),
a two-output job's per-channel metrics included."""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest
from omegaconf import OmegaConf

from nlsysid.config import build, compose
from nlsysid.experiment import (
    CHANNEL_METRICS,
    METRICS,
    channel_metrics,
    prepare_data,
    run_job,
    run_one,
    seed_streams,
)
from nlsysid.signals import Excitation
from nlsysid.tracking import NullTracker
from tests.mimo_plants import ToyMIMO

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
TAGS = (
    "plant",
    "excitation",
    "method",
    "protocol",
    "seed",
    "canm_level",
    "status",
    "code_version",
    "job_key",
)


def cfg_of(*overrides: str):
    return compose(["quick=true", "tracking=none", *overrides])


def stable(metrics: dict[str, float]) -> dict[str, float]:
    return {k: v for k, v in metrics.items() if not k.startswith("time/")}


# ---------------------------------------------------------------------------- metrics, seeds


def test_run_one_returns_every_metric():
    m = run_one(cfg_of("method=arx"))
    assert set(m) == set(METRICS) | set(channel_metrics(["T"]))  # the CSTR's output
    # one output: its channel's values are the aggregates, bit for bit
    assert all(m[f"{k}/T"] == m[k] for k in CHANNEL_METRICS)
    assert set(REQUIRED) <= set(m)
    assert all(math.isfinite(v) for v in m.values())
    assert m["data/n_train"] > m["data/n_test"] > 0  # the paper's 70/30
    assert m["data/excitation_order"] > 0  # the default excitation is a PRBS


def test_step_record_logs_excitation_order_zero():
    # the paper's step starts at the first sample: the training input is constant
    with pytest.warns(UserWarning, match="excitation order 0"):
        m = run_one(cfg_of("method=arx", "excitation=step"))
    assert m["data/excitation_order"] == 0
    assert math.isfinite(m["test/rmse"])


def test_same_seed_gives_the_same_metrics_bit_for_bit():
    a = run_one(cfg_of("method=nl2sq", "plant=bioreactor"))
    b = run_one(cfg_of("method=nl2sq", "plant=bioreactor"))
    assert stable(a) == stable(b)


def test_every_method_sees_identical_data():
    for extra in ([], ["noise=snr30", "protocol=holdout"]):
        data = [
            prepare_data(build(cfg_of(f"method={m}", "excitation=prbs", *extra)))
            for m in ("arx", "nl2sq", "n3arx")
        ]
        for d in data[1:]:
            for key in ("t", "u", "y", "x"):
                np.testing.assert_array_equal(
                    getattr(d.split.train, key), getattr(data[0].split.train, key)
                )
                np.testing.assert_array_equal(
                    getattr(d.split.test, key), getattr(data[0].split.test, key)
                )
            np.testing.assert_array_equal(d.split.train_mask, data[0].split.train_mask)
            np.testing.assert_array_equal(d.truth_test.y, data[0].truth_test.y)


def test_seed_streams_are_independent_and_fixed():
    a, b = seed_streams(0), seed_streams(1)
    assert list(a) == ["data", "fresh", "noise", "split", "fit"]
    draws = {k: np.random.default_rng(v).integers(1 << 30) for k, v in a.items()}
    assert len(set(draws.values())) == len(draws)
    assert np.random.default_rng(a["data"]).integers(1 << 30) != (
        np.random.default_rng(b["data"]).integers(1 << 30)
    )
    d0 = prepare_data(build(cfg_of("method=arx", "seed=0")))
    d1 = prepare_data(build(cfg_of("method=arx", "seed=1")))
    assert not np.array_equal(d0.clean.u, d1.clean.u)  # another PRBS draw


def test_noise_is_in_the_data_not_in_the_score():
    d = prepare_data(build(cfg_of("method=arx", "noise=snr20")))
    assert not np.array_equal(d.split.train.y, d.clean.y)
    np.testing.assert_array_equal(d.truth_test.y, d.clean.y)


def test_holdout_tests_on_a_fresh_realisation_and_fractions_shrink_the_data():
    d = prepare_data(build(cfg_of("method=arx", "protocol=holdout")))
    assert not np.array_equal(d.split.test.u, d.split.train.u)
    assert d.split.test_mask.all()
    full = run_one(cfg_of("method=arx", "protocol=holdout"))
    part = run_one(
        cfg_of("method=arx", "protocol=holdout", "protocol.train_fraction=0.5")
    )
    assert part["data/n_train"] < full["data/n_train"]


# ---------------------------------------------------------------------------- outcomes


def test_diverged_model_is_a_finished_run_with_infinite_rmse(tracker):
    cfg = cfg_of("method=arx", "method.divergence_factor=1e-6")
    res = run_job(cfg, tracker)
    assert res.status == "diverged"
    assert res.metrics["test/rmse"] == res.metrics["test/rmse/T"] == math.inf
    run = tracker.client.get_run(
        tracker.client.search_runs([tracker.experiment_id])[0].info.run_id
    )
    assert run.info.status == "FINISHED"
    assert run.data.tags["status"] == "diverged"
    # the SQL store holds the largest float for inf; reading maps it back
    assert run.data.metrics["test/rmse"] == pytest.approx(1.7976931348623157e308)
    assert tracker.lookup(res.key)["test/rmse"] == math.inf


def test_failed_job_is_recorded_and_returns(tracker):
    # valid settings that the data cannot support: the fit fails (out-of-range settings
    # fail earlier, in the config check, with no run at all)
    res = run_job(cfg_of("method=arx", "method.na=5000", "method.nb=5000"), tracker)
    assert res.status == "failed"
    assert set(res.metrics) == set(METRICS) | set(channel_metrics(["T"]))
    assert all(math.isnan(v) for v in res.metrics.values())
    (run,) = tracker.client.search_runs([tracker.experiment_id])
    assert run.info.status == "FAILED"
    assert run.data.tags["status"] == "failed"
    assert "fewer training samples than parameters" in run.data.tags["error"]
    names = {a.path for a in tracker.client.list_artifacts(run.info.run_id)}
    assert "error.txt" in names
    assert tracker.lookup(res.key) is None  # a failed job is tried again on a re-run


# ---------------------------------------------------------------------------- one MLflow run


def test_a_job_is_one_complete_mlflow_run(tracker):
    cfg = cfg_of("method=arx", "plant=three_tank", "excitation=step", "seed=3")
    res = run_job(cfg, tracker)
    assert res.status == "ok"
    (run,) = tracker.client.search_runs([tracker.experiment_id])
    assert run.info.status == "FINISHED"
    assert run.info.run_name == "three_tank-step-arx-s3"
    assert set(REQUIRED) <= set(run.data.metrics)
    p = run.data.params
    assert p["plant.dt"] == "10.0" and p["seed"] == "3" and p["method.nk"] == "1"
    assert p["excitation.t_step"] == "0.0" and p["protocol.train_fraction"] == "0.7"
    assert not any(k.endswith("_target_") for k in p)
    t = run.data.tags
    assert set(TAGS) <= set(t)
    assert (t["plant"], t["excitation"], t["method"], t["protocol"], t["seed"]) == (
        "three_tank",
        "step",
        "arx",
        "paper",
        "3",
    )
    assert t["canm_level"] in ("mild", "medium", "high") and t["job_key"] == res.key
    arts = {a.path for a in tracker.client.list_artifacts(run.info.run_id)}
    assert {"config.yaml", "summary.json", "predictions.csv", "figures"} <= arts
    figs = {a.path for a in tracker.client.list_artifacts(run.info.run_id, "figures")}
    assert figs == {"figures/true_vs_predicted.png"}
    local = tracker.client.download_artifacts(run.info.run_id, "predictions.csv")
    with open(local) as fh:
        rows = list(csv.DictReader(io.StringIO(fh.read())))
    assert list(rows[0]) == ["t", "u", "y_true", "y_pred", "test"]
    assert len(rows) == res.predictions.shape[0]


def test_a_finished_job_is_skipped(tracker):
    cfg = cfg_of("method=arx")
    first = run_job(cfg, tracker)
    again = run_job(cfg, tracker)
    assert again.status == "skipped"
    assert stable(again.metrics) == pytest.approx(stable(first.metrics), rel=1e-12)
    assert len(tracker.client.search_runs([tracker.experiment_id])) == 1


def test_null_tracker_runs_every_time():
    assert NullTracker().lookup("anything") is None


# ---------------------------------------------------------------------------- a MIMO job


@dataclass(frozen=True, kw_only=True)
class TwoInputSteps(Excitation):
    """Independent random levels in each input over the plant's ``prbs_range``, held for
    ``prbs_period`` (random amplitudes: a binary signal leaves u and u^2 collinear)."""

    name: ClassVar[str] = "steps2"

    def sample(self, t, *, plant, rng=None):
        lo, hi = plant.prbs_range
        k = np.floor((t - t[0]) / plant.prbs_period + 1e-9).astype(int)
        return rng.uniform(lo, hi, size=(int(k[-1]) + 1, plant.n_inputs))[k]


def test_a_mimo_job_logs_every_output_channel(tracker):
    cfg = compose(["quick=true", "tracking=none", "method=sindyc", "canm=none"])
    OmegaConf.update(
        cfg,
        "plant",
        {"_target_": f"{ToyMIMO.__module__}.ToyMIMO", "_convert_": "all"},
        merge=False,
    )
    OmegaConf.update(
        cfg, "excitation", {"_target_": f"{__name__}.TwoInputSteps"}, merge=False
    )
    cfg.run_name = "toy_mimo-steps2-sindyc-s0"
    res = run_job(cfg, tracker)
    assert res.status == "ok", res.error
    keys = channel_metrics(("x1", "x2"))
    assert "test/rmse/x1" in keys and "train/nrmse/x2" in keys
    assert set(METRICS) | set(keys) <= set(res.metrics)
    (run,) = tracker.client.search_runs([tracker.experiment_id])
    logged = run.data.metrics
    assert set(keys) <= set(logged)
    for k in ("rmse", "nrmse", "fit_percent", "r2"):
        assert logged[f"test/{k}/x1"] == pytest.approx(res.metrics[f"test/{k}/x1"])
    # the aggregates are the declared ones of the two channels
    r = np.array([logged["test/rmse/x1"], logged["test/rmse/x2"]])
    assert logged["test/rmse"] == pytest.approx(math.sqrt(np.mean(r**2)))
    fits = [logged["test/fit_percent/x1"], logged["test/fit_percent/x2"]]
    assert logged["test/fit_percent"] == pytest.approx(np.mean(fits))
    assert min(fits) > 99.0  # SINDYc's degree-2 library holds ToyMIMO exactly
    assert list(res.predictions.columns) == [
        "t",
        *("u", "u1"),
        *("y_true", "y_pred", "y_true1", "y_pred1"),
        "test",
    ]
    figs = {a.path for a in tracker.client.list_artifacts(run.info.run_id, "figures")}
    assert figs == {"figures/true_vs_predicted.png"}


# ---------------------------------------------------------------------------- nlsysid-table4


def test_table4_prints_the_layout_beside_the_paper(tmp_path, capsys):
    from nlsysid.cli.table4 import main

    out_csv = tmp_path / "t4.csv"
    assert (
        main(
            [
                "--quick",
                "--plants",
                "cstr",
                "three_tank",
                "--methods",
                "arx",
                "nl2sq",
                "--csv",
                str(out_csv),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    lines = text.splitlines()
    assert (
        "step" in lines[2]
        and "prbs" in lines[2]
        and lines[2].index("step") < lines[2].index("prbs")
    )
    assert lines[3].split("|")[1].split() == ["arx", "nl2sq"]
    body = [ln for ln in lines if ln.startswith(("cstr", "three_tank", "  paper"))]
    assert [ln.split("|")[0].strip() for ln in body] == [
        "cstr",
        "paper",
        "three_tank",
        "paper",
    ]
    assert "2.493e-04" in body[1]  # the printed CSTR step NL2SQ value
    rows = list(csv.DictReader(out_csv.open()))
    assert len(rows) == 8
    assert {r["method"] for r in rows} == {"arx", "nl2sq"}
    r = next(
        r
        for r in rows
        if (r["plant"], r["excitation"], r["method"]) == ("cstr", "step", "nl2sq")
    )
    assert float(r["paper_rmse"]) == 2.493e-4 and float(r["test_rmse"]) > 0
