"""Two reruns of the pipeline side by side: are their RMSEs and verdicts the same?

A rerun of ``dvc repro`` on the same commit should leave ``replication/`` unchanged apart
from timings. This module compares two replication folders (their
``tables/runs.csv`` and ``REPORT.md``): every job's status and test RMSE, matched on the
job's identity (:data:`nlsysid.replication.runs.KEY`), and every verdict of the report's
"Verdicts at a glance" table, the timing claims among them.

RMSEs are compared bit for bit and within :data:`RTOL`. The tolerance exists because
scipy's MINPACK Levenberg-Marquardt (``least_squares(method="lm")``), given a
rank-deficient Jacobian, proposes one of two first steps from bit-identical inputs,
depending on the contents of memory it does not write (what earlier jobs in the same
worker process left behind); on a flat problem the two paths can end in different local
minima. With a full-rank Jacobian the step was the same in every trial. The output-error
refinement of kSINDYc and SINDYc (:mod:`nlsysid.identify.sindy.refine`), whose Jacobian
is rank-deficient whenever library columns are collinear (a binary PRBS makes 1, u and u²
so), therefore runs trust-region reflective (``method="trf"``); NL2SQ keeps the paper's
Levenberg-Marquardt: its few physical parameters give well-conditioned Jacobians. Jobs
that differ are listed, and the verdicts must agree.

Usage: ``python -m nlsysid.replication.rerun <replication dir A> <replication dir B>``
(exit status 1 when a job or a verdict differs beyond the tolerance).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from nlsysid.replication.runs import KEY

#: relative tolerance on a test RMSE between two reruns (see the module docstring)
RTOL = 1e-3
#: how two reruns of one job compare
CLASSES = (
    "identical",
    "within tolerance",
    "differs",
    "status differs",
    "only in A",
    "only in B",
)


def _keyed(runs: pd.DataFrame) -> pd.DataFrame:
    key = [k for k in KEY if k in runs]
    r = runs.copy()
    for k in key:  # NaN never equals NaN in a merge key: compare as text
        r[k] = r[k].astype(str)
    return r.drop_duplicates(key, keep="last")


def compare_runs(a: pd.DataFrame, b: pd.DataFrame, rtol: float = RTOL) -> pd.DataFrame:
    """One row per job of either rerun: its identity, status and test RMSE in each, the
    relative difference and its class (:data:`CLASSES`).

    Two infinite (diverged) or two missing RMSEs of the same status are identical.
    """
    key = [k for k in KEY if k in a and k in b]
    cols = [*key, "status", "test_rmse"]
    m = _keyed(a)[cols].merge(
        _keyed(b)[cols], on=key, how="outer", suffixes=("_a", "_b"), indicator=True
    )
    ra = m["test_rmse_a"].astype(float).to_numpy()
    rb = m["test_rmse_b"].astype(float).to_numpy()
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.abs(ra - rb) / np.maximum(np.abs(ra), np.finfo(float).tiny)
    same = (ra == rb) | (np.isnan(ra) & np.isnan(rb))
    cls = np.where(
        same, "identical", np.where(rel <= rtol, "within tolerance", "differs")
    )
    cls = np.where(m["status_a"] != m["status_b"], "status differs", cls)
    cls = np.where(m["_merge"] == "left_only", "only in A", cls)
    cls = np.where(m["_merge"] == "right_only", "only in B", cls)
    m["rel_diff"] = np.where(same, 0.0, rel)
    m["class"] = cls
    return m.drop(columns="_merge")


def glance_verdicts(report: str) -> pd.DataFrame:
    """The verdict tables of a REPORT.md's "Verdicts at a glance" section, long: one row
    per table cell (``row``: the row's first two cells, ``column``, ``verdict``)."""
    lines = report.splitlines()
    try:
        start = next(i for i, ln in enumerate(lines) if ln.startswith("## Verdicts at"))
    except StopIteration:
        raise ValueError("REPORT.md has no 'Verdicts at a glance' section") from None
    tables: list[list[list[str]]] = []
    in_table = False
    for ln in lines[start + 1 :]:
        if ln.startswith("## "):
            break
        is_row = ln.startswith("|")
        if is_row and not set(ln) <= set("|-: "):
            if not in_table:
                tables.append([])
            tables[-1].append([c.strip() for c in ln.strip().strip("|").split("|")])
        in_table = is_row
    out = []
    for head, *body in tables:
        for cells in body:
            row = " / ".join(cells[:2])
            out += [
                {"row": row, "column": col, "verdict": v}
                for col, v in zip(head[2:], cells[2:], strict=True)
            ]
    return pd.DataFrame(out, columns=["row", "column", "verdict"])


def compare_verdicts(a: str, b: str) -> pd.DataFrame:
    """The verdicts of two REPORT.md texts that differ (row, column, A, B; "—" where one
    report lacks the cell); empty when they agree everywhere."""
    va, vb = glance_verdicts(a), glance_verdicts(b)
    m = va.merge(vb, on=["row", "column"], how="outer", suffixes=("_a", "_b"))
    m = m.fillna("—")
    d = m[m["verdict_a"] != m["verdict_b"]]
    return d.rename(columns={"verdict_a": "A", "verdict_b": "B"}).reset_index(drop=True)


def _summary(jobs: pd.DataFrame, verdicts: pd.DataFrame, rtol: float) -> str:
    counts = jobs["class"].value_counts()
    parts = [f"{len(jobs)} jobs; test RMSE (rtol {rtol:g}):"]
    parts += [f"  {c}: {int(counts.get(c, 0))}" for c in CLASSES]
    bad = jobs[jobs["class"] != "identical"].sort_values("rel_diff", ascending=False)
    if len(bad):
        parts.append(bad.head(20).to_string(index=False))
    parts.append(f"verdicts that differ: {len(verdicts)}")
    if len(verdicts):
        parts.append(verdicts.to_string(index=False))
    return "\n".join(parts)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("a", type=Path, help="replication folder of the first rerun")
    ap.add_argument("b", type=Path, help="replication folder of the second rerun")
    ap.add_argument("--rtol", type=float, default=RTOL)
    args = ap.parse_args(argv)
    frames, reports = [], []
    for d in (args.a, args.b):
        runs, report = d / "tables" / "runs.csv", d / "REPORT.md"
        for p in (runs, report):
            if not p.is_file():
                ap.error(
                    f"{p} is missing (a replication folder holds tables/ and REPORT.md)"
                )
        frames.append(pd.read_csv(runs))
        reports.append(report.read_text())
    jobs = compare_runs(*frames, rtol=args.rtol)
    verdicts = compare_verdicts(*reports)
    print(_summary(jobs, verdicts, args.rtol))
    beyond = jobs["class"].isin(["differs", "status differs", "only in A", "only in B"])
    return int(bool(beyond.any()) or len(verdicts) > 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
