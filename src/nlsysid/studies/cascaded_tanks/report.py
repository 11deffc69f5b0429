"""The Cascaded Tanks study's table (ours beside the published numbers) and its figure."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from nlsysid.metrics import evaluate
from nlsysid.studies.cascaded_tanks.protocol import (
    PNLSS_RMSE,
    PUBLISHED,
    TARGET_RMSE,
    clipped,
)
from nlsysid.studies.cascaded_tanks.settings import StudySettings
from nlsysid.studies.cascaded_tanks.study import StudyResult


def results_frame(result: StudyResult) -> Any:
    """Our rows and the published ones in one tidy frame, sorted by RMSE (1024).

    Columns: ``source`` ("ours"/"published"), ``model``, ``method``, ``rmse_1024`` (the
    benchmark's figure), ``rmse_nb`` (the ``nonlinear-benchmarks`` convention: state from
    the first 50 test samples, scored from sample 50), ``status``.
    """
    import pandas as pd

    ours = [
        {
            "source": "ours",
            "model": r["label"],
            "method": r["method"],
            "rmse_1024": r["rmse_1024"],
            "rmse_nb": r["rmse_nb"],
            "status": r["status"],
        }
        for r in result.rows
    ]
    pub = [
        {
            "source": "published",
            "model": p["model"] + (f" ({p['note']})" if "note" in p else ""),
            "method": "",
            "rmse_1024": p["rmse"],
            "rmse_nb": math.nan,
            "status": "",
        }
        for p in PUBLISHED
    ]
    frame = pd.DataFrame(ours + pub)
    return frame.sort_values("rmse_1024", kind="stable").reset_index(drop=True)


def results_markdown(result: StudyResult) -> str:
    """The results table in Markdown, with the protocol and Δ0 below it."""
    frame = results_frame(result)
    lines = [
        "| model | source | test RMSE [V], all 1024 (benchmark) | test RMSE [V], "
        "samples 50-1023, state from 0-49 (nonlinear-benchmarks) | status |",
        "|---|---|---:|---:|---|",
    ]
    for r in frame.itertuples(index=False):
        a = (
            f"{r.rmse_1024:.3f}"
            if math.isfinite(r.rmse_1024)
            else ("failed" if r.status == "failed" else "diverged")
        )
        b = f"{r.rmse_nb:.3f}" if math.isfinite(r.rmse_nb) else "—"
        name = f"**{r.model}**" if r.source == "ours" else r.model
        lines.append(f"| {name} | {r.source} | {a} | {b} | {r.status} |")
    best = result.best()
    lines += [
        "",
        "Protocol: every model is trained on the estimation record only. Benchmark "
        "figure: free-run simulation of the test record from the initial state "
        "estimated on the estimation record (no test output used), RMSE over all 1024 "
        "test samples. `nonlinear-benchmarks` convention: the initial state is fitted "
        "(least squares) to the first 50 test outputs only (NARX models take their "
        "lagged outputs from them), the free run is scored from sample 50 on. "
        "Published values are the benchmark's figure (all 1024 samples), quoted from "
        "issue 26 and the data README, not re-derived here.",
        "",
        f"Best of ours: {best['label']} at {best['rmse_1024']:.3f} V "
        f"({'below' if best['rmse_1024'] < PNLSS_RMSE else 'not below'} the PNLSS "
        f"{PNLSS_RMSE:.3f} V; "
        f"{'at or below' if best['rmse_1024'] <= TARGET_RMSE else 'not at'} the best "
        f"published grey box's {TARGET_RMSE:.2f} V).",
    ]
    if best["rmse_1024"] > TARGET_RMSE:
        lines += ["", limits_text(result, best)]
    if result.delta0 is not None:
        d = result.delta0
        lines += [
            "",
            f"Δ0 (CANM, default reading) of the fitted grey-box plant around its operating "
            f"point (u = {d['operating_input']:.2f} V): step {d['step']['delta0']:.3f} "
            f"({d['step']['class']}), PRBS {d['prbs']['delta0']:.3f} "
            f"({d['prbs']['class']}), the estimation record's input "
            f"{d['recorded']['delta0']:.3f} ({d['recorded']['class']}).",
        ]
    if result.settings != StudySettings():
        lines += ["", "_Settings differ from the full study (quick or custom run)._"]
    return "\n".join(lines) + "\n"


def residual_breakdown(
    y_true: NDArray, y_pred: NDArray, n_init: int = 50, y_low: float = -math.inf
) -> dict[str, dict[str, float]]:
    """Where a free run's test error lies: RMSE [V] and share of the squared error on
    the first ``n_init`` samples (the initial state), on the samples where the measured
    level clips (the overflow and the sensor's 10 V), on those below ``y_low`` (the
    estimation record's lowest level: an extrapolation) and on the rest."""
    y, e = np.asarray(y_true, float), np.asarray(y_pred, float) - np.asarray(y_true)
    first = np.arange(y.size) < n_init
    clip = clipped(y) & ~first
    low = (y < y_low) & ~first
    parts = {
        "first samples": first,
        "clipped level": clip,
        "below the estimation record's levels": low,
        "rest": ~(first | clip | low),
    }
    total = float(np.sum(e**2))
    return {
        k: {
            "n": int(m.sum()),
            "rmse": float(np.sqrt(np.mean(e[m] ** 2))) if m.any() else math.nan,
            "share": float(np.sum(e[m] ** 2) / total) if total > 0 else math.nan,
        }
        for k, m in parts.items()
    }


def limits_text(result: StudyResult, best: dict[str, Any]) -> str:
    """What the best model's test residuals say limits it (the target not reached)."""
    y = result.data.test.y[:, 0]
    low = float(np.min(result.data.train.y))
    pred = result.predictions[best["method"]]
    parts = residual_breakdown(y, pred, result.data.n_init, low)
    where = "; ".join(
        f"{k} ({v['n']} samples): RMSE {v['rmse']:.3f} V, "
        f"{100 * v['share']:.0f} % of the squared error"
        for k, v in parts.items()
        if v["n"] > 0
    )
    train = best.get("details", {}) if isinstance(best.get("details"), dict) else {}
    fit = train.get("train_rmse", train.get("prefit_rmse_train"))
    gap = (
        f" Its free run fits the estimation record to {fit:.3f} V, against "
        f"{best['rmse_1024']:.3f} V on the test record: the parameters fitted on one "
        "record transfer imperfectly (several minima; the exponents are poorly "
        "determined)."
        if fit is not None
        else ""
    )
    h0 = train.get("params", {}).get("h0")
    floor = (
        f" The fitted sensor offset h0 = {h0:.2f} V puts the lower outlet's zero head "
        f"at a reading of {-h0:.2f} V, above the test record's lowest level "
        f"{float(np.min(y)):.2f} V (the estimation record's lowest is {low:.2f} V): "
        "there the model cannot drain as the tank does."
        if h0 is not None and -h0 > float(np.min(y))
        else ""
    )
    return (
        f"Not at {TARGET_RMSE:.2f} V. Where the best model's test error lies: "
        f"{where}.{gap}{floor} See `residuals.png`."
    )


#: legend labels of the figure
_SHORT = {
    "nl2sq": "NL2SQ grey box",
    "nl2sq_sqrt": "grey box, square-root outlets",
    "hybrid": "hybrid grey box",
    "ksindyc": "kSINDYc",
    "ksindyc_output": "kSINDYc, output only",
    "sindyc": "SINDYc",
    "n3arx": "N3ARX",
    "arx": "ARX",
    "arx22": "ARX(2,2)",
    "train_mean": "train mean",
}


def plot_test_record(result: StudyResult, methods: Sequence[str] | None = None) -> Any:
    """Measured vs simulated test output [V] over time [s], with the error below.

    Returns a ``matplotlib.figure.Figure`` (never saved here).
    """
    from matplotlib.figure import Figure

    test = result.data.test
    t = test.t
    y = test.y[:, 0]
    show = [
        m
        for m in (methods or ("nl2sq", "hybrid", "ksindyc_output", "n3arx", "arx"))
        if m in result.predictions
    ]
    fig = Figure(figsize=(8.0, 5.5), layout="constrained")
    ax, ax_e = fig.subplots(2, 1, sharex=True, height_ratios=(3, 1.3))
    ax.plot(t, y, color="0.15", lw=1.6, label="measured")
    for i, m in enumerate(show):
        yp = result.predictions[m]
        # the RMSE of the curve drawn (N3ARX: its first seed; the table has the mean)
        score = evaluate(y, yp)["rmse"]
        name = _SHORT.get(m, m) + (" (first seed)" if m == "n3arx" else "")
        status = next(
            (r.get("status") for r in result.rows if r.get("method") == m), None
        )
        lab = (
            f"{name}: RMSE {score:.3f} V"
            if math.isfinite(score)
            else f"{name}: {'failed' if status == 'failed' else 'diverged'}"
        )
        ax.plot(t, yp, lw=1.0, color=f"C{i}", ls="-" if i == 0 else "--", label=lab)
        ax_e.plot(t, yp - y, lw=0.8, color=f"C{i}")
    ax.axhline(10.0, color="0.6", lw=0.6, ls=":")
    ax.set_ylabel("lower-tank level y [V]")
    fig.suptitle("Cascaded Tanks: test record, free-run simulation", fontsize="medium")
    fig.legend(loc="outside lower center", fontsize="small", frameon=False, ncol=3)
    ax_e.axhline(0.0, color="0.15", lw=0.6)
    ax_e.set_ylabel("error [V]")
    ax_e.set_xlabel("time t [s]")
    return fig


def plot_residuals(result: StudyResult) -> Any:
    """The grey box's free-run residuals (simulated minus measured) [V] on both records
    (and the hybrid grey box's, when the study has one).

    Top: over time, the estimation record (its own free run from the estimated initial
    state) and the test record; bottom: against the measured level, where a wrong outlet
    law or overflow level shows as a trend or a kink. Returns a
    ``matplotlib.figure.Figure`` (never saved here), or None without a grey box.
    """
    from matplotlib.figure import Figure

    gb = result.greybox
    if gb is None:
        return None
    train, test = result.data.train, result.data.test
    records = {
        "estimation": (train, gb.simulate(train).y[:, 0]),
        "test": (test, result.predictions.get("nl2sq")),
    }
    hyb = result.hybrid
    if hyb is not None:  # the hybrid's runs beside the grey box's
        records["hybrid, estimation"] = (train, hyb.outputs(train.u, train.dt, hyb.x0))
        records["hybrid, test"] = (test, result.predictions.get("hybrid"))
    fig = Figure(figsize=(8.0, 5.5), layout="constrained")
    ax_t, ax_y = fig.subplots(2, 1)
    for i, (name, (rec, y_sim)) in enumerate(records.items()):
        if y_sim is None:
            continue
        y = rec.y[:, 0]
        e = np.asarray(y_sim, dtype=float) - y
        score = evaluate(y, y_sim)["rmse"]
        lab = f"{name} record (RMSE {score:.3f} V)"
        ls = "-" if i < 2 else "--"
        ax_t.plot(rec.t, e, lw=0.8, color=f"C{i}", ls=ls, label=lab)
        ax_y.plot(y, e, ".", ms=2.0, color=f"C{i}", label=lab)
    for ax in (ax_t, ax_y):
        ax.axhline(0.0, color="0.15", lw=0.6)
        ax.set_ylabel("residual [V]")
    ax_t.set_xlabel("time t [s]")
    ax_y.set_xlabel("measured level y [V]")
    ax_y.axvline(10.0, color="0.6", lw=0.6, ls=":")
    fig.suptitle("Cascaded Tanks: grey-box free-run residuals", fontsize="medium")
    fig.legend(
        *ax_t.get_legend_handles_labels(),
        loc="outside lower center",
        fontsize="small",
        frameon=False,
        ncol=2,
    )
    return fig
