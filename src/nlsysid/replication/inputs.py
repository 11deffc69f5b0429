"""What a report is built from: the tables ``nlsysid-replicate tables`` wrote, read back."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from nlsysid.replication.labels import PROTOCOLS


@dataclass
class Inputs:
    """The written tables a report is built from."""

    runs: pd.DataFrame
    table4: dict[str, pd.DataFrame]
    table56: dict[str, pd.DataFrame]
    canm_cells: pd.DataFrame
    extras: dict[str, pd.DataFrame]
    figures: list[Path]
    tables_dir: Path

    @classmethod
    def of(cls, runs: pd.DataFrame, canm_cells: pd.DataFrame | None = None) -> Inputs:
        """What the claims read (the runs frame and the Δ0 cells), no tables written:
        for judging hand-built runs."""
        return cls(
            runs=runs,
            table4={pr: pd.DataFrame() for pr in PROTOCOLS},
            table56={"step": pd.DataFrame(), "prbs": pd.DataFrame()},
            canm_cells=pd.DataFrame() if canm_cells is None else canm_cells,
            extras={},
            figures=[],
            tables_dir=Path(),
        )


def _read(path: Path) -> pd.DataFrame:
    if not path.is_file() or path.stat().st_size == 0:
        return pd.DataFrame()
    try:
        return pd.read_csv(path)
    except pd.errors.EmptyDataError:
        return pd.DataFrame()


def read_inputs(out: Path) -> Inputs:
    """Read ``out/tables/*.csv`` and list ``out/figures/*.png``."""
    td = out / "tables"
    runs = _read(td / "runs.csv")
    if len(runs):
        runs["noise_snr"] = runs["noise_snr"].astype(float)
        runs["seed"] = pd.to_numeric(runs["seed"], errors="coerce")
    extras = {
        k: _read(td / f"{k}.csv")
        for k in (
            "ksindyc_vs_sindyc",
            "data_size",
            "noise",
            "timing",
            "canm_search",
            "mimo",
            "mimo_delta0",
            "mismatch",
            "regime_search",
        )
    }
    return Inputs(
        runs=runs,
        table4={
            pr: _read(td / f"table4{'' if pr == 'paper' else '_' + pr}.csv")
            for pr in PROTOCOLS
        },
        table56={"step": _read(td / "table5.csv"), "prbs": _read(td / "table6.csv")},
        canm_cells=_read(td / "canm_cells.csv"),
        extras=extras,
        figures=sorted((out / "figures").glob("*.png")),
        tables_dir=td,
    )
