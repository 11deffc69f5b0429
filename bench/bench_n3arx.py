"""N3ARX on the five paper plants: CPU time and free-run accuracy against ARX.

Per plant and seed: the holdout protocol's PRBS records of an experiment job at that
seed (``bench.harness.job_data``: train on one realisation, test on a fresh one); N3ARX
with its defaults (validation grid of lags x width, the job's ``random_state``) against a
linear ARX of the lags N3ARX chose, and against ARX with its own lag choice. Times are
wall-clock seconds of ``fit`` (the whole grid, the refit included) and of one free run of
the test record.

Run: ``python -m bench.bench_n3arx [--seeds 0 1 2]``
"""

from __future__ import annotations

import argparse

import numpy as np

import nlsysid
from bench import harness
from bench.harness import clock, md_table, write_section
from nlsysid import protocols
from nlsysid.identify import narx_loops
from nlsysid.identify.arx import ARX
from nlsysid.identify.n3arx import N3ARX
from nlsysid.metrics import evaluate
from nlsysid.signals import PRBS


def run(model, split: protocols.Split) -> tuple[float, float, float]:
    """Fit seconds, simulate seconds, free-run test RMSE."""
    _, t_fit, _ = clock(model.fit, split.train, split.train_mask)
    sim, t_sim, _ = clock(model.simulate, split.test)
    r = evaluate(split.test.y, sim.y, split.test_mask, n_warmup=model.n_warmup_)["rmse"]
    return t_fit, t_sim, r


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = ap.parse_args()
    narx_loops.warm_up()  # numba: load or compile the free-run loops before the clocks
    rows, per_plant = [], {}
    for name in nlsysid.plants.PAPER_PLANTS:
        for seed in args.seeds:
            split = harness.split(name, PRBS(), "holdout", seed)
            n3 = N3ARX(random_state=harness.fit_seed(seed))
            f_n3, s_n3, r_n3 = run(n3, split)
            arx = ARX(na=n3.na_, nb=n3.nb_, nk=n3.nk_)
            _, _, r_a = run(arx, split)
            _, _, r_ag = run(ARX(), split)
            ratio = r_n3 / r_a
            rows.append(
                f"| {name} | {seed} | ({n3.na_}, {n3.nb_}, {n3.width_}) | "
                f"{n3.complexity()} | {n3.history_['best_epoch']} | {f_n3:.2f} | "
                f"{1e3 * s_n3:.1f} | {r_n3:.4g} | {r_a:.4g} | {ratio:.3f} | {r_ag:.4g} |"
            )
            per_plant.setdefault(name, []).append((ratio, f_n3 + s_n3))
            print(rows[-1], flush=True)
    summary = []
    for name, vals in per_plant.items():
        ratios = np.array([v[0] for v in vals])
        times = np.array([v[1] for v in vals])
        wins = int(np.sum(ratios < 1.0))
        summary.append(
            f"| {name} | {wins}/{len(ratios)} | {np.median(ratios):.3f} | "
            f"{ratios.min():.3f}-{ratios.max():.3f} | {times.max():.1f} |"
        )
    body = "\n".join(
        [
            "Holdout protocol, PRBS: the records of an experiment job at `seed` (train on "
            "one realisation, test on a fresh one; the job's seed streams, its "
            "`random_state` for N3ARX). N3ARX with its defaults (coordinate search of "
            "lags {1,2,3} x width {8,16,32}: 5 trainings, validated on the last 20 % of the training record, free-run "
            "early stopping checked every 4 epochs, refit on all training "
            "samples); ARX of the lags N3ARX chose (ratio = N3ARX / ARX, below 1: N3ARX "
            "better), and ARX choosing its own lags on the same validation block. RMSE "
            "in the plant's output unit, free run from the first max-lag samples, which "
            "are not scored. Fit time includes the whole search and the refit (goal: "
            "train + simulate <= 30 s per plant on one CPU thread).",
            "",
            *md_table(
                (
                    "plant",
                    "N3ARX wins",
                    "median ratio",
                    "ratio range",
                    "max train+sim s",
                ),
                summary,
            ),
            "",
            *md_table(
                (
                    "plant",
                    "seed",
                    "(na, nb, width)",
                    "weights",
                    "best epoch",
                    "fit s",
                    "sim ms",
                    "N3ARX RMSE",
                    "ARX same lags",
                    "ratio",
                    "ARX own lags",
                ),
                rows,
            ),
        ]
    )
    write_section(
        "n3arx",
        "N3ARX vs ARX: free-run test RMSE and CPU time per plant",
        body,
        "python -m bench.bench_n3arx --seeds " + " ".join(map(str, args.seeds)),
    )


if __name__ == "__main__":
    main()
