"""The report's MIMO section: per-output scores and the pairwise Δ0 of the MIMO plants.

The paper's tables are defined on one input and one output (:func:`.stats.siso_runs`);
the runs of a plant with several inputs or outputs (``experiment=mimo``) are reported
here instead: per method and output the test fit % and RMSE over seeds, the declared
aggregates of :data:`nlsysid.metrics.AGGREGATES`, and the Δ0 matrix with a class per pair
(:mod:`nlsysid.canm.matrix`).
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pandas as pd

from nlsysid.metrics import AGGREGATES
from nlsysid.replication.formatting import markdown
from nlsysid.replication.labels import method_label, method_order
from nlsysid.replication.runs import channels_of
from nlsysid.replication.stats import fmt_num, is_mimo

_SCORE_COLUMNS = [
    "plant",
    "excitation",
    "protocol",
    "method",
    "output",
    "n_seeds",
    "fit_mean",
    "fit_min",
    "rmse_mean",
    "n_diverged",
]
_DELTA0_COLUMNS = ["plant", "excitation", "input", "output", "delta0", "level", "case"]


def mimo_runs(runs: pd.DataFrame) -> pd.DataFrame:
    """The noise-free runs of MIMO plants."""
    if runs.empty:
        return runs.iloc[0:0]
    sel = is_mimo(runs) & np.isinf(runs["noise_snr"].astype(float))
    return runs[sel & (runs["status"] != "failed")]


@cache
def _declared(plant: str, attr: str) -> tuple[str, ...]:
    """The registered plant's ``attr`` (``output_names`` or ``input_names``); empty for
    a plant the registry does not know. Cached: it is asked once per run row."""
    from nlsysid import plants

    try:
        return tuple(getattr(plants.get(plant), attr))
    except (KeyError, ImportError, ValueError):
        return ()


def _ordered(names: set[str], plant: str, attr: str) -> list[str]:
    """``names`` in the registered plant's order of ``attr``; the unknown ones sorted."""
    known = _declared(plant, attr)
    return [n for n in known if n in names] + sorted(names - set(known))


def _per_output(run: pd.Series) -> list[dict]:
    ch = channels_of(run.get("channels"))
    outs = _ordered(
        {k.split("/", 2)[2] for k in ch if k.startswith("test/fit_percent/")},
        str(run["plant"]),
        "output_names",
    )
    rows = [
        {
            "output": o,
            "fit": float(ch.get(f"test/fit_percent/{o}", math.nan)),
            "rmse": float(ch.get(f"test/rmse/{o}", math.nan)),
        }
        for o in outs
    ]
    rows.append(
        {
            "output": "aggregate",
            "fit": float(run.get("test_fit_percent", math.nan)),
            "rmse": float(run.get("test_rmse", math.nan)),
        }
    )
    return rows


def scores(runs: pd.DataFrame) -> pd.DataFrame:
    """Per plant, excitation, protocol, method and output: test fit % (mean and worst
    over seeds; a diverged seed counts as -inf) and test RMSE (mean over finite seeds).
    The row ``aggregate`` holds the declared aggregates (mean fit %, pooled RMSE)."""
    sub = mimo_runs(runs)
    rows = []
    for _, r in sub.iterrows():
        for c in _per_output(r):
            rows.append(
                {
                    "plant": r["plant"],
                    "excitation": r["excitation"],
                    "protocol": r["protocol"],
                    "method": r["method"],
                    **c,
                }
            )
    if not rows:
        return pd.DataFrame(columns=_SCORE_COLUMNS)
    long = pd.DataFrame(rows)
    out = []
    by = ["plant", "excitation", "protocol", "method", "output"]
    for key, g in long.groupby(by, sort=False):
        fit = np.sort(g["fit"].to_numpy(float))  # sorted: a sum's last bit
        fit = np.where(np.isnan(fit), -np.inf, fit)
        rm = np.sort(g["rmse"].to_numpy(float))
        finite = rm[np.isfinite(rm)]
        out.append(
            {
                **dict(zip(by, key, strict=True)),
                "n_seeds": len(g),
                "fit_mean": float(fit.mean()) if np.isfinite(fit).all() else -math.inf,
                "fit_min": float(fit.min()),
                "rmse_mean": float(finite.mean()) if finite.size else math.inf,
                "n_diverged": int((~np.isfinite(rm)).sum()),
            }
        )
    t = pd.DataFrame(out, columns=_SCORE_COLUMNS)
    order = {m: i for i, m in enumerate(method_order(t["method"]))}
    t["_m"] = t["method"].map(order)
    # outputs in the plant's order (as :func:`_per_output` lists them), aggregate last
    t["_o"] = t.groupby(["plant", "excitation", "protocol", "method"]).cumcount()
    t = t.sort_values(["plant", "excitation", "protocol", "_m", "_o"], kind="stable")
    return t.drop(columns=["_m", "_o"]).reset_index(drop=True)


def delta0_matrix(runs: pd.DataFrame) -> pd.DataFrame:
    """Δ0 per input-output pair with its class and case, from the lowest seed's run of
    each MIMO (plant, excitation) (Δ0 depends on the plant and the excitation only)."""
    sub = mimo_runs(runs)
    rows = []
    for (p, e), g in sub.groupby(["plant", "excitation"], sort=True):
        r = g.sort_values(["seed", "method"], kind="stable").iloc[0]
        ch = channels_of(r.get("channels"))
        for k in sorted(ch):
            if not k.startswith("canm/delta0/"):
                continue
            u, y = k.split("/", 2)[2].split("/", 1)
            rows.append(
                {
                    "plant": p,
                    "excitation": e,
                    "input": u,
                    "output": y,
                    "delta0": ch[k],
                    "level": ch.get(f"canm_level/{u}/{y}", ""),
                    "case": ch.get(f"canm_case/{u}/{y}", ""),
                }
            )
    return pd.DataFrame(rows, columns=_DELTA0_COLUMNS)


def _fmt_fit(v: float) -> str:
    return "diverged" if not math.isfinite(v) else f"{v:.1f}"


def section(score: pd.DataFrame, delta0: pd.DataFrame) -> str:
    """The report's MIMO section (markdown); says so when no MIMO runs are stored."""
    if score.empty:
        return (
            "No runs of a MIMO plant in the store "
            "(`nlsysid-run -m experiment=mimo seed=0,1,2` makes them)."
        )
    parts = [
        "Aggregates over the outputs (`nlsysid.metrics.AGGREGATES`): "
        + "; ".join(f"`{k}`: {a.definition}" for k, a in AGGREGATES.items())
        + ".",
        "",
    ]
    for (p, e, pr), g in score.groupby(["plant", "excitation", "protocol"], sort=False):
        wide = g.pivot_table(
            index="method", columns="output", values="fit_mean", aggfunc="first"
        )
        outs = list(dict.fromkeys(g["output"]))  # the plant's order, aggregate last
        cols = [c for c in outs if c != "aggregate"] + ["aggregate"]
        wide = wide[cols].reindex(method_order(wide.index))
        view = pd.DataFrame(
            {
                "method": [method_label(m) for m in wide.index],
                **{f"fit % {c}": [_fmt_fit(v) for v in wide[c]] for c in wide.columns},
                "RMSE (pooled)": [
                    fmt_num(
                        float(
                            g[(g["method"] == m) & (g["output"] == "aggregate")][
                                "rmse_mean"
                            ].iloc[0]
                        )
                    )
                    for m in wide.index
                ],
                "seeds": [
                    int(g[g["method"] == m]["n_seeds"].max()) for m in wide.index
                ],
            }
        )
        parts += [
            f"**{p}**, {e} input, {pr} protocol: test fit % per output (mean over "
            "seeds), and the pooled test RMSE.",
            "",
            markdown(view),
            "",
        ]
    if not delta0.empty:
        for (p, e), g in delta0.groupby(["plant", "excitation"], sort=False):
            outs = _ordered(set(g["output"]), str(p), "output_names")
            ins = _ordered(set(g["input"]), str(p), "input_names")
            m = g.pivot_table(
                index="output", columns="input", values="delta0", aggfunc="first"
            ).loc[outs, ins]
            lv = g.pivot_table(
                index="output", columns="input", values="level", aggfunc="first"
            ).loc[outs, ins]
            view = pd.DataFrame(
                {
                    "output \\ input": m.index,
                    **{
                        c: [
                            f"{fmt_num(float(m.loc[o, c]))} ({lv.loc[o, c]})"
                            for o in m.index
                        ]
                        for c in m.columns
                    },
                }
            )
            parts += [
                f"Δ0 per input-output pair of **{p}** ({e}), class in brackets "
                "(deviation `canm_mimo`):",
                "",
                markdown(view),
                "",
            ]
    return "\n".join(parts).rstrip()
