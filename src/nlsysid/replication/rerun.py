"""Two reruns of the pipeline side by side: are their RMSEs and verdicts the same?

A rerun of ``dvc repro`` on the same commit should leave ``replication/`` unchanged apart
from timings. This module compares two replication folders (their
``tables/runs.csv`` and ``REPORT.md``): every job's status and test RMSE, matched on the
job's identity (:data:`nlsysid.replication.runs.KEY`), and every verdict of the report's
"Verdicts at a glance" table, the timing claims among them.

RMSEs are compared bit for bit and within :data:`RTOL`. The tolerance exists because
the output-error refinement of kSINDYc and SINDYc (:mod:`nlsysid.identify.sindy.refine`)
and NL2SQ both run scipy's MINPACK Levenberg-Marquardt (``least_squares(method="lm")``),
whose first step was seen to depend on the contents of memory it does not write: with
bit-identical inputs it proposes one of two steps, depending on what earlier jobs in the
same worker process left behind. Where the problem is flat (a rank-deficient Jacobian,
e.g. collinear library columns under a binary PRBS) the two steps end at RMSEs that
differ in the fifth significant digit.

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
RTOL = 1e-4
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
    """The "Verdicts at a glance" table of a REPORT.md: one row per claim, one column
    per protocol."""
    lines = report.splitlines()
    try:
        start = next(i for i, ln in enumerate(lines) if ln.startswith("## Verdicts at"))
    except StopIteration:
        raise ValueError("REPORT.md has no 'Verdicts at a glance' section") from None
    rows = []
    for ln in lines[start + 1 :]:
        if ln.startswith("## "):
            break
        if ln.startswith("|") and not set(ln) <= set("|-: "):
            rows.append([c.strip() for c in ln.strip().strip("|").split("|")])
    if not rows:
        return pd.DataFrame()
    head, *body = rows
    return pd.DataFrame(body, columns=head)


def compare_verdicts(a: str, b: str) -> pd.DataFrame:
    """The verdicts of two REPORT.md texts that differ (claim, column, A, B); empty when
    they agree everywhere."""
    va, vb = glance_verdicts(a), glance_verdicts(b)
    if list(va.columns) != list(vb.columns) or len(va) != len(vb):
        return pd.DataFrame(
            [{"claim": "(table layout)", "column": "", "A": va.shape, "B": vb.shape}]
        )
    out = []
    claim = va.columns[0]
    for col in va.columns[1:]:
        for (_, ra), (_, rb) in zip(va.iterrows(), vb.iterrows(), strict=True):
            if ra[col] != rb[col]:
                out.append(
                    {"claim": ra[claim], "column": col, "A": ra[col], "B": rb[col]}
                )
    return pd.DataFrame(out, columns=["claim", "column", "A", "B"])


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
