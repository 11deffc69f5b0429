"""Can an equation-error regression find kSINDYc's noise-free support on a noisy record?

The noise issue asks that kSINDYc's support at 30 dB equal its noise-free support. Every
support selector of the SINDy family (STLSQ's λ sweep, ensembles, best subset) ranks
candidate supports by their *equation* error: the residual of the regression of the
(smoothed) derivatives on the library. This benchmark asks the strongest form of that
question: for every equation, among *all* subsets of the library of the noise-free
support's size, where does the noise-free support rank by residual on the noisy record?
Rank 0 means the best possible equation-error selector of that size would choose it.

The records are the noise bench's (:func:`bench.harness.job_data`: holdout, PRBS,
:func:`nlsysid.noise.add_measurement_noise`), the regression rows kSINDYc's own
(smoothed finite differences per input segment, the library on the noisy states, the
segment-end rows dropped), columns scaled to unit RMS. The column is left out (its
noise-free support has 164 of 342 terms: no exhaustive search), as is the bioreactor
(its record lies on an invariant line that makes its equations' support unidentifiable,
bench/RESULTS.md "Diagnosis for the goals still open").

Run: ``python -m bench.bench_support_subsets [--seeds 2] [--snr 30] [--no-write]``.
"""

from __future__ import annotations

import argparse
import itertools
import math
import warnings
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

import nlsysid
from bench.harness import Session, job_data, md_table, write_section
from nlsysid.noise import add_measurement_noise
from nlsysid.signals import PRBS

COMMAND = "python -m bench.bench_support_subsets"
PLANTS = ("three_tank", "cstr", "heat_exchanger")


def subset_ranks(theta: NDArray, b: NDArray, true: tuple[int, ...]) -> dict[str, Any]:
    """Rank of ``true`` among all column subsets of its size by least-squares residual.

    Returns the rank (0 = smallest residual), the number of subsets, the best subset and
    the ratio of the true subset's residual to the best one's.
    """
    k = len(true)
    rss = {}
    for cols in itertools.combinations(range(theta.shape[1]), k):
        a = theta[:, cols]
        c = np.linalg.lstsq(a, b, rcond=None)[0]
        rss[cols] = float(np.sum((a @ c - b) ** 2))
    order = sorted(rss, key=rss.__getitem__)
    return {
        "rank": order.index(true),
        "n_subsets": len(order),
        "best": order[0],
        "ratio": rss[true] / rss[order[0]],
    }


def run_plant(plant_name: str, seed: int, snr: float) -> list[dict[str, Any]]:
    """One row per equation of one plant and seed."""
    plant = nlsysid.plants.get(plant_name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        clean_jd = job_data(plant, PRBS(), "holdout", seed, None)
        clean = nlsysid.methods.get("ksindyc", plant=plant).fit(
            clean_jd.split.train, clean_jd.split.train_mask
        )
        jd = job_data(
            plant, PRBS(), "holdout", seed, partial(add_measurement_noise, snr_db=snr)
        )
        tr, mask = jd.split.train, jd.split.train_mask
        # a cheap fit only to set up the library and the noisy-record settings
        est = nlsysid.methods.get(
            "ksindyc", plant=plant, refine=False, n_coarse=2, n_fine=0
        ).fit(tr, mask)
        probs = est._derivative_problems(
            tr.t, tr.x, tr.u, mask, est.monomials_.n_features
        )
    theta, x_dot, _ = probs.get("dropped", next(iter(probs.values())))["rows"]
    theta = theta / np.sqrt(np.mean(theta**2, axis=0))
    names = est.feature_names_
    rows = []
    for i in range(x_dot.shape[1]):
        true = tuple(int(j) for j in np.flatnonzero(clean.coef_[i]))
        if not true or math.comb(theta.shape[1], len(true)) > 200_000:
            continue
        got = subset_ranks(theta, x_dot[:, i], true)
        rows.append(
            {
                "plant": plant_name,
                "seed": seed,
                "equation": f"d{est._state_names()[i]}/dt",
                "true": [names[j] for j in true],
                "best": [names[j] for j in got["best"]],
                **{k: got[k] for k in ("rank", "n_subsets", "ratio")},
            }
        )
    return rows


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--snr", type=float, default=30.0)
    ap.add_argument("--plants", nargs="+", default=list(PLANTS))
    ap.add_argument("--no-write", action="store_true", help="do not touch RESULTS.md")
    args = ap.parse_args(argv)
    session = Session()
    rows = [
        r
        for p in args.plants
        for s in range(args.seeds)
        for r in run_plant(p, s, args.snr)
    ]
    session.stop()
    head = [
        "plant",
        "seed",
        "equation",
        "noise-free support",
        "rank of it",
        "best subset of that size",
        "residual ratio",
    ]
    body = [
        [
            r["plant"],
            r["seed"],
            r["equation"],
            ", ".join(r["true"]),
            f"{r['rank']} of {r['n_subsets']}",
            ", ".join(r["best"]),
            f"{r['ratio']:.3g}",
        ]
        for r in rows
    ]
    first = sum(r["rank"] == 0 for r in rows)
    text = "\n".join(
        [
            f"SNR {args.snr:g} dB. Rank 0: the noise-free support has the smallest "
            "equation-error residual of all subsets of its size; residual ratio: its "
            "residual over the best subset's.",
            "",
            *md_table(head, body),
            "",
            f"The noise-free support ranks first in {first} of {len(rows)} equations. "
            f"{session.total:.0f} s wall, load {session.load0:.1f} -> "
            f"{session.load1:.1f}.",
        ]
    )
    print(text)
    if not args.no_write:
        write_section(
            "support_subsets",
            "Noise-free support against every subset of its size (equation error)",
            text,
            COMMAND,
        )


if __name__ == "__main__":
    main()
