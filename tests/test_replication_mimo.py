"""The report's MIMO section (issue 24): a MIMO job's per-output metrics and Δ0 pairs
reach the runs frame, stay out of the paper's tables, and fill their own section."""

from __future__ import annotations

import math

import pandas as pd
from omegaconf import OmegaConf

from nlsysid.config import compose
from nlsysid.experiment import run_job
from nlsysid.replication import mimo
from nlsysid.replication.runs import channels_of, load_runs
from nlsysid.replication.stats import main_runs, siso_runs
from tests.mimo_plants import ToyMIMO


def _job(tracker, *overrides: str, toy: bool = True):
    cfg = compose(["quick=true", "tracking=none", *overrides])
    if toy:
        OmegaConf.update(
            cfg,
            "plant",
            {"_target_": f"{ToyMIMO.__module__}.ToyMIMO", "_convert_": "all"},
            merge=False,
        )
    res = run_job(cfg, tracker)
    assert res.status == "ok", res.error
    return res


def test_a_mimo_run_fills_the_mimo_section_and_stays_out_of_table4(tracker):
    _job(tracker, "method=arx", "protocol=holdout", "excitation=prbs")
    _job(tracker, "method=arx", "protocol=holdout", "plant=cstr", toy=False)
    runs = load_runs(tracker.tracking_uri)
    assert set(runs["plant"]) == {"toy_mimo", "cstr"}
    ch = channels_of(runs.loc[runs["plant"] == "toy_mimo", "channels"].iloc[0])
    assert {"test/fit_percent/x1", "test/fit_percent/x2"} <= set(ch)
    assert {"canm/delta0/u1/x1", "canm_level/u2/x2"} <= set(ch)
    assert runs.loc[runs["plant"] == "cstr", "channels"].iloc[0] == ""

    # the paper's tables read the SISO run only
    assert list(siso_runs(runs)["plant"]) == ["cstr"]
    assert set(main_runs(runs, "holdout")["plant"]) == {"cstr"}

    score = mimo.scores(runs)
    assert set(score["output"]) == {"x1", "x2", "aggregate"}
    agg = score[score["output"] == "aggregate"].iloc[0]
    per = score[score["output"] != "aggregate"]["fit_mean"]
    assert math.isclose(agg["fit_mean"], per.mean(), rel_tol=1e-9)

    d0 = mimo.delta0_matrix(runs)
    assert len(d0) == 4 and set(d0["input"]) == {"u1", "u2"}
    # every ToyMIMO pair responds (u2 reaches x1 through b x1 x2): each has a class
    assert d0["level"].map(lambda v: isinstance(v, str) and v != "").all()

    text = mimo.section(score, d0)
    assert "fit % x1" in text and "fit % x2" in text
    assert "Δ0 per input-output pair" in text and "toy_mimo" in text


def test_the_section_says_when_there_are_no_mimo_runs():
    empty = pd.DataFrame(columns=mimo._SCORE_COLUMNS)
    assert "No runs of a MIMO plant" in mimo.section(
        empty, pd.DataFrame(columns=mimo._DELTA0_COLUMNS)
    )


def test_a_diverged_output_is_reported_as_diverged():
    runs = pd.DataFrame(
        {
            "plant": ["p", "p"],
            "excitation": ["prbs", "prbs"],
            "protocol": ["holdout", "holdout"],
            "method": ["arx", "arx"],
            "seed": [0, 1],
            "status": ["ok", "diverged"],
            "noise_snr": [math.inf, math.inf],
            "test_fit_percent": [90.0, -math.inf],
            "test_rmse": [0.1, math.inf],
            "channels": [
                '{"test/fit_percent/a": 95.0, "test/fit_percent/b": 85.0, '
                '"test/rmse/a": 0.1, "test/rmse/b": 0.1}',
                '{"test/fit_percent/a": 95.0, "test/fit_percent/b": "-inf", '
                '"test/rmse/a": 0.1, "test/rmse/b": "inf"}',
            ],
        }
    )
    score = mimo.scores(runs)
    b = score[score["output"] == "b"].iloc[0]
    assert b["fit_mean"] == -math.inf and b["n_diverged"] == 1
    a = score[score["output"] == "a"].iloc[0]
    assert a["fit_mean"] == 95.0 and a["n_diverged"] == 0
    assert "diverged" in mimo.section(score, pd.DataFrame())
