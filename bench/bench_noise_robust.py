"""Identification under measurement noise: the goals of the noise issue, measured.

The protocol is a new user's: the holdout protocol on PRBS records, white measurement
noise (:func:`nlsysid.noise.add_measurement_noise`) on the training and test records,
default hyperparameters, the free run from the test record's (noisy) first state scored
against the fresh record's noise-free output. The data of a cell are those of an
``nlsysid-run`` job with the same seed (:func:`bench.harness.job_data`).

Reported, per method and SNR: the share of fits with free-run fit >= 90 % (30 dB) or
>= 80 % (20 dB), the diverged and failed fits, the median test RMSE per plant against
NL2SQ's, and (for the SINDy family) how often the support at an SNR equals the
noise-free support of the same seed.

Run: ``python -m bench.bench_noise_robust [--seeds 5] [--snr 30 20] [--methods ...]
[--jobs 2] [--no-write]``.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

import nlsysid
from bench.harness import (
    Session,
    clock,
    fit_seed,
    job_data,
    md_table,
    score_free_run,
    write_section,
)
from nlsysid.identify.base import IdentificationError
from nlsysid.noise import add_measurement_noise
from nlsysid.signals import PRBS

COMMAND = "python -m bench.bench_noise_robust"
PLANTS = ("three_tank", "cstr", "heat_exchanger", "bioreactor", "distillation")
METHODS = ("ksindyc", "sindyc", "nl2sq")
#: the fit goal per SNR (the issue's "Must show")
GOAL = {30.0: 90.0, 20.0: 80.0, 40.0: 90.0, 10.0: 50.0}


def run_one(
    plant: str, method: str, snr: float | None, seed: int, overrides: dict[str, Any]
) -> dict[str, Any]:
    """One fit and its scores (never raises: a failure is a row)."""
    noise = None if snr is None else partial(add_measurement_noise, snr_db=snr)
    p = nlsysid.plants.get(plant)
    jd = job_data(p, PRBS(), "holdout", seed, noise)
    row: dict[str, Any] = {
        "plant": plant,
        "method": method,
        "snr": snr,
        "seed": seed,
    }
    est = nlsysid.methods.get(method, plant=p, **overrides.get(method, {}))
    if "random_state" in est.get_params():
        est.set_params(random_state=fit_seed(seed))
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            _, wall, cpu = clock(est.fit, jd.split.train, jd.split.train_mask)
            row.update(score_free_run(est, jd))
    except IdentificationError as err:
        return {**row, "status": "error", "error": str(err)[:200]}
    row.update(
        wall_s=wall,
        cpu_s=cpu,
        warnings=sorted({type(w.message).__name__ for w in caught}),
    )
    if hasattr(est, "coef_") and method != "nl2sq":
        row["support"] = (np.asarray(est.coef_) != 0).astype(int).tolist()
    return row


def _cells(args: argparse.Namespace) -> list[tuple[str, str, float | None, int]]:
    cells = []
    snrs: list[float | None] = [float(s) for s in args.snr]
    if any(m != "nl2sq" for m in args.methods):
        snrs = [None, *snrs]  # the noise-free supports
    for snr in snrs:
        for m in args.methods:
            if snr is None and m == "nl2sq":
                continue
            for p in args.plants:
                for s in range(args.seeds):
                    cells.append((p, m, snr, s))
    return cells


def summarise(rows: list[dict[str, Any]], snrs: list[float]) -> str:
    """The goal table, the per-plant medians against NL2SQ and the support counts."""
    key = {(r["plant"], r["method"], r["snr"], r["seed"]): r for r in rows}
    methods = sorted({r["method"] for r in rows}, key=lambda m: (m == "nl2sq", m))
    plants = [p for p in PLANTS if any(r["plant"] == p for r in rows)]
    out = []
    head = ["method", "SNR [dB]", "fits", "fit >= goal", "diverged", "errors"]
    body = []
    for m in methods:
        for snr in snrs:
            rs = [r for r in rows if r["method"] == m and r["snr"] == snr]
            if not rs:
                continue
            goal = GOAL.get(snr, 80.0)
            hit = sum(r.get("fit", -math.inf) >= goal for r in rs)
            div = sum(r["status"] == "diverged" for r in rs)
            err = sum(r["status"] == "error" for r in rs)
            body.append(
                [
                    m,
                    f"{snr:g}",
                    len(rs),
                    f"{hit} ({100 * hit / len(rs):.0f} %, goal {goal:g} %)",
                    div,
                    err,
                ]
            )
    out += [*md_table(head, body), ""]
    # median test RMSE per plant, and its ratio to NL2SQ's
    head = [
        "plant",
        "SNR [dB]",
        *[f"{m} median RMSE" for m in methods],
        "ratio to nl2sq",
    ]
    body = []
    for snr in snrs:
        for p in plants:
            med = {}
            for m in methods:
                v = [
                    key[(p, m, snr, s)].get("rmse", math.inf)
                    for s in range(100)
                    if (p, m, snr, s) in key
                ]
                med[m] = statistics.median(v) if v else math.nan
            ratio = ", ".join(
                f"{m} {med[m] / med['nl2sq']:.2g}"
                for m in methods
                if m != "nl2sq" and "nl2sq" in med and med["nl2sq"] > 0
            )
            body.append([p, f"{snr:g}", *[f"{med[m]:.3g}" for m in methods], ratio])
    out += [*md_table(head, body), ""]
    # support at each SNR against the noise-free support of the same seed
    head = ["method", "SNR [dB]", *plants]
    body = []
    for m in methods:
        if m == "nl2sq":
            continue
        for snr in snrs:
            cells = []
            for p in plants:
                n = same = 0
                for s in range(100):
                    a, b = key.get((p, m, snr, s)), key.get((p, m, None, s))
                    if a is None or b is None:
                        continue
                    n += 1
                    same += a.get("support") is not None and a.get("support") == b.get(
                        "support"
                    )
                cells.append(f"{same}/{n}")
            body.append([m, f"{snr:g}", *cells])
    out += ["Support equal to the noise-free support of the same seed:", ""]
    out += md_table(head, body)
    return "\n".join(out)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--snr", type=float, nargs="+", default=[30.0, 20.0])
    ap.add_argument("--methods", nargs="+", default=list(METHODS))
    ap.add_argument("--plants", nargs="+", default=list(PLANTS))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        help="method.param=value (JSON value), e.g. ksindyc.differentiation='\"fd\"'",
    )
    ap.add_argument("--json", type=Path, help="write the rows here (as they come)")
    ap.add_argument(
        "--summarise", type=Path, help="only summarise the rows of this JSON file"
    )
    ap.add_argument("--no-write", action="store_true", help="do not touch RESULTS.md")
    args = ap.parse_args(argv)
    overrides: dict[str, dict[str, Any]] = {}
    for s in args.set:
        lhs, val = s.split("=", 1)
        m, p = lhs.split(".", 1)
        overrides.setdefault(m, {})[p] = json.loads(val)
    if args.summarise:
        print(summarise(json.loads(args.summarise.read_text()), args.snr))
        return
    session = Session()
    cells = _cells(args)
    rows = []
    with ProcessPoolExecutor(args.jobs) as pool:
        futs = [pool.submit(run_one, *c, overrides) for c in cells]
        for f in as_completed(futs):
            rows.append(f.result())
            if args.json:  # a partial run keeps what it has
                args.json.write_text(json.dumps(rows, indent=1, default=str))
    rows.sort(key=lambda r: (str(r["snr"]), r["method"], r["plant"], r["seed"]))
    session.stop()
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1, default=str))
    text = summarise(rows, [float(s) for s in args.snr])
    cpu = sum(r.get("cpu_s", 0.0) for r in rows)
    text += (
        f"\n\n{len(rows)} fits in {session.total:.0f} s wall ({cpu:.0f} s CPU in the "
        f"fits), {args.jobs} workers, load {session.load0:.1f} -> {session.load1:.1f}."
    )
    if overrides:
        text += f" Overrides: {overrides}."
    print(text)
    if not args.no_write:
        write_section(
            "noise_robust", "Identification under measurement noise", text, COMMAND
        )


if __name__ == "__main__":
    main()
