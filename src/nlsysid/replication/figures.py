"""The paper's figures from tidy frames (Figs. 2-13) and the replication's extra figures.

Every function takes a tidy :class:`pandas.DataFrame`, returns a
:class:`matplotlib.figure.Figure` and never saves it (``nlsysid-replicate`` does). As in
:mod:`nlsysid.viz`, figures are built without pyplot (no global state, safe in workers).
Axes carry physical units; the paper's figure number is in the title.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import NullFormatter

from nlsysid.canm.options import LEVELS
from nlsysid.replication.labels import CLASS_LIMITS

#: one colour and marker per method, fixed so every figure reads the same
METHOD_STYLE: dict[str, dict[str, str]] = {
    "ksindyc": {"color": "tab:blue", "marker": "o", "ls": "--"},
    "n3arx": {"color": "tab:orange", "marker": "s", "ls": "-."},
    "nl2sq": {"color": "tab:green", "marker": "^", "ls": ":"},
    "sindyc": {"color": "tab:purple", "marker": "D", "ls": (0, (5, 1, 1, 1))},
    "arx": {"color": "tab:brown", "marker": "v", "ls": (0, (1, 1))},
}
_FALLBACK = ("tab:red", "tab:pink", "tab:gray", "tab:olive", "tab:cyan")


def style(method: str, i: int = 0) -> dict[str, str]:
    """Colour, marker and line style of ``method``."""
    return METHOD_STYLE.get(
        method, {"color": _FALLBACK[i % len(_FALLBACK)], "marker": "x", "ls": "--"}
    )


def _unit(u: str) -> str:
    return f" [{u}]" if u and u != "-" else ""


def response_figure(
    pred: pd.DataFrame,
    *,
    title: str,
    output_label: str,
    output_unit: str,
    time_unit: str,
    labels: Mapping[str, str] | None = None,
) -> Figure:
    """True and learned output of one plant under one excitation, all methods on one axis
    (the layout of the paper's Figs. 2-11).

    Parameters
    ----------
    pred : DataFrame
        Tidy: ``method, t, y_true, y_pred`` and optionally ``status`` (``diverged`` runs
        are listed in the legend, not drawn) and ``test_rmse`` (shown in the legend).
        ``y_true`` is taken from the first method (all methods share the data).
    title : str
        Figure title (with the paper's figure number).
    output_label, output_unit, time_unit : str
        Axis labels in physical units.
    labels : mapping, optional
        Display names of the methods.
    """
    labels = dict(labels or {})
    fig = Figure(figsize=(7.5, 4.2), layout="constrained")
    ax = fig.subplots()
    methods = list(dict.fromkeys(pred["method"]))
    if not methods:
        ax.text(0.5, 0.5, "no runs", ha="center", va="center", transform=ax.transAxes)
    first = pred[pred["method"] == methods[0]] if methods else pred
    t = first["t"].to_numpy(dtype=float)
    y = first["y_true"].to_numpy(dtype=float)
    ax.plot(t, y, color="black", lw=2.2, label="true (y_True)", zorder=1)
    lo, hi = (float(np.nanmin(y)), float(np.nanmax(y))) if y.size else (0.0, 1.0)
    span = hi - lo if hi > lo else max(abs(hi), 1.0) * 0.05
    ylim = (lo - 0.35 * span, hi + 0.35 * span)
    for i, m in enumerate(methods):
        g = pred[pred["method"] == m]
        st = style(m, i)
        lab = labels.get(m, m)
        status = str(g["status"].iloc[0]) if "status" in g else "ok"
        yp = g["y_pred"].to_numpy(dtype=float)
        if "test_rmse" in g and math.isfinite(float(g["test_rmse"].iloc[0])):
            lab += f" (test RMSE {float(g['test_rmse'].iloc[0]):.3g})"
        if status != "ok" or not np.isfinite(yp).any():
            ax.plot(
                [],
                [],
                color=st["color"],
                ls=st["ls"],
                label=f"{lab}: {status}, not drawn",
            )
            continue
        finite = yp[np.isfinite(yp)]
        if finite.size and (finite.min() < ylim[0] or finite.max() > ylim[1]):
            lab += ", leaves the axis"
        ax.plot(
            g["t"], yp, color=st["color"], ls=st["ls"], lw=1.6, label=lab, zorder=2 + i
        )
    ax.set_ylim(*ylim)
    ax.set_xlim(float(t[0]), float(t[-1])) if t.size > 1 else None
    ax.set_xlabel(f"time{_unit(time_unit)}")
    ax.set_ylabel(f"{output_label}{_unit(output_unit)}")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best", framealpha=0.85)
    return fig


def rmse_delta0_figure(
    points: pd.DataFrame,
    *,
    title: str,
    paper_points: pd.DataFrame | None = None,
    limits: Sequence[float] = CLASS_LIMITS,
    labels: Mapping[str, str] | None = None,
    plant_labels: Mapping[str, str] | None = None,
) -> Figure:
    """Test RMSE (log scale) against Δ0, one marker per plant and method (Figs. 12-13).

    Parameters
    ----------
    points : DataFrame
        ``plant, method, delta0, rmse`` (mean over seeds), optionally ``rmse_std`` and
        ``n_bad`` (seeds that diverged or failed; then ``rmse`` may be inf: drawn as an
        up-arrow at the top edge).
    paper_points : DataFrame, optional
        The paper's ``plant, method, delta0, rmse`` (open markers).
    limits : two floats
        Class boundaries of Eq. 8 (vertical lines).
    """
    labels = dict(labels or {})
    plant_labels = dict(plant_labels or {})
    fig = Figure(figsize=(7.5, 4.8), layout="constrained")
    ax = fig.subplots()
    allv = [points["rmse"].to_numpy(dtype=float)]
    if paper_points is not None and len(paper_points):
        allv.append(paper_points["rmse"].to_numpy(dtype=float))
    v = np.concatenate(allv) if allv else np.array([])
    v = v[np.isfinite(v) & (v > 0)]
    ymin, ymax = (float(v.min()) / 3, float(v.max()) * 3) if v.size else (1e-6, 1.0)
    methods = list(dict.fromkeys(points["method"]))
    for i, m in enumerate(methods):
        g = points[points["method"] == m]
        st = style(m, i)
        r = g["rmse"].to_numpy(dtype=float)
        ok = np.isfinite(r) & (r > 0)
        err = g["rmse_std"].to_numpy(dtype=float)[ok] if "rmse_std" in g else None
        ax.errorbar(
            g["delta0"].to_numpy(dtype=float)[ok],
            r[ok],
            yerr=None
            if err is None
            else np.vstack([np.minimum(err, r[ok] * 0.999), err]),
            fmt=st["marker"],
            color=st["color"],
            ms=7,
            capsize=3,
            label=f"{labels.get(m, m)} (ours)",
            zorder=3,
        )
        if (~ok).any():
            ax.scatter(
                g["delta0"].to_numpy(dtype=float)[~ok],
                np.full(int((~ok).sum()), ymax / 1.3),
                marker="^",
                color=st["color"],
                s=60,
                zorder=3,
            )
    if paper_points is not None and len(paper_points):
        for i, m in enumerate(dict.fromkeys(paper_points["method"])):
            g = paper_points[paper_points["method"] == m]
            st = style(m, i)
            ax.scatter(
                g["delta0"],
                g["rmse"],
                marker=st["marker"],
                facecolors="none",
                edgecolors=st["color"],
                s=55,
                label=f"{labels.get(m, m)} (paper)",
                zorder=2,
            )
    if (~np.isfinite(points["rmse"].to_numpy(dtype=float))).any():
        ax.scatter(
            [], [], marker="^", color="gray", label="diverged or failed seed (top edge)"
        )
    for x in limits:
        ax.axvline(x, color="gray", ls="--", lw=1)
    xs = points["delta0"].to_numpy(dtype=float)
    if paper_points is not None and len(paper_points):
        xs = np.concatenate([xs, paper_points["delta0"].to_numpy(dtype=float)])
    xmax = max(1.0, float(np.nanmax(xs)) * 1.05) if xs.size else 1.0
    ax.set_xlim(0.0, xmax)
    ax.set_yscale("log")
    ax.set_ylim(ymin, ymax)
    edges = [0.0, *limits, xmax]
    for a, b, name in zip(edges[:-1], edges[1:], LEVELS, strict=False):
        ax.text(
            (a + b) / 2,
            1.01,
            name,
            transform=ax.get_xaxis_transform(),
            ha="center",
            va="bottom",
            fontsize=9,
            color="gray",
        )
    _plant_labels(ax, points, plant_labels, xmax, bottom=True)
    if paper_points is not None and len(paper_points):
        _plant_labels(ax, paper_points, plant_labels, xmax, bottom=False)
    ax.set_xlabel("Δ0 (CANM, dimensionless)")
    ax.set_ylabel("test RMSE [output unit of each plant]")
    ax.set_title(title, fontsize=10, pad=16)
    ax.grid(alpha=0.3, which="both")
    fig.legend(loc="outside lower center", ncol=4, fontsize=7, framealpha=0.85)
    return fig


def _plant_labels(
    ax: Any,
    points: pd.DataFrame,
    plant_labels: Mapping[str, str],
    xmax: float,
    *,
    bottom: bool,
) -> None:
    """Plant names at their Δ0, ours along the bottom edge (black), the paper's along
    the top edge (grey, italic); close names are stacked so they do not overlap."""
    d0 = points.groupby("plant", sort=False)["delta0"].first().sort_values()
    ends: list[float] = []  # right end of the last label on each stacked line
    for p, x in d0.items():
        text = plant_labels.get(p, p) + ("" if bottom else " (paper)")
        # about one character per 0.0105 of the axis at 7 pt on a 7.5 in figure
        width = 0.0105 * xmax * len(text)
        right = x + width > xmax  # would run off the axis: end the label at x instead
        start, end = (x - width, x) if right else (x, x + width)
        level = next((i for i, e in enumerate(ends) if start > e), len(ends))
        if level == len(ends):
            ends.append(end)
        else:
            ends[level] = end
        y = 0.02 + 0.06 * level if bottom else 0.95 - 0.06 * level
        ax.text(
            x,
            y,
            text,
            transform=ax.get_xaxis_transform(),
            fontsize=7,
            color="black" if bottom else "0.45",
            style="normal" if bottom else "italic",
            ha="right" if right else "left",
            va="bottom" if bottom else "top",
        )


def ablation_figure(
    frame: pd.DataFrame,
    *,
    x: str,
    xlabel: str,
    title: str,
    labels: Mapping[str, str] | None = None,
    plant_labels: Mapping[str, str] | None = None,
    plant_units: Mapping[str, str] | None = None,
    log_x: bool = False,
    inf_label: str | None = None,
) -> Figure:
    """Test RMSE (log) against an ablation axis: one panel per plant (columns) and
    excitation (rows), one line per method.

    ``frame`` has ``plant, excitation, method, <x>, mean, std`` (and ``n_ok``); rows
    without a finite mean are left out of the lines. With ``inf_label``, an infinite
    ``x`` (the noise-free SNR) is drawn at the right end under that tick label.
    """
    labels = dict(labels or {})
    plant_labels = dict(plant_labels or {})
    plant_units = dict(plant_units or {})
    plants = list(dict.fromkeys(frame["plant"]))
    excs = list(dict.fromkeys(frame["excitation"]))
    fig = Figure(
        figsize=(3.0 * max(1, len(plants)), 2.7 * max(1, len(excs)) + 0.6),
        layout="constrained",
    )
    axes = fig.subplots(max(1, len(excs)), max(1, len(plants)), squeeze=False)
    xv = frame[x].to_numpy(dtype=float)
    fin = xv[np.isfinite(xv)]
    x_inf = (
        (fin.max() + (fin.max() - fin.min()) * 0.25 if fin.size > 1 else 1.0)
        if fin.size
        else 1.0
    )
    for r, e in enumerate(excs):
        for c, p in enumerate(plants):
            ax = axes[r][c]
            g = frame[(frame["plant"] == p) & (frame["excitation"] == e)]
            for i, m in enumerate(dict.fromkeys(g["method"])):
                gm = g[g["method"] == m].copy()
                xs = gm[x].to_numpy(dtype=float)
                xs = np.where(np.isinf(xs), x_inf, xs)
                ys = gm["mean"].to_numpy(dtype=float)
                order = np.argsort(xs)
                xs, ys = xs[order], ys[order]
                ok = np.isfinite(ys) & (ys > 0)
                st = style(m, i)
                ax.plot(
                    xs[ok],
                    ys[ok],
                    marker=st["marker"],
                    color=st["color"],
                    ls="-",
                    lw=1.3,
                    ms=5,
                    label=labels.get(m, m),
                )
            ax.set_yscale("log")
            if log_x:
                ax.set_xscale("log")
            ticks = sorted(set(fin.tolist()))
            names = [f"{t:g}" for t in ticks]
            if inf_label is not None and np.isinf(xv).any():
                ticks, names = [*ticks, x_inf], [*names, inf_label]
            ax.set_xticks(
                ticks, names, fontsize=7, rotation=45 if len(ticks) > 5 else 0
            )
            ax.xaxis.set_minor_formatter(NullFormatter())
            ax.set_title(f"{plant_labels.get(p, p)}, {e}", fontsize=9)
            ax.grid(alpha=0.3, which="both")
            if r == len(excs) - 1:
                ax.set_xlabel(xlabel)
            ax.set_ylabel(f"test RMSE{_unit(plant_units.get(p, ''))}", fontsize=8)
    handles, labs = [], []
    for ax in np.ravel(axes):
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labs:
                handles.append(h)
                labs.append(lab)
    if handles:
        fig.legend(
            handles, labs, loc="outside lower center", ncol=len(labs), fontsize=8
        )
    fig.suptitle(title, fontsize=10)
    return fig


def canm_search_figure(
    search: pd.DataFrame,
    *,
    title: str,
    default_reading: str,
    limits: Sequence[float] = CLASS_LIMITS,
    plant_labels: Mapping[str, str] | None = None,
) -> Figure:
    """Δ0 of every CANM reading per cell (grey), the default reading (blue) and the
    paper's printed value (red cross), with the class boundaries.

    ``search`` is :func:`~nlsysid.replication.search.interpretation_search`'s frame (``plant,
    excitation, reading, delta0, paper_delta0``).
    """
    plant_labels = dict(plant_labels or {})
    cells = list(dict.fromkeys(zip(search["plant"], search["excitation"], strict=True)))
    fig = Figure(figsize=(7.5, 0.45 * len(cells) + 1.6), layout="constrained")
    ax = fig.subplots()
    rng = np.random.default_rng(0)  # jitter only, for legibility
    xmax = 1.0
    for k, (p, e) in enumerate(cells):
        g = search[(search["plant"] == p) & (search["excitation"] == e)]
        d = g["delta0"].to_numpy(dtype=float)
        d = d[np.isfinite(d)]
        xmax = max(xmax, float(d.max()) if d.size else 0.0)
        ax.scatter(
            d,
            k + rng.uniform(-0.15, 0.15, d.size),
            s=10,
            color="0.6",
            label="any reading" if k == 0 else None,
        )
        dflt = g[g["reading"] == default_reading]["delta0"].to_numpy(dtype=float)
        ax.scatter(
            dflt,
            [k] * dflt.size,
            s=45,
            color="tab:blue",
            zorder=3,
            label="default reading" if k == 0 else None,
        )
        pv = float(g["paper_delta0"].iloc[0])
        if math.isfinite(pv):
            ax.scatter(
                [pv],
                [k],
                marker="x",
                s=60,
                color="tab:red",
                zorder=4,
                label="paper" if k == 0 else None,
            )
    for x in limits:
        ax.axvline(x, color="gray", ls="--", lw=1)
    ax.set_yticks(
        range(len(cells)), [f"{plant_labels.get(p, p)}, {e}" for p, e in cells]
    )
    ax.invert_yaxis()
    ax.set_xlim(0.0, xmax * 1.05)
    ax.set_xlabel("Δ0 (CANM, dimensionless)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3, axis="x")
    ax.legend(fontsize=8, loc="lower right")
    return fig
