"""Remark 2 under model mismatch (issue 23, item 2): the mismatch runs get their own key
and table, stay out of the paper's tables, and decide the claim."""

from __future__ import annotations

import math

import pandas as pd

from nlsysid.config import compose
from nlsysid.experiment import run_job
from nlsysid.replication import mismatch
from nlsysid.replication.runs import load_runs, mismatch_label
from nlsysid.replication.stats import main_runs


def _run(plant, method, seed, rmse, mm="", status="ok"):
    return {
        "plant": plant,
        "excitation": "prbs",
        "method": method,
        "protocol": "holdout",
        "seed": seed,
        "status": status,
        "noise_snr": math.inf,
        "train_fraction": math.nan,
        "test_rmse": rmse,
        "mismatch": mm,
        "channels": "",
    }


def _frame(nl2sq_mis: float) -> pd.DataFrame:
    rows = []
    for s in (0, 1):
        rows += [
            _run("cstr", "nl2sq", s, 1e-9),
            _run("cstr", "ksindyc", s, 0.5),
            _run("cstr", "n3arx", s, 0.9),
            _run("cstr", "nl2sq", s, nl2sq_mis, mm="minus_dH x0.8"),
            _run("cstr", "nl2sq", s, nl2sq_mis, mm="linear_arrhenius"),
        ]
    return pd.DataFrame(rows)


def test_the_label_names_the_declared_parameter_and_mechanism():
    assert mismatch_label({}, "cstr") == ""
    assert mismatch_label({"method.mechanism": "null"}, "cstr") == ""
    assert (
        mismatch_label(
            {"method.mismatch_param": "declared", "method.mismatch_factor": "1.2"},
            "cstr",
        )
        == "minus_dH x1.2"
    )
    assert mismatch_label({"method.mechanism": "declared"}, "cstr") == (
        "linear_arrhenius"
    )


def test_mismatch_runs_stay_out_of_table4_and_fill_their_table():
    runs = _frame(2.0)
    grid = main_runs(runs, "holdout")
    assert (grid["mismatch"] == "").all() and len(grid) == 6
    t = mismatch.table(runs)
    assert set(t["mismatch"]) == {"minus_dH x0.8", "linear_arrhenius"}
    r = t.iloc[0]
    assert r["best_black_box"] == "ksindyc" and r["black_box_rmse"] == 0.5
    assert math.isclose(r["growth"], 2.0 / 1e-9)
    assert not r["nl2sq_better"]


def test_remark2_is_decided_by_the_mismatch_runs():
    lose = mismatch.claim_remark2_knowledge(mismatch.table(_frame(2.0)))
    assert lose.verdicts["holdout"] == "replicated"
    assert lose.verdicts["paper"] == "not testable"
    assert "grows" in lose.why["holdout"]
    win = mismatch.claim_remark2_knowledge(mismatch.table(_frame(0.1)))
    assert win.verdicts["holdout"] == "not replicated"
    none = mismatch.claim_remark2_knowledge(mismatch.table(_frame(0.1).iloc[:0]))
    assert none.verdicts["holdout"] == "not testable"


def test_a_diverged_mismatched_seed_counts_as_losing():
    runs = _frame(0.1)
    runs.loc[(runs["mismatch"] != "") & (runs["seed"] == 1), "status"] = "diverged"
    runs.loc[(runs["mismatch"] != "") & (runs["seed"] == 1), "test_rmse"] = math.inf
    t = mismatch.table(runs)
    assert (t["nl2sq_rmse"] == math.inf).all()
    assert not t["nl2sq_better"].any()


def test_a_mismatch_job_is_keyed_apart_from_the_exact_one(tracker):
    for extra in ([], ["experiment=mismatch_mechanism"]):
        base = ["quick=true", "tracking=none", "method=nl2sq", "protocol=holdout"]
        cfg = compose([*base, "plant=cstr", *extra])
        assert run_job(cfg, tracker).status == "ok"
    runs = load_runs(tracker.tracking_uri)
    assert sorted(runs["mismatch"]) == ["", "linear_arrhenius"]
    assert list(main_runs(runs, "holdout")["mismatch"]) == [""]
