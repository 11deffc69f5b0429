"""SINDy fit cost with the λ sweep's selection window (``select_samples``, default 1e5):
kSINDYc and SINDYc default fits at N = 1e4, 1e5, 1e6 on the scaling benchmark's record
(writes bench/RESULTS.md, section "sindy_window").

Why: ``bench.bench_scaling`` (section "scaling"; its 2026-12-13 run, before the window)
found the SINDYc fit growing as N^1.17 from 1e5 to 1e6 samples: each distinct support
of the λ sweep is scored by a free run over the whole training record, and the number
of distinct supports grew from 9 to 15. The sweep's free runs now cover at most
``select_samples`` samples; the regression still uses all N. This script measures the
default fits across the window (below it nothing changed) on the same record as the
scaling benchmark (bioreactor, the same seed rule, every N its first N samples).

    python -m bench.bench_sindy_window
"""

from __future__ import annotations

import argparse
import math

import numpy as np

import nlsysid
from bench.bench_scaling import (
    DECADES,
    INTERMEDIATE,
    LINEAR,
    PLANT,
    choose_seed,
    free_runs,
    segment_counts,
    sweep_note,
)
from bench.harness import Session, clock, load, write_section
from nlsysid.signals import PRBS
from nlsysid.simulate import simulate_excitation

COMMAND = "python -m bench.bench_sindy_window"
SIZES = (10_000, 100_000, 1_000_000)
METHODS = {"kSINDYc": ("ksindyc", {}), "SINDYc-2": ("sindyc", {"degree": 2})}


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    session = Session()
    plant = nlsysid.plants.get(PLANT)
    # the seed the scaling benchmark chooses (its sizes), so the record is the same
    seed, counts = choose_seed(plant, sorted({*DECADES, *INTERMEDIATE}))
    rec = simulate_excitation(
        plant,
        PRBS(),
        rng=np.random.default_rng(seed),
        horizon=(SIZES[-1] - 1) * plant.dt,
    )
    assert segment_counts(rec.u, list(counts)) == counts
    w = rec[:500]  # warm-up: imports and first-call caches, untimed
    for method, kw in METHODS.values():
        nlsysid.methods.get(method, plant=plant, **kw).fit(w)

    rows, cpu, per_run = [], {}, {}
    for label, (method, kw) in METHODS.items():
        for n in SIZES:
            model = nlsysid.methods.get(method, plant=plant, **kw)
            _, wall, c = clock(lambda model=model, n=n: model.fit(rec[:n]))
            cpu[(label, n)] = c
            window = min(n, model.select_samples or n)
            runs = len(free_runs(model))
            per_run[(label, n)] = c / runs
            rows.append(
                f"| {label} | {n:.0e} | {counts[n]} | {window:.0e} | {wall:.2f} | {c:.2f} "
                f"| {c / runs:.3g} | {sweep_note(model)} | {load():.1f} |"
            )
            print(rows[-1], flush=True)

    def slope(label: str, a: int, b: int, of: dict = cpu) -> float:
        return math.log(of[(label, b)] / of[(label, a)]) / math.log(b / a)

    lines = [
        f"Plant: {PLANT}; one PRBS record (seed {seed}, the scaling benchmark's seed "
        "rule), every N its first N samples, all training data. Default fits "
        "(`select_samples` = 1e5: the λ sweep's free runs cover the first 1e5 samples, "
        "the regression all N). One run per cell; seconds wall (CPU).",
        "",
        "| method | N | input segments | selection window | fit wall s | fit CPU s "
        "| CPU s per free run (pruned included) | sweep | load (1 min) |",
        "|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        "| method | CPU slope 1e4 -> 1e5 | CPU slope 1e5 -> 1e6 | no worse than linear? "
        "| slope of CPU per free run, 1e4 -> 1e5 |",
        "|---|---|---|---|---|",
    ]
    for label in METHODS:
        s1, s2 = slope(label, 10_000, 100_000), slope(label, 100_000, 1_000_000)
        ok = "yes" if max(s1, s2) <= LINEAR else "**no**"
        s3 = slope(label, 10_000, 100_000, per_run)
        lines.append(f"| {label} | {s1:.2f} | {s2:.2f} | {ok} | {s3:.2f} |")
    lines += [
        "",
        f"Rule as in the scaling section: a slope <= {LINEAR} counts as linear, here "
        "the larger of the two. Below the window (N <= 1e5) the fit is the one the scaling "
        "section measured: each free run costs about N (last column), and what grows "
        "faster is the number of distinct supports the λ grid gives; "
        "above it the sweep's free runs cost what they cost at 1e5 and only the "
        "regression (derivatives, library, QR) grows with N: the fit's cost tends to "
        "the regression's, linear in N. The price: for records "
        "longer than 1e5 samples λ is chosen on the first 1e5 (set "
        "`select_samples: null` to score on all of them, at the cost of one free run "
        "over the whole record per distinct support). Every record of the paper's grid "
        "has at most 2 000 samples, so the window changes none of its fits.",
        "",
        f"1-minute load average {session.load0:.1f} at the start, {load():.1f} at "
        f"the end (2 cores); whole script {session.elapsed():.0f} s.",
    ]
    write_section(
        "sindy_window",
        "SINDy fits with the selection window: 1e4 to 1e6 samples",
        "\n".join(lines),
        COMMAND,
    )
    print("\n".join(lines))


if __name__ == "__main__":
    main()
