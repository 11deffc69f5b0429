"""CANM against the printed Tables 5-6: the Δ0 table and the interpretation search.

Δ0 itself is :mod:`nlsysid.canm`; here it is only computed and set beside the paper's
printed value, under the default reading (:func:`table`) or under every combination of
the readings the paper leaves open (:func:`interpretation_search`, summarised per cell by
:func:`search_summary`). Nothing is tuned: the grid of readings is fixed in advance.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable
from typing import Any

import numpy as np
import pandas as pd

from nlsysid import canm
from nlsysid import plants as _plants
from nlsysid.canm import (
    LIN_X0,
    NORMALISATIONS,
    POINTS,
    READING_FIELDS,
    VALUE_RTOL,
    WINDOWS,
    CANMOptions,
)
from nlsysid.plants.base import Plant
from nlsysid.replication import paper
from nlsysid.signals import PRBS, Excitation, Step

#: settling bands the interpretation search covers
SEARCH_BANDS = (0.02, 0.05)


def _paper_value(plant: str, excitation: str) -> tuple[float, str | None]:
    """The printed Δ0 and class (NaN, None where the paper has none or the data file is
    not available, e.g. a broken install)."""
    try:
        value, level = paper.delta0(plant, excitation)
    except (OSError, KeyError):
        return math.nan, None
    return (math.nan if value is None else float(value)), level


def _plant_of(p: str | Plant) -> Plant:
    return _plants.get(p) if isinstance(p, str) else p


def _excitation_of(e: str | Excitation) -> Excitation:
    if isinstance(e, Excitation):
        return e
    if e == "step":
        return Step()
    if e == "prbs":
        return PRBS()
    raise ValueError(
        f"unknown excitation {e!r}; expected 'step', 'prbs' or an Excitation"
    )


TABLE_COLUMNS = (
    "plant",
    "excitation",
    "delta0",
    "level",
    "case",
    "t_f",
    "paper_delta0",
    "paper_level",
)
#: columns of :func:`interpretation_search`: the table's, with the reading and the match
SEARCH_COLUMNS = (
    *TABLE_COLUMNS[:2],
    "reading",
    *READING_FIELDS,
    *TABLE_COLUMNS[2:],
    "rel_error",
    "value_match",
    "class_match",
    "error",
)


def table(
    plants: Iterable[str | Plant] | None = None,
    excitations: Iterable[str | Excitation] = ("step", "prbs"),
    options: CANMOptions | None = None,
    seed: int = 0,
) -> pd.DataFrame:
    """The Δ0 table (paper Tables 5-6) under one reading, beside the printed values.

    Parameters
    ----------
    plants : iterable of str or Plant, optional
        Default: the paper's five plants in its order.
    excitations : iterable of {"step", "prbs"} or Excitation
        Default both.
    options : CANMOptions, optional
        The reading (default reading if None).
    seed : int
        Seed of each cell's PRBS (``default_rng(seed)`` per cell, so a cell's value does
        not depend on which other cells are computed).

    Returns
    -------
    pandas.DataFrame
        Columns ``plant, excitation, delta0, level, case, t_f, paper_delta0, paper_level``.
    """
    opt = CANMOptions() if options is None else options
    names = _plants.PAPER_PLANTS if plants is None else plants
    excs = [_excitation_of(e) for e in excitations]
    rows = []
    for p in names:
        plant = _plant_of(p)
        for exc in excs:
            r = canm.delta0(plant, exc, opt, seed=seed)
            pv, pl = _paper_value(plant.name, exc.name)
            rows.append(
                {
                    "plant": plant.name,
                    "excitation": exc.name,
                    "delta0": r.delta0,
                    "level": r.level,
                    "case": r.case,
                    "t_f": r.t_f,
                    "paper_delta0": pv,
                    "paper_level": pl,
                }
            )
    return pd.DataFrame(rows, columns=list(TABLE_COLUMNS))


def readings(base: CANMOptions | None = None) -> list[CANMOptions]:
    """Every combination of the open readings (``READING_FIELDS``; bands
    ``SEARCH_BANDS``), the other options taken from ``base``; the default reading first."""
    b = CANMOptions() if base is None else base
    out = [
        b.replace(point=p, lin_x0=x, normalisation=n, band=bd, window=w)
        for p, x, n, bd, w in itertools.product(
            POINTS, LIN_X0, NORMALISATIONS, SEARCH_BANDS, WINDOWS
        )
    ]
    return out


def interpretation_search(
    plants: Iterable[str | Plant] | None = None,
    excitations: Iterable[str | Excitation] = ("step", "prbs"),
    seed: int = 0,
    *,
    base: CANMOptions | None = None,
    rel_tol: float = VALUE_RTOL,
) -> pd.DataFrame:
    """Δ0 under every reading for every cell, beside the paper's printed value.

    A reading *reproduces the value* of a cell when ``|Δ0 - Δ0_paper| ≤ rel_tol ·
    Δ0_paper`` (default 10 %), and *reproduces the class* when its Eq. 8 class is the
    printed one. Nothing is tuned: the grid of readings is fixed in advance
    (:func:`readings`). Some combinations coincide (the band only acts on a step's
    settling window; ``lin_x0`` is moot for ``point="start"``); all are listed.

    Parameters
    ----------
    plants, excitations, seed :
        As for :func:`table`.
    base : CANMOptions, optional
        Options not searched over (``n_regions``, ``eig_tol``, ``rtol``,
        ``operating_inputs``).
    rel_tol : float
        Relative tolerance for "reproduces the value".

    Returns
    -------
    pandas.DataFrame
        One row per cell and reading: ``plant, excitation, reading`` (label),
        the reading fields, ``delta0, level, case, t_f, paper_delta0, paper_level,
        rel_error, value_match, class_match, error`` (the message where a reading
        could not be evaluated; then ``delta0`` is NaN). See :func:`search_summary`.
    """
    if not (isinstance(rel_tol, int | float) and rel_tol > 0):
        raise ValueError(f"rel_tol must be a positive number, got {rel_tol!r}")
    names = _plants.PAPER_PLANTS if plants is None else plants
    excs = [_excitation_of(e) for e in excitations]
    grid = readings(base)
    rows = []
    for p in names:
        plant = _plant_of(p)
        for exc in excs:
            pv, pl = _paper_value(plant.name, exc.name)
            results = canm.delta0_readings(plant, exc, grid, seed=seed)
            for opt, r in zip(grid, results, strict=True):
                row: dict[str, Any] = {
                    "plant": plant.name,
                    "excitation": exc.name,
                    "reading": opt.label,
                    **{f: getattr(opt, f) for f in READING_FIELDS},
                }
                if isinstance(r, Exception):
                    row.update(
                        delta0=math.nan,
                        level=None,
                        case=None,
                        t_f=math.nan,
                        error=str(r),
                    )
                else:
                    row.update(
                        delta0=r.delta0, level=r.level, case=r.case, t_f=r.t_f, error=""
                    )
                rel = (
                    abs(row["delta0"] - pv) / pv
                    if math.isfinite(pv) and pv > 0 and math.isfinite(row["delta0"])
                    else math.nan
                )
                row.update(
                    paper_delta0=pv,
                    paper_level=pl,
                    rel_error=rel,
                    value_match=bool(rel <= rel_tol),
                    class_match=bool(pl is not None and row["level"] == pl),
                )
                rows.append(row)
    return pd.DataFrame(rows, columns=list(SEARCH_COLUMNS))


def search_summary(search: pd.DataFrame) -> pd.DataFrame:
    """Per cell: how many readings reproduce the printed value and the printed class.

    Columns ``plant, excitation, paper_delta0, paper_level, default_delta0,
    default_level, n_readings, n_value_match, value_readings, n_class_match,
    closest_reading, closest_delta0, closest_rel_error``; ``value_readings`` is "none"
    when no reading reproduces the value.
    """
    default_label = CANMOptions().label
    rows = []
    for (plant, exc), g in search.groupby(["plant", "excitation"], sort=False):
        ok = g[g["value_match"]]
        finite = g[np.isfinite(g["rel_error"].to_numpy(dtype=float))]
        best = finite.loc[finite["rel_error"].idxmin()] if len(finite) else None
        dflt = g[g["reading"] == default_label]
        rows.append(
            {
                "plant": plant,
                "excitation": exc,
                "paper_delta0": g["paper_delta0"].iloc[0],
                "paper_level": g["paper_level"].iloc[0],
                "default_delta0": dflt["delta0"].iloc[0] if len(dflt) else math.nan,
                "default_level": dflt["level"].iloc[0] if len(dflt) else None,
                "n_readings": len(g),
                "n_value_match": len(ok),
                "value_readings": "; ".join(ok["reading"]) if len(ok) else "none",
                "n_class_match": int(g["class_match"].sum()),
                "closest_reading": None if best is None else best["reading"],
                "closest_delta0": math.nan if best is None else best["delta0"],
                "closest_rel_error": math.nan if best is None else best["rel_error"],
            }
        )
    return pd.DataFrame(rows)


def canm_search(seed: int = 0) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The interpretation search over the paper's five plants (every reading of Eqs.
    2-8, a computation of Δ0, not a fit) and its per-cell summary."""
    full = interpretation_search(seed=seed)
    return full, search_summary(full)
