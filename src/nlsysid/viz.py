"""Figures from tidy data frames (style.md B.7): a frame in, a matplotlib ``Figure`` out.

Functions here never save and never touch pyplot's global state (they build a
``matplotlib.figure.Figure`` directly), so they are safe in workers and tests; scripts in
``replication/`` and ``bench/`` save what they get. One small function per figure.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

#: columns of the predictions frame :func:`true_vs_predicted` reads
PREDICTION_COLUMNS = ("t", "u", "y_true", "y_pred", "test")


def true_vs_predicted(
    frame: pd.DataFrame,
    *,
    title: str = "",
    time_unit: str = "",
    y_label: str = "y",
    u_label: str = "u",
    figsize: tuple[float, float] = (7.0, 4.5),
) -> Figure:
    """True and free-run predicted output over time, with the input below.

    Parameters
    ----------
    frame : DataFrame
        One row per sample with columns ``t``, ``u``, ``y_true``, ``y_pred`` and ``test``
        (bool or 0/1: the sample is scored). Test samples are marked on the true output.
    title, time_unit, y_label, u_label : str
        Labels.
    figsize : tuple of float
        Figure size in inches.

    Returns
    -------
    matplotlib.figure.Figure
    """
    missing = [c for c in PREDICTION_COLUMNS if c not in frame.columns]
    if missing:
        raise ValueError(f"true_vs_predicted: frame lacks columns {missing}")
    t = frame["t"].to_numpy(float)
    test = frame["test"].to_numpy().astype(bool)
    fig = Figure(figsize=figsize, layout="constrained")
    ax_y, ax_u = fig.subplots(2, 1, sharex=True, height_ratios=(3, 1))
    ax_y.plot(t, frame["y_true"], color="0.2", lw=1.2, label="true")
    if test.any() and not test.all():
        ax_y.plot(
            t[test],
            frame["y_true"].to_numpy()[test],
            ".",
            ms=2.5,
            color="0.45",
            label="test samples",
        )
    y_pred = frame["y_pred"].to_numpy(float)
    if np.isfinite(y_pred).any():
        ax_y.plot(t, y_pred, color="C1", lw=1.2, ls="--", label="predicted (free run)")
    else:
        ax_y.text(0.5, 0.5, "model diverged", transform=ax_y.transAxes, ha="center")
    ax_y.set_ylabel(y_label)
    ax_y.legend(loc="best", fontsize="small", frameon=False)
    ax_u.step(t, frame["u"], where="post", color="C0", lw=1.0)
    ax_u.set_ylabel(u_label)
    ax_u.set_xlabel(f"t [{time_unit}]" if time_unit else "t")
    if title:
        ax_y.set_title(title, fontsize="medium")
    return fig


def predictions_frame(
    t: Any, u: Any, y_true: Any, y_pred: Any, test: Any
) -> pd.DataFrame:
    """The tidy predictions frame (first input and output channel; extra output channels
    get suffixes ``y_true1, y_pred1, ...``)."""
    u = np.asarray(u, dtype=float).reshape(len(t), -1)
    yt = np.asarray(y_true, dtype=float).reshape(len(t), -1)
    yp = np.asarray(y_pred, dtype=float).reshape(len(t), -1)
    cols: dict[str, Any] = {"t": np.asarray(t, dtype=float), "u": u[:, 0]}
    for j in range(yt.shape[1]):
        sfx = "" if j == 0 else str(j)
        cols[f"y_true{sfx}"] = yt[:, j]
        cols[f"y_pred{sfx}"] = yp[:, j]
    cols["test"] = np.asarray(test, dtype=bool).astype(int)
    return pd.DataFrame(cols)
