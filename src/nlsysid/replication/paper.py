"""The paper's printed numbers (``replication/paper_tables.yaml``, package data), read once.

Data only: nothing in the package tunes anything toward them.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import yaml

from nlsysid.resources import paper_tables_file


@cache
def tables() -> dict[str, Any]:
    """Tables 4-6 as printed: ``table4[excitation][plant][method]``,
    ``table5[plant]`` (step) and ``table6[plant]`` (PRBS) with ``delta0``, ``level``,
    ``best``, ``operating_point``."""
    with paper_tables_file().open() as fh:
        return yaml.safe_load(fh)


def delta0(plant: str, excitation: str) -> tuple[float | None, str | None]:
    """The printed Δ0 and class for ``plant`` under ``excitation`` (``step``/``prbs``)."""
    row = tables()["table5" if excitation == "step" else "table6"].get(plant)
    return (None, None) if row is None else (float(row["delta0"]), str(row["level"]))


def rmse(plant: str, excitation: str, method: str) -> float | None:
    """The printed Table 4 test RMSE (None where the paper has no value)."""
    v = tables()["table4"].get(excitation, {}).get(plant, {}).get(method)
    return None if v is None else float(v)
