"""Cost of ensemble SINDy (:func:`nlsysid.identify.sindy.ensemble.bag`): 50 and 100 bags
of a 2000 x 40 regression with 3 targets in 100 segments of 20 rows (writes
bench/RESULTS.md, section "sindy_ensemble"; ``--dry-run`` only prints).

Why: a bag is one ``scaled_problem`` (RMS scaling and QR compression) and one STLSQ on
the compressed problem; the estimator runs the ensemble once per fit, at the chosen λ,
so it must stay a small part of a fit. One BLAS thread, as in the estimator's fit.

    python -m bench.bench_sindy_ensemble
"""

from __future__ import annotations

import argparse

import numpy as np

from bench.harness import Session, clock, load, md_table, write_section
from nlsysid.blas_threads import one_blas_thread
from nlsysid.identify.sindy.ensemble import bag, support
from nlsysid.identify.sindy.regression import scaled_problem, stlsq

COMMAND = "python -m bench.bench_sindy_ensemble"
N_ROWS, N_COLS, N_TARGETS, PER_SEGMENT = 2000, 40, 3, 20
SETTINGS = {"scaling": True, "alpha": 1e-12, "max_iter": 20}
REPEATS = 3


def problem(seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Columns over six decades, 2-3 true terms per equation, 5 % noise."""
    rng = np.random.default_rng(seed)
    scale = np.logspace(-3, 3, N_COLS)
    theta = rng.normal(size=(N_ROWS, N_COLS)) * scale
    xi = np.zeros((N_TARGETS, N_COLS))
    for i, cols in enumerate(([1, 5], [10, 20, 30], [0, 39])):
        xi[i, cols] = rng.choice([-2.0, -1.0, 1.0, 2.0], len(cols)) / scale[cols]
    clean = theta @ xi.T
    target = clean + 0.05 * clean.std(axis=0) * rng.normal(size=clean.shape)
    return theta, target, np.arange(N_ROWS) // PER_SEGMENT, xi


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dry-run", action="store_true", help="print, do not write")
    dry = ap.parse_args().dry_run
    session = Session()
    theta, target, groups, xi = problem()
    rows = []
    with one_blas_thread():
        bag(
            theta,
            target,
            groups,
            0.1,
            n_models=2,
            rng=np.random.default_rng(0),
            **SETTINGS,
        )
        prob, _, one_qr = clock(scaled_problem, theta, target, True)
        _, _, one_stlsq = clock(
            stlsq, prob["a"], prob["b"], 0.1, alpha=1e-12, max_iter=20
        )
        for n_models in (50, 100):
            best_wall = best_cpu = np.inf
            for r in range(REPEATS):
                rng = np.random.default_rng(r)
                ens, wall, cpu = clock(
                    bag,
                    theta,
                    target,
                    groups,
                    0.1,
                    n_models=n_models,
                    rng=rng,
                    **SETTINGS,
                )
                best_wall, best_cpu = min(best_wall, wall), min(best_cpu, cpu)
            exact = bool(np.array_equal(support(ens), xi != 0))
            rows.append(
                [
                    n_models,
                    f"{best_wall:.3f}",
                    f"{best_cpu:.3f}",
                    f"{1e3 * best_cpu / n_models:.2f}",
                    "yes" if exact else "no",
                ]
            )
    session.stop()
    body = "\n".join(
        [
            f"Problem: {N_ROWS} rows x {N_COLS} columns (six decades of scale), {N_TARGETS} "
            f"targets, {N_ROWS // PER_SEGMENT} segments of {PER_SEGMENT} rows, 5 % noise; "
            f"λ = 0.1 (scaled); best of {REPEATS} runs, one BLAS thread. One full-data "
            f"`scaled_problem` {1e3 * one_qr:.2f} ms CPU, one `stlsq` {1e3 * one_stlsq:.2f} ms CPU.",
            "",
            *md_table(
                [
                    "bags",
                    "wall [s]",
                    "CPU [s]",
                    "CPU per bag [ms]",
                    "support = truth (inclusion >= 0.5)",
                ],
                rows,
            ),
            "",
            f"Load average {session.load0:.2f} before, {load():.2f} after; "
            f"total {session.total:.1f} s.",
        ]
    )
    print(body)
    if not dry:
        write_section(
            "sindy_ensemble", "Ensemble SINDy: cost of bagging", body, COMMAND
        )


if __name__ == "__main__":
    main()
