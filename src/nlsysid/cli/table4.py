"""``nlsysid-table4``: the paper's Table 4 (test RMSE) recomputed beside the printed one.

For every plant × excitation, each method's free-run test RMSE under the paper protocol
(random 70/30 of one record, Eqs. 29-31; RMSE of Eq. 53 in the output's unit), in the
layout of the paper's Table 4: rows are plants, column groups step | PRBS, methods
kSINDYc, N3ARX, NL2SQ and the plain SINDYc baseline (not in the paper). Each plant has
two lines, ours and the paper's; ``*`` marks the lowest RMSE of a group.

The jobs go through :func:`nlsysid.experiment.run_one` with a ``NullTracker`` (nothing is
logged; use ``nlsysid-run -m experiment=paper`` for tracked runs), composed from
``experiment=paper`` with the Δ0 reading switched off (``canm=none``: Table 4 does not
use it).

Examples
--------
::

    nlsysid-table4                      # seed 0, full horizons
    nlsysid-table4 --quick --jobs 2     # short horizons, two processes
    nlsysid-table4 --seed 3 --csv table4.csv
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

EXCITATIONS = ("step", "prbs")
METHODS = ("ksindyc", "n3arx", "nl2sq", "sindyc")


def _overrides(
    plant: str, excitation: str, method: str, seed: int, quick: bool
) -> list[str]:
    return [
        "experiment=paper",
        f"plant={plant}",
        f"excitation={excitation}",
        f"method={method}",
        f"seed={seed}",
        f"quick={str(quick).lower()}",
        "tracking=none",
        "canm=none",
    ]


def run_cell(overrides: list[str]) -> tuple[float, str, float]:
    """One job: ``(test RMSE, status, seconds)`` (module level: picklable for joblib)."""
    from nlsysid.config import compose
    from nlsysid.experiment import run_job
    from nlsysid.tracking import NullTracker

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = run_job(compose(overrides), NullTracker())
    return res.metrics["test/rmse"], res.status, time.perf_counter() - t0


def _fmt(v: float | None, status: str = "ok") -> str:
    if status == "failed":
        return "failed"
    if v is None:
        return "—"
    if not math.isfinite(v):
        return "diverged" if status == "diverged" else "inf"
    return f"{v:.3e}"


def format_table(
    rows: list[dict],
    plants: Sequence[str],
    methods: Sequence[str],
    seed: int,
    quick: bool,
) -> str:
    """The two-line-per-plant text table of ``rows`` (see :func:`main`)."""
    cell = {(r["plant"], r["excitation"], r["method"]): r for r in rows}
    w, name_w = 11, max(14, *(len(p) for p in plants))
    lines = [
        f"Table 4: test RMSE under the paper protocol (seed {seed}"
        f"{', quick mode' if quick else ''}); each plant: ours, then the paper's;"
        " * = lowest in its group",
        "",
    ]
    group_w = w * len(methods)
    lines.append(
        " " * name_w + " |" + " |".join(e.center(group_w) for e in EXCITATIONS)
    )
    head = "".join(m.rjust(w - 1) + " " for m in methods)
    lines.append("plant".ljust(name_w) + " |" + " |".join(head for _ in EXCITATIONS))
    lines.append("-" * len(lines[-1]))
    for p in plants:
        for who, label in (("test_rmse", p), ("paper_rmse", "  paper")):
            groups = []
            for e in EXCITATIONS:
                vals = {m: cell[(p, e, m)][who] for m in methods}
                finite = {
                    m: v for m, v in vals.items() if v is not None and math.isfinite(v)
                }
                best = min(finite, key=finite.__getitem__) if finite else None
                status = {
                    m: cell[(p, e, m)]["status"] if who == "test_rmse" else "ok"
                    for m in methods
                }
                groups.append(
                    "".join(
                        (_fmt(vals[m], status[m]) + ("*" if m == best else " ")).rjust(
                            w
                        )
                        for m in methods
                    )
                )
            lines.append(label.ljust(name_w) + " |" + " |".join(groups))
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``nlsysid-table4``; returns the exit status."""
    import nlsysid.plants
    from nlsysid.replication import paper

    ap = argparse.ArgumentParser(
        prog="nlsysid-table4",
        description="Recompute the paper's Table 4 (test RMSE, paper protocol) for every "
        "plant x excitation x method, beside the printed values.",
    )
    ap.add_argument("--seed", type=int, default=0, help="the job seed (default 0)")
    ap.add_argument("--quick", action="store_true", help="short horizons, few epochs")
    ap.add_argument(
        "--csv", type=Path, help="also write the long table to this CSV file"
    )
    ap.add_argument("--jobs", type=int, default=1, help="parallel processes (joblib)")
    ap.add_argument(
        "--plants",
        nargs="+",
        default=list(nlsysid.plants.PAPER_PLANTS),
        help="plants (default: the paper's five)",
    )
    ap.add_argument("--methods", nargs="+", default=list(METHODS), help="methods")
    args = ap.parse_args(argv)
    if args.seed < 0:
        ap.error("--seed must be non-negative")

    cells = [(p, e, m) for p in args.plants for e in EXCITATIONS for m in args.methods]
    jobs = [_overrides(p, e, m, args.seed, args.quick) for p, e, m in cells]
    t0 = time.perf_counter()
    if args.jobs > 1:
        from joblib import Parallel, delayed

        results = Parallel(n_jobs=args.jobs)(delayed(run_cell)(j) for j in jobs)
    else:
        results = []
        for k, (j, (p, e, m)) in enumerate(zip(jobs, cells, strict=True), 1):
            results.append(run_cell(j))
            rmse, status, secs = results[-1]
            print(
                f"[{k}/{len(jobs)}] {p} {e} {m}: {_fmt(rmse, status)} ({secs:.1f} s)",
                file=sys.stderr,
                flush=True,
            )
    rows = []
    for (p, e, m), (rmse, status, secs) in zip(cells, results, strict=True):
        printed = paper.rmse(p, e, m)
        rows.append(
            {
                "plant": p,
                "excitation": e,
                "method": m,
                "seed": args.seed,
                "quick": args.quick,
                "status": status,
                "test_rmse": rmse,
                "paper_rmse": printed,
                "seconds": round(secs, 3),
            }
        )
    print(format_table(rows, args.plants, args.methods, args.seed, args.quick))
    print(f"\n{len(rows)} jobs in {time.perf_counter() - t0:.1f} s")
    if args.csv:
        with args.csv.open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
