"""The paper's claims and the Tables 5-6 agreement rules on hand-built runs (no MLflow).

Every claim rule is made to hold and made to fail on a small synthetic tidy runs frame;
the failing frame breaks the rule in as few cells as it takes, so the counts behind the
verdict are checked too. Every agreement rule is checked on both sides of its threshold.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable

import pandas as pd
import pytest

from nlsysid.plants import PAPER_PLANTS
from nlsysid.replication import claims, paper, stats, tables
from nlsysid.replication.agreement import (
    DELTA0_RTOL,
    OP_RTOL,
    delta0_agrees,
    operating_point_agrees,
    same_best,
    same_class,
    table56_rows,
    table56_verdicts,
    verdict_of,
)
from nlsysid.replication.inputs import Inputs
from nlsysid.replication.labels import NOISY_PROTOCOLS, PROTOCOLS
from nlsysid.replication.tables import table56

EXCS = ("step", "prbs")
CELLS = [(p, e) for p in PAPER_PLANTS for e in EXCS]
#: per method: test RMSE, test fit %, fit time (s), active terms - kSINDYc best and
#: fastest, N3ARX worst and slowest, every method accurate (fit >= 90)
BASE = {
    "ksindyc": {"rmse": 1.0, "fit": 95.0, "fit_s": 1.0, "terms": 4.0},
    "nl2sq": {"rmse": 2.0, "fit": 93.0, "fit_s": 5.0, "terms": 6.0},
    "n3arx": {"rmse": 3.0, "fit": 91.0, "fit_s": 50.0, "terms": 30.0},
    "sindyc": {"rmse": 1.5, "fit": 94.0, "fit_s": 0.5, "terms": 12.0},
}
DEFAULT_FRACTION = 0.7
#: the SNR (dB) of the realistic protocol's synthetic runs
REALISTIC_SNR = 30.0
Tweak = Callable[[str, str, str, dict], dict]


def _row(plant, exc, method, protocol, *, seed=0, fraction=DEFAULT_FRACTION, **v):
    status = v.get("status", "ok")
    return {
        "protocol": protocol,
        "plant": plant,
        "excitation": exc,
        "method": method,
        "seed": seed,
        "status": status,
        "train_fraction": fraction,
        "noise_snr": v.get(
            "snr", REALISTIC_SNR if protocol in NOISY_PROTOCOLS else math.inf
        ),
        "test_rmse": math.inf if status == "diverged" else v["rmse"],
        "test_fit_percent": -math.inf if status == "diverged" else v["fit"],
        "time_fit_s": v["fit_s"],
        "time_fit_cpu_s": v["fit_s"],
        "model_complexity": v["terms"],
    }


def _all(word: str) -> dict[str, str]:
    """The same verdict under every protocol."""
    return dict.fromkeys(PROTOCOLS, word)


def grid(tweak: Tweak | None = None, seeds=(0,)) -> pd.DataFrame:
    """Main runs of every paper plant × excitation × method under every protocol (the
    realistic one at :data:`REALISTIC_SNR`), the values of :data:`BASE` changed by
    ``tweak(plant, exc, method, values)``."""
    rows = []
    for pr in PROTOCOLS:
        for p, e in CELLS:
            for m, base in BASE.items():
                v = dict(base) if tweak is None else tweak(p, e, m, dict(base))
                rows += [_row(p, e, m, pr, seed=s, **v) for s in seeds]
    return pd.DataFrame(rows)


def classes(level: Callable[[str, str], str]) -> pd.DataFrame:
    """A Δ0 cells frame (``canm_cells``) with our class ``level(plant, exc)``."""
    rows = []
    for p, e in CELLS:
        lev = level(p, e)
        d0 = {"mild": 0.1, "medium": 0.5, "high": 0.9}[lev]
        rows.append(
            {
                "plant": p,
                "excitation": e,
                "delta0": d0,
                "delta0_std": 0.0,
                "n_seeds": 1,
                "levels": lev,
                "level": lev,
            }
        )
    return pd.DataFrame(rows)


def set_in(cells, method: str, **changes) -> Tweak:
    """A tweak changing ``method``'s values in the given (plant, exc) cells."""

    def tweak(p, e, m, v):
        if m == method and (p, e) in cells:
            v.update(changes)
        return v

    return tweak


def both(*tweaks: Tweak) -> Tweak:
    def tweak(p, e, m, v):
        for t in tweaks:
            v = t(p, e, m, v)
        return v

    return tweak


ALL_MILD = classes(lambda p, e: "mild")
CP, CS, HS = ("cstr", "prbs"), ("cstr", "step"), ("heat_exchanger", "step")


def _at(cell: tuple[str, str], method: str, **changes) -> Tweak:
    return set_in([cell], method, **changes)


def _class_map_level(p: str, e: str) -> str:
    return {"three_tank": "mild", "cstr": "medium"}.get(p, "high")


# the best method the class map asks for: mild -> N3ARX, medium -> NL2SQ, high -> kSINDYc
_MAPPED = both(
    set_in([("three_tank", e) for e in EXCS], "n3arx", rmse=0.1),
    set_in([("cstr", e) for e in EXCS], "nl2sq", rmse=0.1),
)
# N3ARX not accurate in the CSTR and HE cells / under every step; accurate in one cell
_POOR_CSTR_HE = set_in(
    [(p, e) for p in ("cstr", "heat_exchanger") for e in EXCS], "n3arx", fit=50.0
)
_POOR_STEP = set_in([(p, "step") for p in PAPER_PLANTS], "n3arx", fit=50.0)
_N3ARX_FITS_CP, _N3ARX_FITS_CS = (_at(c, "n3arx", fit=95.0) for c in (CP, CS))
_N3ARX_DIVERGES_CP = _at(CP, "n3arx", status="diverged")

#: claim -> (tweak of BASE making it hold or None, tweak then breaking it in one cell,
#: number of cells judged); the failing frame differs in that one cell only
C = claims
CELL_CASES = {
    "ksindyc_high": (C.claim_ksindyc_high, None, _at(HS, "nl2sq", rmse=0.5), 2),
    "n3arx_cstr_he": (C.claim_n3arx_cstr_he, _POOR_CSTR_HE, _N3ARX_FITS_CP, 4),
    "fewer_terms": (C.claim_fewer_terms, None, _at(CP, "ksindyc", terms=20.0), 10),
    "class_map": (C.claim_class_map, _MAPPED, _at(CS, "nl2sq", rmse=2.0), 10),
    "n3arx_trails": (C.claim_n3arx_trails, None, _at(CP, "n3arx", rmse=1.5), 10),
    "remark1_step": (C.claim_remark1_step, _POOR_STEP, _N3ARX_FITS_CS, 5),
    # a diverged seed counts as fit = -inf: the mean is not accurate
    "remark1_prbs": (C.claim_remark1_prbs, None, _N3ARX_DIVERGES_CP, 5),
    "remark1_time": (C.claim_remark1_time, None, _at(CP, "n3arx", fit_s=2.0), 10),
    "remark2_nl2sq": (C.claim_remark2_nl2sq, None, _at(CS, "nl2sq", fit=85.0), 10),
    "remark3_time": (C.claim_remark3_time, None, _at(CP, "ksindyc", fit_s=10.0), 10),
}


def _judge(name: str, holds: bool):
    claim, hold, breaks, _ = CELL_CASES[name]
    tweak = hold if holds else both(*(t for t in (hold, breaks) if t is not None))
    cells = classes(_class_map_level) if name == "class_map" else ALL_MILD
    return claim(Inputs.of(grid(tweak), cells))


@pytest.mark.parametrize("name", CELL_CASES)
def test_claim_holds(name: str):
    v, n = _judge(name, holds=True), CELL_CASES[name][3]
    assert v.verdicts == _all("replicated"), v.why
    assert all(w.startswith(f"holds in {n} of {n}") for w in v.why.values()), v.why


@pytest.mark.parametrize("name", CELL_CASES)
def test_claim_fails(name: str):
    v, n = _judge(name, holds=False), CELL_CASES[name][3]
    assert v.verdicts == _all("not replicated")
    assert all(w.startswith(f"holds in {n - 1} of {n}") for w in v.why.values()), v.why


def test_claims_judge_each_protocol_on_its_own_runs():
    holds, fails = grid(), grid(set_in([("cstr", "prbs")], "ksindyc", terms=20.0))
    runs = pd.concat(
        [
            holds[holds["protocol"] != "holdout"],
            fails[fails["protocol"] == "holdout"],
        ]
    )
    v = claims.claim_fewer_terms(Inputs.of(runs, ALL_MILD))
    assert v.verdicts == {
        "paper": "replicated",
        "holdout": "not replicated",
        "realistic": "replicated",
    }


# ----------------------------------------------------------------- timing margin

TIME_CLAIMS = {"remark1_time": "n3arx", "remark3_time": "ksindyc"}


def _close_cpu(method: str, factor: float, cells=(CP,)) -> Tweak:
    """``method``'s fit time in ``cells`` moved next to its closest rival's, ``factor``
    times it (BASE: kSINDYc 1 s, NL2SQ 5 s, N3ARX 50 s)."""
    rival = 5.0  # NL2SQ, the closest to both kSINDYc and N3ARX
    return set_in(list(cells), method, fit_s=rival * factor)


@pytest.mark.parametrize("name", TIME_CLAIMS)
@pytest.mark.parametrize("factor", [1 / 1.4, 1.4])
def test_cpu_times_within_the_margin_tie_and_do_not_decide(name: str, factor: float):
    # a cell whose CPU times lie within the margin, on either side of the rival, is a
    # tie: the verdict is that of the 9 decided cells, whichever way it falls
    claim = CELL_CASES[name][0]
    v = claim(Inputs.of(grid(_close_cpu(TIME_CLAIMS[name], factor)), ALL_MILD))
    assert v.verdicts == _all("replicated"), v.why
    assert all(
        w.startswith("holds in 9 of 9 decided cells; 1 of 10 tie")
        for w in v.why.values()
    )
    assert all("factor 1.5" in w for w in v.why.values())
    ev = v.evidence[
        (v.evidence["plant"] == "cstr") & (v.evidence["excitation"] == "prbs")
    ]
    assert set(ev["holds"]) == {"tie"}
    assert "factor 1.5" in v.rule


@pytest.mark.parametrize("name", TIME_CLAIMS)
def test_a_perturbation_within_the_margin_keeps_the_verdict(name: str):
    # every CPU time scaled by up to 20 %, differently per method and cell (below the
    # factor 1.5 of any pair's distance in BASE): same verdicts, same counts
    claim, method = CELL_CASES[name][0], TIME_CLAIMS[name]
    base = claim(Inputs.of(grid(_close_cpu(method, 1.2)), ALL_MILD))
    scale = {"ksindyc": 1.2, "nl2sq": 0.85, "n3arx": 1.15, "sindyc": 0.8}

    def jitter(p, e, m, v):
        k = CELLS.index((p, e)) % 3 - 1  # -1, 0, +1 over the cells
        v["fit_s"] *= scale[m] ** k
        return v

    moved = claim(Inputs.of(grid(both(_close_cpu(method, 1.2), jitter)), ALL_MILD))
    assert moved.verdicts == base.verdicts
    assert moved.why == base.why


@pytest.mark.parametrize("name", TIME_CLAIMS)
def test_cpu_times_within_the_seed_spread_tie(name: str):
    # a factor 2 apart, but the seeds spread wider than the gap: a tie
    claim, method = CELL_CASES[name][0], TIME_CLAIMS[name]
    runs = grid(_close_cpu(method, 2.0 if method == "n3arx" else 0.5), seeds=(0, 1))
    hit = (runs["plant"] == "cstr") & (runs["excitation"] == "prbs")
    hit &= runs["method"] == method
    spread = runs.loc[hit, "seed"].map({0: 0.2, 1: 1.8})
    runs.loc[hit, "time_fit_cpu_s"] = runs.loc[hit, "time_fit_cpu_s"] * spread
    v = claim(Inputs.of(runs, ALL_MILD))
    assert all("1 of 10 tie" in w for w in v.why.values()), v.why


@pytest.mark.parametrize("name", TIME_CLAIMS)
def test_every_cell_a_tie_is_not_testable(name: str):
    claim = CELL_CASES[name][0]
    same = grid(lambda p, e, m, v: {**v, "fit_s": 5.0})
    v = claim(Inputs.of(same, ALL_MILD))
    assert v.verdicts == _all("not testable")
    assert all(
        "holds in 0 of 0 decided cells; 10 of 10 tie" in w for w in v.why.values()
    )


def test_universal_claim_without_a_cell_is_not_testable():
    runs = grid()
    v = claims.claim_fewer_terms(Inputs.of(runs[runs["plant"] != "cstr"], ALL_MILD))
    assert set(v.verdicts.values()) == {"not testable"}
    assert "2 cell(s) without runs" in v.why["paper"]


def test_claims_without_runs_are_not_testable():
    empty = Inputs.of(pd.DataFrame(), pd.DataFrame())
    for claim in claims.CLAIMS:
        assert set(claim(empty).verdicts.values()) == {"not testable"}, claim


# ---------------------------------------------------------------------------- class invariance


def test_class_invariance_holds():
    v = claims.claim_class_invariance(Inputs.of(grid(), ALL_MILD))
    assert v.verdicts == _all("replicated")
    assert v.why["paper"].startswith("holds in 5 of 5")


def test_class_invariance_fails():
    cells = classes(lambda p, e: "high" if (p, e) == ("cstr", "prbs") else "mild")
    v = claims.claim_class_invariance(Inputs.of(grid(), cells))
    assert v.verdicts == _all("not replicated")
    assert v.why["paper"].startswith("holds in 4 of 5")


def test_knowledge_claim_needs_mismatch_runs():
    """Remark 2's knowledge claim is decided by the grey-box mismatch runs only (its hold
    and fail cases: tests/test_replication_mismatch.py); the exact grid leaves it open."""
    for runs in (grid(), grid(set_in(CELLS, "nl2sq", fit=10.0))):
        v = claims.claim_remark2_knowledge(Inputs.of(runs, ALL_MILD))
        assert set(v.verdicts.values()) == {"not testable"}


# ---------------------------------------------------------------------------- data-size claims

ABLATED = ("three_tank", "cstr", "bioreactor")
#: the protocols the (noise-free) data-size ablation runs under
NOISE_FREE = tuple(pr for pr in PROTOCOLS if pr not in NOISY_PROTOCOLS)


def _noise_free(word: str) -> dict[str, str]:
    """``word`` under the noise-free protocols; the realistic one has no ablation."""
    return {**dict.fromkeys(NOISE_FREE, word), "realistic": "not testable"}


FRACTIONS = (0.2, 0.4)


def ablation(need: Callable[[str, str], float]) -> pd.DataFrame:
    """:func:`grid` plus a data-size ablation (fractions 0.2, 0.4 beside the default
    0.7) of the paper's methods on :data:`ABLATED` under the step, where a method's fit
    is accurate (95) from the fraction ``need(plant, method)`` on and 50 below it."""
    rows = []
    for pr in NOISE_FREE:
        for p in ABLATED:
            for m in ("ksindyc", "nl2sq", "n3arx"):
                for f in (*FRACTIONS, DEFAULT_FRACTION):
                    v = dict(BASE[m], fit=95.0 if f >= need(p, m) else 50.0)
                    rows.append(_row(p, "step", m, pr, fraction=f, **v))
    main = grid()
    ablated = main["plant"].isin(ABLATED) & (main["excitation"] == "step")
    ablated &= main["method"] != "sindyc"
    return pd.concat([main[~ablated], pd.DataFrame(rows)], ignore_index=True)


def _needs(**by_method: float) -> Callable[[str, str], float]:
    return lambda p, m: by_method[m]


def _needs_except(
    plants: tuple[str, ...], base: dict[str, float], other: dict[str, float]
) -> Callable[[str, str], float]:
    return lambda p, m: (other if p in plants else base)[m]


GOOD = {"ksindyc": 0.2, "nl2sq": 0.4, "n3arx": 0.7}
DATA_CASES = {
    "remark1_data": (
        claims.claim_remark1_data,
        _needs(**GOOD),
        # N3ARX needs no more than the others on two of three plants
        _needs_except(("cstr", "bioreactor"), GOOD, dict(GOOD, n3arx=0.2)),
        ("holds in 3 of 3", "holds in 1 of 3"),
    ),
    "remark2_data": (
        claims.claim_remark2_data,
        _needs(**GOOD),
        # NL2SQ accurate at the smallest fraction on two of three plants
        _needs_except(("cstr", "bioreactor"), GOOD, dict(GOOD, nl2sq=0.2)),
        ("holds in 3 of 3", "holds in 1 of 3"),
    ),
    "remark3_data": (
        claims.claim_remark3_data,
        _needs(**GOOD),
        # kSINDYc never accurate (need = inf) on two of three plants
        _needs_except(("cstr", "bioreactor"), GOOD, dict(GOOD, ksindyc=math.inf)),
        ("holds in 3 of 3", "holds in 1 of 3"),
    ),
}


@pytest.mark.parametrize("name", DATA_CASES)
def test_data_claim_holds(name: str):
    claim, need, _, counts = DATA_CASES[name]
    v = claim(Inputs.of(ablation(need), ALL_MILD))
    assert v.verdicts == _noise_free("replicated"), v.why
    assert all(v.why[pr].startswith(counts[0]) for pr in NOISE_FREE), v.why
    assert "noise-free" in v.why["realistic"]


@pytest.mark.parametrize("name", DATA_CASES)
def test_data_claim_fails(name: str):
    claim, _, need, counts = DATA_CASES[name]
    v = claim(Inputs.of(ablation(need), ALL_MILD))
    assert v.verdicts == _noise_free("not replicated")
    assert all(v.why[pr].startswith(counts[1]) for pr in NOISE_FREE), v.why


def test_data_need_is_where_the_fit_stays_accurate():
    from nlsysid.replication.data_claims import data_needs

    d = data_needs(ablation(_needs(ksindyc=0.2, nl2sq=0.4, n3arx=math.inf)))
    d = d[d["protocol"] == "paper"].set_index(["plant", "method"])["need"]
    assert d[("cstr", "ksindyc")] == 0.2 and d[("cstr", "nl2sq")] == 0.4
    assert d[("cstr", "n3arx")] == math.inf


def test_every_claim_has_a_hold_and_a_fail_case():
    judged = {c[0] for c in CELL_CASES.values()}
    judged |= {c[0] for c in DATA_CASES.values()}
    judged |= {claims.claim_class_invariance, claims.claim_remark2_knowledge}
    assert judged == set(claims.CLAIMS)


# ---------------------------------------------------------------------------- Tables 5-6 rules


def test_operating_point_agrees_within_one_percent():
    assert OP_RTOL == 0.01
    printed = [0.0823, 441.81]
    assert operating_point_agrees([0.0823 * 1.009, 441.81 * 0.991], printed)
    assert not operating_point_agrees([0.0823 * 1.011, 441.81], printed)
    assert not operating_point_agrees([0.0823, 441.81 * 0.989], printed)
    assert operating_point_agrees([1.0], []) is None  # nothing printed


def test_delta0_agrees_within_ten_percent():
    assert DELTA0_RTOL == 0.10
    assert delta0_agrees(0.68 * 1.09, 0.68) and delta0_agrees(0.68 * 0.91, 0.68)
    assert not delta0_agrees(0.68 * 1.11, 0.68)
    assert not delta0_agrees(0.68 * 0.89, 0.68)
    assert delta0_agrees(0.5, math.nan) is None


def test_same_class_and_same_best():
    assert same_class("medium", "medium") is True
    assert same_class("mild", "medium") is False
    assert same_class("mild", None) is None
    assert same_best("ksindyc", "ksindyc") is True
    assert same_best("nl2sq", "ksindyc") is False
    assert same_best(None, "ksindyc") is None


def test_verdict_words_of_flags_read_back_from_csv():
    assert verdict_of(True) == verdict_of("True") == "replicated"
    assert verdict_of(False) == verdict_of("False") == "not replicated"
    assert verdict_of(None) == verdict_of(math.nan) == "not testable"


def _cstr_cell(op_scale: float, d0_scale: float, level: str) -> pd.DataFrame:
    printed = paper.tables()["table5"]["cstr"]
    x_op = [v * op_scale for v in printed["operating_point"]]
    return pd.DataFrame(
        [
            {
                "plant": "cstr",
                "excitation": "step",
                "delta0": printed["delta0"] * d0_scale,
                "delta0_std": 0.0,
                "n_seeds": 1,
                "levels": level,
                "level": level,
                "x_op": json.dumps(x_op),
            }
        ]
    )


def _best_is(method: str) -> pd.DataFrame:
    return grid(set_in([("cstr", "step")], method, rmse=0.01))


@pytest.mark.parametrize("agree", [True, False])
def test_table5_applies_every_rule_on_both_sides(agree: bool):
    """The printed CSTR row (medium, best kSINDYc): every cell agrees just inside its
    threshold, and disagrees just outside it."""
    if agree:
        cell, runs = _cstr_cell(1.009, 1.09, "medium"), _best_is("ksindyc")
    else:
        cell, runs = _cstr_cell(1.011, 1.11, "high"), _best_is("nl2sq")
    t = table56(runs, cell, "step").iloc[0]
    for col in ("op_agree", "delta0_agree", "level_agree", "best_agree"):
        assert t[col] == agree, col
    assert t["best_agree_holdout"] == t["best_agree_realistic"] == agree
    word = "replicated" if agree else "not replicated"
    cells = table56_verdicts({"step": pd.DataFrame([t])})
    for title in ("paper protocol", "holdout", "realistic"):
        assert set(cells[f"verdict ({title})"]) == {word}
    rows = table56_rows({"step": pd.DataFrame([t])})
    assert rows.iloc[0]["row verdict (paper)"] == word


def test_a_row_needs_both_its_class_and_its_best_method():
    cell, runs = _cstr_cell(1.0, 1.0, "medium"), _best_is("nl2sq")  # class agrees only
    t = table56(runs, cell, "step")
    assert table56_rows({"step": t}).iloc[0]["row verdict (paper)"] == "not replicated"
    no_runs = runs[runs["plant"] != "cstr"]
    t = table56(no_runs, cell, "step")
    assert t.iloc[0]["best_agree"] is None
    assert table56_rows({"step": t}).iloc[0]["row verdict (paper)"] == "not testable"


# ---------------------------------------------------------------------------- realistic


def _only(protocol: str, tweak: Tweak) -> pd.DataFrame:
    """:func:`grid` with ``tweak`` in ``protocol``'s runs only."""
    a, b = grid(), grid(tweak)
    return pd.concat(
        [a[a["protocol"] != protocol], b[b["protocol"] == protocol]], ignore_index=True
    )


def test_a_realistic_run_lands_in_the_realistic_column_only():
    """The realistic runs decide the realistic verdict and Table 5-6's realistic best
    method; a holdout run at the same SNR (the noise ablation) does not count for it, and
    a few realistic runs at another SNR are not its main runs."""
    # kSINDYc loses its sparsity in one cell of the realistic runs only
    runs = _only("realistic", set_in([CP], "ksindyc", terms=20.0))
    # a holdout noise-ablation run at 30 dB and a realistic run at 20 dB: both bad
    odd = [
        _row("cstr", "step", "ksindyc", pr, **dict(BASE["ksindyc"], terms=99.0, snr=s))
        for pr, s in (("holdout", REALISTIC_SNR), ("realistic", 20.0))
    ]
    runs = pd.concat([runs, pd.DataFrame(odd)], ignore_index=True)
    assert set(stats.main_runs(runs, "holdout")["noise_snr"]) == {math.inf}
    assert set(stats.main_runs(runs, "realistic")["noise_snr"]) == {REALISTIC_SNR}
    assert set(stats.main_runs(runs, "realistic")["protocol"]) == {"realistic"}
    v = claims.claim_fewer_terms(Inputs.of(runs, ALL_MILD))
    assert v.verdicts == {
        "paper": "replicated",
        "holdout": "replicated",
        "realistic": "not replicated",
    }, v.why
    assert v.why["realistic"].startswith("holds in 9 of 10")
    # Tables 5-6: the realistic best method comes from the realistic runs
    # NL2SQ best in the CSTR step cell of the paper and holdout runs, N3ARX in the
    # realistic ones
    best = _only("realistic", set_in([("cstr", "step")], "n3arx", rmse=1e-4))
    best = pd.concat(
        [best[best["protocol"] == "realistic"], _best_is("nl2sq")], ignore_index=True
    )
    best = best.drop_duplicates(["protocol", "plant", "excitation", "method", "seed"])
    t = table56(best, _cstr_cell(1.0, 1.0, "medium"), "step").iloc[0]
    assert (t["best_paper_protocol"], t["best_holdout"]) == ("nl2sq", "nl2sq")
    assert t["best_realistic"] == "n3arx"
    cells = table56_verdicts({"step": pd.DataFrame([t])})
    row = cells[cells["cell"] == "best method"].iloc[0]
    assert row["ours (realistic)"].startswith("N3ARX")
    assert row["ours (holdout)"].startswith("NL2SQ")


def test_realistic_main_runs_are_at_its_most_frequent_snr():
    runs = grid()
    assert stats.default_snr(runs, "realistic") == REALISTIC_SNR
    assert stats.default_snr(runs, "holdout") == math.inf
    assert stats.default_fraction(runs, "realistic") == DEFAULT_FRACTION
    # no realistic runs: nothing is its main runs (not the noise-free holdout ones)
    no_real = runs[runs["protocol"] != "realistic"]
    assert math.isnan(stats.default_snr(no_real, "realistic"))
    assert stats.main_runs(no_real, "realistic").empty


def test_table4_realistic_has_the_spread_over_seeds():
    """Three seeds of the realistic runs, one of them diverged in one cell: Table 4's
    realistic table pools them (mean ± std) and counts the diverged seed."""
    runs = grid(seeds=(0, 1, 2))
    real = runs["protocol"] == "realistic"
    runs.loc[real, "test_rmse"] = runs.loc[real, "test_rmse"] * (
        1 + 0.1 * runs.loc[real, "seed"]
    )
    hit = real & (runs["plant"] == "cstr") & (runs["method"] == "n3arx")
    hit &= (runs["excitation"] == "prbs") & (runs["seed"] == 2)
    runs.loc[hit, ["test_rmse", "status"]] = [math.inf, "diverged"]
    t = tables.table4(runs, "realistic")
    assert set(t["protocol"]) == {"realistic"} and (t["n"] == 3).all()
    k = t[(t["plant"] == "three_tank") & (t["method"] == "ksindyc")].iloc[0]
    assert k["mean"] == pytest.approx(1.1) and k["std"] == pytest.approx(0.1)
    n = t[(t["plant"] == "cstr") & (t["excitation"] == "prbs")]
    n = n[n["method"] == "n3arx"].iloc[0]
    assert (n["n_ok"], n["n_diverged"], n["ratio"]) == (2, 1, math.inf)
    wide = tables.table4_wide(t)
    assert "1.1 ± 0.1" in set(wide["kSINDYc ours"])
    assert any("1/3 div." in c for c in wide["N3ARX ours"])
    # the holdout table is untouched by the realistic spread
    h = tables.table4(runs, "holdout")
    assert (h["std"] == 0).all() and (h["n_diverged"] == 0).all()


def test_the_noise_ablation_leaves_the_realistic_runs_out():
    runs = grid()
    noisy = grid().query("protocol == 'holdout'").assign(noise_snr=20.0)
    t = tables.noise(pd.concat([runs, noisy], ignore_index=True))
    assert set(t["protocol"]) == {"holdout"}
    assert set(t["noise_snr"]) == {20.0, math.inf}
