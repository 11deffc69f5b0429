"""Figures from tidy data frames (style.md B.7): a frame in, a matplotlib ``Figure`` out.

Functions here never save and never touch pyplot's global state (they build a
``matplotlib.figure.Figure`` directly), so they are safe in workers and tests; scripts in
``replication/`` and ``bench/`` save what they get. One small function per figure.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

#: columns of the predictions frame :func:`true_vs_predicted` reads (channel 0; channel
#: ``j >= 1`` of several adds ``u<j>``, ``y_true<j>``, ``y_pred<j>``)
PREDICTION_COLUMNS = ("t", "u", "y_true", "y_pred", "test")


def channel_column(base: str, j: int) -> str:
    """The predictions frame's column of channel ``j`` (``y_true``, ``y_true1``, ...)."""
    return base if j == 0 else f"{base}{j}"


def _n_channels(frame: pd.DataFrame, base: str) -> int:
    j = 1
    while channel_column(base, j) in frame.columns:
        j += 1
    return j


def _labels(label: str | Sequence[str], n: int, what: str) -> list[str]:
    """One label per channel: a sequence of ``n``, or one string (channel-numbered when
    there are several)."""
    if isinstance(label, str):
        return [label] if n == 1 else [f"{label}{j}" for j in range(n)]
    out = list(label)
    if len(out) != n:
        raise ValueError(
            f"true_vs_predicted: {len(out)} {what} labels for {n} {what} channels"
        )
    return out


def _output_panel(ax: Any, t: Any, y_true: Any, y_pred: Any, test: Any) -> None:
    ax.plot(t, y_true, color="0.2", lw=1.2, label="true")
    if test.any() and not test.all():
        ax.plot(t[test], y_true[test], ".", ms=2.5, color="0.45", label="test samples")
    if np.isfinite(y_pred).any():
        ax.plot(t, y_pred, color="C1", lw=1.2, ls="--", label="predicted (free run)")
    else:
        ax.text(0.5, 0.5, "model diverged", transform=ax.transAxes, ha="center")


def true_vs_predicted(
    frame: pd.DataFrame,
    *,
    title: str = "",
    time_unit: str = "",
    y_label: str | Sequence[str] = "y",
    u_label: str | Sequence[str] = "u",
    figsize: tuple[float, float] | None = None,
) -> Figure:
    """True and free-run predicted outputs over time (one panel per output), with the
    inputs below (one panel per input).

    Parameters
    ----------
    frame : DataFrame
        One row per sample with columns ``t``, ``u``, ``y_true``, ``y_pred`` and ``test``
        (bool or 0/1: the sample is scored), and ``u<j>``, ``y_true<j>``, ``y_pred<j>``
        for further channels (:func:`predictions_frame`). Test samples are marked on the
        true output.
    title, time_unit : str
        Labels.
    y_label, u_label : str or sequence of str
        One label per output / input channel (a single string: the one channel's, or a
        stem numbered per channel).
    figsize : tuple of float, optional
        Figure size in inches; default (7, 4.5) for one output and one input, taller for
        more channels.

    Returns
    -------
    matplotlib.figure.Figure
    """
    missing = [c for c in PREDICTION_COLUMNS if c not in frame.columns]
    if missing:
        raise ValueError(f"true_vs_predicted: frame lacks columns {missing}")
    n_y, n_u = _n_channels(frame, "y_true"), _n_channels(frame, "u")
    y_labels = _labels(y_label, n_y, "output")
    u_labels = _labels(u_label, n_u, "input")
    t = frame["t"].to_numpy(float)
    test = frame["test"].to_numpy().astype(bool)
    if figsize is None:
        figsize = (7.0, 4.5 + 2.4 * (n_y - 1) + 0.9 * (n_u - 1))
    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(
        n_y + n_u, 1, sharex=True, height_ratios=(3,) * n_y + (1,) * n_u, squeeze=False
    )[:, 0]
    for j in range(n_y):
        ax = axes[j]
        _output_panel(
            ax,
            t,
            frame[channel_column("y_true", j)].to_numpy(float),
            frame[channel_column("y_pred", j)].to_numpy(float),
            test,
        )
        ax.set_ylabel(y_labels[j])
        ax.legend(loc="best", fontsize="small", frameon=False)
    for j in range(n_u):
        ax = axes[n_y + j]
        ax.step(t, frame[channel_column("u", j)], where="post", color="C0", lw=1.0)
        ax.set_ylabel(u_labels[j])
    axes[-1].set_xlabel(f"t [{time_unit}]" if time_unit else "t")
    if title:
        axes[0].set_title(title, fontsize="medium")
    return fig


def predictions_frame(
    t: Any, u: Any, y_true: Any, y_pred: Any, test: Any
) -> pd.DataFrame:
    """The tidy predictions frame: ``t``, every input (``u``, ``u1``, ...), every output
    (``y_true, y_pred``, ``y_true1, y_pred1``, ...; suffix ``j``: channel ``j``) and
    ``test`` (0/1)."""
    u = np.asarray(u, dtype=float).reshape(len(t), -1)
    yt = np.asarray(y_true, dtype=float).reshape(len(t), -1)
    yp = np.asarray(y_pred, dtype=float).reshape(len(t), -1)
    if yt.shape != yp.shape:
        raise ValueError(f"y_true {yt.shape} and y_pred {yp.shape} differ in shape")
    cols: dict[str, Any] = {"t": np.asarray(t, dtype=float)}
    for j in range(u.shape[1]):
        cols[channel_column("u", j)] = u[:, j]
    for j in range(yt.shape[1]):
        cols[channel_column("y_true", j)] = yt[:, j]
        cols[channel_column("y_pred", j)] = yp[:, j]
    cols["test"] = np.asarray(test, dtype=bool).astype(int)
    return pd.DataFrame(cols)
