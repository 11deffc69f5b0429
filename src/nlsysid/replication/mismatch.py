"""The grey box under model mismatch (Remark 2): how much NL2SQ's test RMSE grows when its
model is imperfect, and whether it still beats the black-box methods.

The mismatch runs (``experiment=mismatch_param``, ``experiment=mismatch_mechanism``:
holdout, PRBS, noise-free) fit NL2SQ with one fixed parameter 20 % off either way
(:data:`nlsysid.mismatch.WRONG_PARAMS`) or one mechanism simplified
(:data:`nlsysid.mismatch.MECHANISMS`); the runs frame labels them in its ``mismatch``
column. Each is set beside the exact model's NL2SQ and the best black-box method of the
same holdout PRBS cell (same seeds, same records).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from nlsysid.replication.rules import Verdict, judge_cells, new_verdict, yes_no
from nlsysid.replication.stats import main_runs, seed_stats

#: the protocol and excitation the mismatch experiments run
PROTOCOL, EXCITATION = "holdout", "prbs"
#: the black-box methods a mismatched grey box is compared with
BLACK_BOX = ("ksindyc", "n3arx", "sindyc")
COLUMNS = [
    "plant",
    "mismatch",
    "n_seeds",
    "nl2sq_rmse",
    "exact_rmse",
    "growth",
    "best_black_box",
    "black_box_rmse",
    "nl2sq_better",
]


def _mean(g: pd.DataFrame) -> tuple[float, int]:
    s = seed_stats(g["test_rmse"], g["status"])
    # a diverged or failed seed ranks the cell behind every finite one
    return float(s["rank_value"]), int(s["n"])


def table(runs: pd.DataFrame) -> pd.DataFrame:
    """Per plant and mismatch: NL2SQ's mean test RMSE over seeds (inf when a seed
    diverged), the exact model's on the same seeds, their ratio, and the best black-box
    method of the cell with its mean RMSE."""
    if runs.empty or "mismatch" not in runs:
        return pd.DataFrame(columns=COLUMNS)
    mis = runs[
        (runs["mismatch"].fillna("").astype(str) != "")
        & (runs["method"] == "nl2sq")
        & (runs["protocol"] == PROTOCOL)
        & (runs["excitation"] == EXCITATION)
        & np.isinf(runs["noise_snr"].astype(float))
    ]
    exact = main_runs(runs, PROTOCOL)
    exact = exact[exact["excitation"] == EXCITATION]
    rows = []
    for (p, m), g in mis.groupby(["plant", "mismatch"], sort=True):
        seeds = set(g["seed"].dropna().tolist())
        cell = exact[(exact["plant"] == p) & exact["seed"].isin(seeds)]
        nl, n = _mean(g)
        ex, _ = _mean(cell[cell["method"] == "nl2sq"])
        bb = {
            b: _mean(cell[cell["method"] == b])[0]
            for b in BLACK_BOX
            if (cell["method"] == b).any()
        }
        best = min(bb, key=lambda b: (bb[b], b)) if bb else None
        bb_rmse = bb[best] if best else math.nan
        rows.append(
            {
                "plant": p,
                "mismatch": m,
                "n_seeds": n,
                "nl2sq_rmse": nl,
                "exact_rmse": ex,
                "growth": nl / ex if ex > 0 and math.isfinite(ex) else math.nan,
                "best_black_box": best or "",
                "black_box_rmse": bb_rmse,
                "nl2sq_better": None if best is None else bool(nl < bb_rmse),
            }
        )
    return pd.DataFrame(rows, columns=COLUMNS)


def claim_remark2_knowledge(mismatch: pd.DataFrame) -> Verdict:
    """Remark 2, "NL2SQ requires knowledge of the process parameters": judged on the
    mismatch table (holdout protocol; the paper and realistic protocols have no mismatch
    runs)."""
    v = new_verdict("remark2_knowledge")
    v.verdicts = {"paper": "not testable", "realistic": "not testable"}
    v.why = {
        "paper": "the mismatch runs use the holdout protocol",
        "realistic": "the mismatch runs use the holdout protocol (noise-free records)",
    }
    t = mismatch if mismatch is not None else pd.DataFrame(columns=COLUMNS)
    # the claim holds in a cell where the mismatched grey box loses its advantage
    flags = [None if f is None else not bool(f) for f in t["nl2sq_better"]]
    if not flags:
        v.verdicts[PROTOCOL] = "not testable"
        v.why[PROTOCOL] = (
            "no mismatch runs (nlsysid-run -m experiment=mismatch_param,"
            "mismatch_mechanism seed=0,1,2)"
        )
    else:
        known = [f for f in flags if f is not None]
        v.verdicts[PROTOCOL], v.why[PROTOCOL] = judge_cells(
            flags, len(known) // 2 + 1 if known else None
        )
        g = t["growth"].to_numpy(dtype=float)
        g = g[np.isfinite(g)]
        if g.size:
            v.why[PROTOCOL] += (
                f"; NL2SQ's RMSE grows {np.min(g):.3g}x to {np.max(g):.3g}x "
                "over the exact model's"
            )
    if len(t):
        v.evidence = t.assign(
            holds=[yes_no(f) for f in flags],
            protocol=PROTOCOL,
        )[
            [
                "protocol",
                "plant",
                "mismatch",
                "nl2sq_rmse",
                "exact_rmse",
                "growth",
                "best_black_box",
                "black_box_rmse",
                "holds",
            ]
        ]
    return v
