"""The regime search for Table 4 (issue 23, item 3) on synthetic runs frames: the score,
the choice of the best regime, the ranking check, coverage flags and the rule for
diverged and failed runs."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from nlsysid.methods import PAPER_METHODS
from nlsysid.replication import paper
from nlsysid.replication.formatting import write_table
from nlsysid.replication.regimes import (
    ALL,
    NO_RANKING,
    regime_section,
    regime_summary,
    regime_table,
    regime_wide,
)

T4 = paper.tables()["table4"]
PAPER = ("paper", math.inf, 0.7)
NOISY = ("holdout", 30.0, 1.0)


def _runs(regime, factor=1.0, excitations=("step", "prbs"), seeds=(0, 1), rmse=None):
    """Every printed cell of ``excitations`` under ``regime``, each RMSE the printed one
    times ``factor`` (or ``rmse(plant, excitation, method)``)."""
    protocol, snr, frac = regime
    rows = []
    for e in excitations:
        for p, by_method in T4[e].items():
            for m in PAPER_METHODS:
                v = by_method[m] * factor if rmse is None else rmse(p, e, m)
                rows += [
                    {
                        "plant": p,
                        "excitation": e,
                        "method": m,
                        "protocol": protocol,
                        "seed": s,
                        "status": "ok",
                        "train_fraction": frac,
                        "noise_snr": snr,
                        "test_rmse": v,
                        "data_n_train": 700.0,
                        "mismatch": "",
                        "channels": "",
                    }
                    for s in seeds
                ]
    return pd.DataFrame(rows)


def _row(t, regime, method):
    sel = (
        (t["protocol"] == regime[0])
        & (t["noise_snr"] == regime[1])
        & (t["train_fraction"] == regime[2])
        & (t["method"] == method)
    )
    assert sel.sum() == 1
    return t[sel].iloc[0]


def test_a_regime_equal_to_the_paper_scores_zero_and_is_chosen():
    runs = pd.concat([_runs(NOISY, factor=10.0), _runs(PAPER)], ignore_index=True)
    t = regime_table(runs)
    assert len(t) == 2 * (len(PAPER_METHODS) + 1)
    for m in (*PAPER_METHODS, ALL):
        assert _row(t, PAPER, m)["median_abs_log10_ratio"] == pytest.approx(0.0)
        assert _row(t, NOISY, m)["median_abs_log10_ratio"] == pytest.approx(1.0)
        assert _row(t, NOISY, m)["median_log10_ratio"] == pytest.approx(1.0)
    assert _row(t, PAPER, ALL)["n_scored"] == 30
    s = regime_summary(t)
    assert s["n_regimes"] == 2
    for m in (*PAPER_METHODS, ALL):
        assert s["best"][m]["regime"] == "paper, noise-free, 70 % of the record"
        assert s["best"][m]["median_abs_log10_ratio"] == pytest.approx(0.0)
        assert not s["best"][m]["partial"]


def test_the_ranking_check_matches_a_frame_built_to_match():
    # ours 100x the paper's everywhere: the score is poor, the ranking is the paper's
    t = regime_table(_runs(PAPER, factor=100.0))
    r = _row(t, PAPER, ALL)
    assert (r["n_ranked"], r["n_best_match"]) == (10, 10)
    assert r["order_match"] and r["ranking_match"]
    s = regime_summary(t)
    assert s["ranking_matched"]
    assert s["ranking_regimes"] == ["paper, noise-free, 70 % of the record"]
    text = regime_section(t)
    assert NO_RANKING not in text
    assert "reproduced in: paper, noise-free" in text


def test_the_ranking_check_says_does_not_when_the_grey_box_always_wins():
    # the exact-model degeneracy: NL2SQ far below everything, the others as printed
    def rmse(p, e, m):
        return 1e-12 if m == "nl2sq" else T4[e][p][m]

    t = regime_table(_runs(PAPER, rmse=rmse))
    r = _row(t, PAPER, ALL)
    printed_nl2sq_best = sum(
        min(PAPER_METHODS, key=lambda m: T4[e][p][m]) == "nl2sq"
        for e in T4
        for p in T4[e]
    )
    assert r["n_best_match"] == printed_nl2sq_best < r["n_ranked"] == 10
    assert not r["ranking_match"]
    s = regime_summary(t)
    assert not s["ranking_matched"] and s["ranking_regimes"] == []
    assert "no regime reproduces the paper's ranking" in regime_section(t).lower()


def test_the_order_alone_can_fail_the_ranking():
    # the paper's best method wins every cell, but elsewhere N3ARX < kSINDYc < NL2SQ,
    # so the order by median RMSE is not the paper's (NL2SQ < kSINDYc < N3ARX)
    other = {"n3arx": 1e-3, "ksindyc": 1e-2, "nl2sq": 1e-1}

    def rmse(p, e, m):
        best = min(PAPER_METHODS, key=lambda k: T4[e][p][k])
        return 1e-9 if m == best else other[m]

    t = regime_table(_runs(PAPER, rmse=rmse))
    r = _row(t, PAPER, ALL)
    assert r["n_best_match"] == r["n_ranked"] == 10
    assert r["order_ours"] == "N3ARX < kSINDYc < NL2SQ"
    assert r["order_paper"] == "NL2SQ < kSINDYc < N3ARX"
    assert not r["order_match"] and not r["ranking_match"]
    assert NO_RANKING in regime_section(t)


def test_a_regime_covering_fewer_cells_is_flagged():
    runs = pd.concat(
        [_runs(PAPER, factor=10.0), _runs(NOISY, excitations=("prbs",))],
        ignore_index=True,
    )
    t = regime_table(runs)
    part, full = _row(t, NOISY, ALL), _row(t, PAPER, ALL)
    assert part["partial"] and part["n_cells"] == 5
    assert part["coverage"] == "PRBS only, 5 of 10 cells"
    assert not full["partial"] and full["coverage"] == "all 10 cells"
    s = regime_summary(t)
    # the PRBS-only regime scores best, and says so; the best over all cells is the other
    assert s["best"][ALL]["partial"]
    assert s["best"][ALL]["coverage"] == "PRBS only, 5 of 10 cells"
    assert s["best_full"][ALL]["regime"] == "paper, noise-free, 70 % of the record"
    assert s["best_full"][ALL]["median_abs_log10_ratio"] == pytest.approx(1.0)
    assert "PRBS only, 5 of 10 cells" in regime_section(t)


def test_failed_and_diverged_runs_are_counted_not_scored():
    runs = _runs(PAPER, factor=10.0)
    cell = (runs["plant"] == "cstr") & (runs["method"] == "ksindyc")
    step, prbs = runs["excitation"] == "step", runs["excitation"] == "prbs"
    # CSTR step: seed 0 diverged, seed 1 fine -> scored on seed 1
    runs.loc[cell & step & (runs["seed"] == 0), ["status", "test_rmse"]] = [
        "diverged",
        math.inf,
    ]
    # CSTR PRBS: both seeds failed -> counted, the cell has no kSINDYc score
    runs.loc[cell & prbs, ["status", "test_rmse"]] = ["failed", math.nan]
    t = regime_table(runs)
    r = _row(t, PAPER, "ksindyc")
    assert (r["n_runs"], r["n_diverged"], r["n_failed"]) == (20, 1, 2)
    assert r["n_scored"] == 9 and r["n_cells"] == 10
    assert r["median_abs_log10_ratio"] == pytest.approx(1.0)
    a = _row(t, PAPER, ALL)
    assert (a["n_diverged"], a["n_failed"], a["n_scored"]) == (1, 2, 29)
    # the best-in-cell rule counts the diverged seed as +inf; the PRBS cell is ranked
    # too (kSINDYc ranks last there), so both still count
    assert a["n_ranked"] == 10


def test_realistic_runs_join_the_holdout_regime_and_other_runs_stay_out():
    holdout = _runs(NOISY, excitations=("prbs",), seeds=(0,))
    realistic = _runs(NOISY, factor=100.0, excitations=("prbs",), seeds=(0, 1))
    realistic["protocol"] = "realistic"
    mimo = _runs(NOISY, excitations=("prbs",), seeds=(2,)).assign(channels="y1;y2")
    mis = _runs(NOISY, excitations=("prbs",), seeds=(2,)).assign(mismatch="x0.8")
    sindyc = _runs(NOISY, excitations=("prbs",)).assign(method="sindyc")
    t = regime_table(pd.concat([holdout, realistic, mimo, mis, sindyc]))
    assert set(t["protocol"]) == {"holdout"} and set(t["method"]) == {
        *PAPER_METHODS,
        ALL,
    }
    r = _row(t, NOISY, "nl2sq")
    assert r["run_protocols"] == "holdout+realistic"
    assert r["n_runs"] == 15  # 5 cells: the holdout seed 0, the realistic seeds 0, 1
    # seed 0 (run twice): mean of 1x and 100x = 50.5x; seed 1: 100x -> mean 75.25x
    assert r["median_log10_ratio"] == pytest.approx(math.log10((50.5 + 100.0) / 2))


def test_a_given_table4_and_an_empty_frame():
    mine = {"prbs": {"cstr": {"ksindyc": 0.1, "n3arx": 1.0, "nl2sq": 0.01}}}
    runs = _runs(PAPER, excitations=("prbs",), rmse=lambda p, e, m: 1.0)
    t = regime_table(runs, mine)
    assert set(t["n_cells"]) == {1} and _row(t, PAPER, ALL)["coverage"] == (
        "all 1 cells"
    )
    assert _row(t, PAPER, "nl2sq")["median_abs_log10_ratio"] == pytest.approx(2.0)
    empty = regime_table(runs.iloc[:0])
    assert empty.empty and regime_summary(empty)["ranking_matched"] is False
    assert "No runs" in regime_section(empty)


def test_the_written_table_reads_back_to_the_same_section(tmp_path):
    runs = pd.concat(
        [_runs(PAPER, factor=10.0), _runs(NOISY, excitations=("prbs",))],
        ignore_index=True,
    )
    t = regime_table(runs)
    write_table(t, tmp_path, "regime_search", wide=regime_wide(t))
    back = pd.read_csv(tmp_path / "regime_search.csv")
    assert regime_section(back) == regime_section(t)
    assert regime_summary(back) == regime_summary(t)
    assert "PRBS only" in (tmp_path / "regime_search.md").read_text()
