"""Benchmark CANM: the default-reading Δ0 table and the full interpretation search.

Times (best of a few repeats, wall clock) the 10-cell table (5 paper plants x {step, prbs})
under the default reading (goal < 10 s) and the interpretation search over every reading
(goal < 2 min), and records how much the PRBS cells move with the PRBS seed. Writes its
section of ``bench/RESULTS.md``.

Run: ``python -m bench.bench_canm``
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from bench.harness import write_section
from nlsysid import canm
from nlsysid.replication import search

TABLE_GOAL_S = 10.0
SEARCH_GOAL_S = 120.0
SEEDS = range(10)


def _best_of(fn, repeats: int) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    t_table, df = _best_of(lambda: search.table(seed=0), 3)
    t_search, found = _best_of(lambda: search.interpretation_search(seed=0), 2)
    n_readings = len(search.readings())

    # PRBS cells under the default reading across seeds (the paper gives one number)
    spread = {}
    for plant in df.loc[df["excitation"] == "prbs", "plant"]:
        vals = np.array(
            [search.table([plant], ["prbs"], seed=s)["delta0"].iloc[0] for s in SEEDS]
        )
        levels = sorted({canm.classify(v) for v in vals})
        spread[plant] = (vals.mean(), vals.std(ddof=1), vals.min(), vals.max(), levels)

    lines = [
        "| what | cells x readings | time [s] | goal [s] |",
        "|---|---|---|---|",
        f"| `search.table()` (default reading) | {len(df)} x 1 | {t_table:.2f} "
        f"| < {TABLE_GOAL_S:g} |",
        f"| `search.interpretation_search()` | {len(df)} x {n_readings} | {t_search:.2f} "
        f"| < {SEARCH_GOAL_S:g} |",
        "",
        "Best of 3 (table) and 2 (search) runs; one true simulation per cell, shared by "
        "all readings in the search.",
        "",
        f"PRBS cells, default reading, seeds {SEEDS.start}-{SEEDS.stop - 1}:",
        "",
        "| plant | mean Δ0 | std | min | max | classes |",
        "|---|---|---|---|---|---|",
    ]
    for plant, (m, s, lo, hi, levels) in spread.items():
        lines.append(
            f"| {plant} | {m:.4g} | {s:.2g} | {lo:.4g} | {hi:.4g} | {', '.join(levels)} |"
        )
    summary = search.search_summary(found)
    lines += [
        "",
        "Cells whose printed Δ0 some reading reproduces (within 10 %): "
        + (
            ", ".join(
                f"{r.plant}/{r.excitation} ({r.n_value_match})"
                for r in summary.itertuples()
                if r.n_value_match
            )
            or "none"
        )
        + ".",
    ]
    body = "\n".join(lines)
    write_section(
        "canm",
        "CANM Δ0 table and interpretation search",
        body,
        "python -m bench.bench_canm",
    )
    print(body)


if __name__ == "__main__":
    main()
