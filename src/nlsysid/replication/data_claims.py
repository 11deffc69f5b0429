"""The paper's claims about data needs, judged on the data-size ablation.

A method's data need is the smallest training fraction from which on its mean test fit
% stays at or above :data:`~nlsysid.replication.rules.FIT_OK` (inf if never); the
claims compare needs on a majority of the ablated plants.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import pandas as pd

from nlsysid.methods import PAPER_METHODS
from nlsysid.replication.inputs import Inputs
from nlsysid.replication.labels import METHOD_LABELS, NOISY_PROTOCOLS, PROTOCOLS
from nlsysid.replication.rules import (
    FIT_OK,
    Verdict,
    fit_mean,
    judge_cells,
    new_verdict,
    yes_no,
)
from nlsysid.replication.tables import ablation_runs


def data_needs(runs: pd.DataFrame) -> pd.DataFrame:
    """Per protocol, plant, excitation, method of the data-size ablation: the smallest
    training fraction from which on the mean test fit % stays ≥ :data:`FIT_OK` (inf if
    never), and the fit at the smallest fraction."""
    sub = ablation_runs(runs, "train_fraction") if len(runs) else runs
    if sub is None or sub.empty:
        return pd.DataFrame()
    rows = []
    for (pr, p, e, m), g in sub.groupby(
        ["protocol", "plant", "excitation", "method"], sort=False
    ):
        fr = sorted(g["train_fraction"].unique())
        fits = {f: fit_mean(g[g["train_fraction"] == f]) for f in fr}
        need = math.inf
        for f in reversed(fr):  # walk down while it stays accurate
            if fits[f] >= FIT_OK:
                need = f
            else:
                break
        rows.append(
            {
                "protocol": pr,
                "plant": p,
                "excitation": e,
                "method": m,
                "need": need,
                "smallest": fr[0],
                "fit_smallest": fits[fr[0]],
                "n_seeds": g["seed"].nunique(),
                "fits": "; ".join(f"{f:g}: {fits[f]:.3g}" for f in fr),
            }
        )
    return pd.DataFrame(rows)


def _no_runs(pr: str, what: str) -> str:
    """Why a data claim is not testable under protocol ``pr``."""
    if pr in NOISY_PROTOCOLS:
        return (
            f"the {what} runs are noise-free (paper and holdout protocols): there "
            f"are none under the {pr} protocol"
        )
    return f"no {what} runs under the {pr} protocol"


def _need_claim(
    inp: Inputs, key: str, test: Callable[[dict[str, pd.Series]], bool | None]
) -> Verdict:
    """Claim ``key`` on a majority of the ablated plants, ``test`` per plant × excitation
    on the data need of each method (:func:`data_needs`)."""
    v = new_verdict(key)
    needs = data_needs(inp.runs)
    for pr in PROTOCOLS:
        d = needs[needs["protocol"] == pr] if len(needs) else needs
        if d.empty:
            v.verdicts[pr], v.why[pr] = (
                "not testable",
                _no_runs(pr, "data-size ablation"),
            )
            continue
        flags, rows = [], []
        for (p, e), g in d.groupby(["plant", "excitation"], sort=False):
            by_m = {r["method"]: r for _, r in g.iterrows()}
            flags.append(test(by_m))
            rows.append(
                {
                    "protocol": pr,
                    "plant": p,
                    "excitation": e,
                    **{
                        f"{METHOD_LABELS.get(m, m)} needs (fit % by fraction)": f"{r['need']:g} ({r['fits']})"
                        for m, r in by_m.items()
                        if m in PAPER_METHODS
                    },
                    "holds": yes_no(flags[-1]),
                }
            )
        known = [f for f in flags if f is not None]
        verdict, why = judge_cells(
            flags, n_needed=len(known) // 2 + 1 if known else None
        )
        v.verdicts[pr], v.why[pr] = (
            verdict,
            why + f" (seeds: {int(d['n_seeds'].max())})",
        )
        v.evidence = (
            pd.concat([v.evidence, pd.DataFrame(rows)], ignore_index=True)
            if v.evidence is not None
            else pd.DataFrame(rows)
        )
    return v


def _needs(by_m: dict[str, pd.Series], *methods: str) -> list[float] | None:
    if any(m not in by_m for m in methods):
        return None
    return [float(by_m[m]["need"]) for m in methods]


def claim_remark1_data(inp: Inputs) -> Verdict:
    def test(by_m: dict[str, pd.Series]) -> bool | None:
        n = _needs(by_m, "n3arx", "ksindyc", "nl2sq")
        return None if n is None else bool(n[0] > n[1] and n[0] > n[2])

    return _need_claim(inp, "remark1_data", test)


def claim_remark2_data(inp: Inputs) -> Verdict:
    v = new_verdict("remark2_data")
    needs = data_needs(inp.runs)
    for pr in PROTOCOLS:
        d = (
            needs[(needs["protocol"] == pr) & (needs["method"] == "nl2sq")]
            if len(needs)
            else needs
        )
        if d.empty:
            v.verdicts[pr], v.why[pr] = "not testable", _no_runs(pr, "NL2SQ data-size")
            continue
        flags = [bool(not (f >= FIT_OK)) for f in d["fit_smallest"]]
        verdict, why = judge_cells(flags, n_needed=len(flags) // 2 + 1)
        v.verdicts[pr], v.why[pr] = verdict, why
        ev = d[["plant", "excitation", "smallest", "fit_smallest", "fits"]].assign(
            protocol=pr
        )
        v.evidence = (
            ev if v.evidence is None else pd.concat([v.evidence, ev], ignore_index=True)
        )
    return v


def claim_remark3_data(inp: Inputs) -> Verdict:
    def test(by_m: dict[str, pd.Series]) -> bool | None:
        n = _needs(by_m, "ksindyc", "nl2sq", "n3arx")
        return (
            None if n is None else bool(n[0] <= min(n[1], n[2]) and math.isfinite(n[0]))
        )

    return _need_claim(inp, "remark3_data", test)
