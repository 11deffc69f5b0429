"""NL2SQ under model mismatch: its test RMSE with the true model, with one fixed
parameter 20 % off either way, and with one mechanism simplified, beside kSINDYc and ARX
on the same records.

Every cell is a holdout PRBS record of a paper plant at seeds 0-2, built through the
experiment's own code (:func:`bench.harness.job_data`), so the records are those of the
``nlsysid-run`` jobs; each method gets that job's ``random_state``. The wrong parameter
per plant is :data:`nlsysid.mismatch.WRONG_PARAMS`; the mechanism the one :data:`nlsysid.mismatch.MECHANISMS`
declares. A growth factor is the median over seeds of the mismatched RMSE over the true
model's (the true model reaches the integrator's tolerance, so the factors are huge: the
mismatched RMSE beside kSINDYc's and ARX's is the comparison that means something).

Usage: ``python -m bench.bench_mismatch [--seeds 3] [--jobs 2] [--no-write]``
"""

from __future__ import annotations

import argparse
import json
import math
from concurrent.futures import ProcessPoolExecutor, as_completed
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
from nlsysid.mismatch import WRONG_PARAMS, mechanisms
from nlsysid.signals import PRBS

COMMAND = "python -m bench.bench_mismatch"
PLANTS = ("cstr", "heat_exchanger", "bioreactor", "distillation", "three_tank")
FACTORS = (0.8, 1.2)
#: the mismatched fits' evaluation budget per sample and residual evaluations: a wrong
#: model drives some trial parameter sets very stiff and the search wanders, and the
#: defaults let each crawl for long; the budget still exceeds what a true-model fit spends
MISMATCH_LIMITS = {"max_rhs_evals_per_sample": 10, "max_nfev": 30}


def variants(plant: str) -> list[tuple[str, dict[str, Any]]]:
    """``(label, NL2SQ keywords)`` of the true model and every mismatch of ``plant``."""
    out: list[tuple[str, dict[str, Any]]] = [("true", {})]
    p = WRONG_PARAMS[plant]
    for f in FACTORS:
        out.append(
            (
                f"{p} x{f:g}",
                {"mismatch_param": p, "mismatch_factor": f, **MISMATCH_LIMITS},
            )
        )
    for m in mechanisms(nlsysid.plants.get(plant)):
        out.append((m, {"mechanism": m, **MISMATCH_LIMITS}))
    return out


def run_one(plant: str, method: str, label: str, kw: dict, seed: int) -> dict[str, Any]:
    """One fit and its test score (never raises: a failure is a row)."""
    p = nlsysid.plants.get(plant)
    jd = job_data(p, PRBS(), "holdout", seed)
    row: dict[str, Any] = {
        "plant": plant,
        "method": method,
        "model": label,
        "seed": seed,
    }
    est = nlsysid.methods.get(method, plant=p, **kw)
    if "random_state" in est.get_params():
        est.set_params(random_state=fit_seed(seed))
    try:
        _, wall, cpu = clock(est.fit, jd.split.train, jd.split.train_mask)
        row.update(score_free_run(est, jd), wall_s=wall, cpu_s=cpu)
    except IdentificationError as err:
        return {**row, "status": "error", "rmse": math.inf, "error": str(err)[:200]}
    if method == "nl2sq":
        row.update(params=est.params_, count_stops=est.n_count_stops_)
    return row


def _median(v: list[float]) -> float:
    return float(np.median(v)) if v else math.nan


def summarise(rows: list[dict[str, Any]]) -> str:
    """One table row per plant x model: NL2SQ's median test RMSE over seeds, its growth
    over the true model's, and kSINDYc's and ARX's median RMSE on the same records."""

    def rmses(plant: str, method: str, model: str) -> list[float]:
        return [
            r["rmse"]
            for r in rows
            if (r["plant"], r["method"], r["model"]) == (plant, method, model)
        ]

    lines = []
    for plant in PLANTS:
        true = rmses(plant, "nl2sq", "true")
        ks = _median(rmses(plant, "ksindyc", "-"))
        arx = _median(rmses(plant, "arx", "-"))
        for label, _ in variants(plant):
            nl = rmses(plant, "nl2sq", label)
            if not nl:
                continue
            growth = [a / b for a, b in zip(nl, true, strict=False) if b > 0]
            beats = sum(v < ks for v in nl)
            lines.append(
                (
                    plant,
                    label,
                    f"{_median(nl):.3g}",
                    "—" if label == "true" else f"{_median(growth):.3g}",
                    f"{ks:.3g}",
                    f"{arx:.3g}",
                    f"{beats}/{len(nl)}",
                )
            )
    head = (
        "plant",
        "NL2SQ model",
        "NL2SQ test RMSE (median)",
        "growth x (median)",
        "kSINDYc",
        "ARX",
        "seeds NL2SQ < kSINDYc",
    )
    stops = sum(r.get("count_stops", 0) for r in rows)
    bad = [r for r in rows if r.get("status") != "ok"]
    text = "\n".join(md_table(head, lines))
    text += (
        f"\n\nHoldout PRBS records, seeds 0-{max(r['seed'] for r in rows)}; the wrong "
        f"parameters: {WRONG_PARAMS}; mismatched fits under {MISMATCH_LIMITS}. Integrations stopped by the evaluation budget in "
        f"the mismatched fits: {stops}. Runs not ok (diverged free run or error): "
        f"{len(bad)}"
    )
    if bad:
        text += (
            " ("
            + ", ".join(
                f"{r['plant']} {r['method']} {r['model']} s{r['seed']}" for r in bad
            )
            + ")"
        )
    return text + "."


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--plants", nargs="+", default=list(PLANTS))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", type=Path, help="write the rows here (as they come)")
    ap.add_argument("--no-write", action="store_true", help="do not touch RESULTS.md")
    args = ap.parse_args(argv)
    cells = []
    for plant in args.plants:
        for s in range(args.seeds):
            cells += [(plant, "nl2sq", lab, kw, s) for lab, kw in variants(plant)]
            cells += [(plant, m, "-", {}, s) for m in ("ksindyc", "arx")]
    session = Session()
    rows = []
    with ProcessPoolExecutor(args.jobs) as pool:
        for f in as_completed([pool.submit(run_one, *c) for c in cells]):
            rows.append(f.result())
            if args.json:
                args.json.write_text(json.dumps(rows, indent=1, default=str))
    session.stop()
    cpu = sum(r.get("cpu_s", 0.0) for r in rows)
    rows.sort(key=lambda r: (r["plant"], r["method"], r["model"], r["seed"]))
    text = summarise(rows)
    text += (
        f"\n\n{len(cells)} fits of {', '.join(args.plants)} "
        f"in {session.total:.0f} s wall ({cpu:.0f} s CPU in the "
        f"fits), {args.jobs} workers, load {session.load0:.1f} -> {session.load1:.1f}."
    )
    print(text)
    if not args.no_write:
        write_section("mismatch", "NL2SQ under model mismatch", text, COMMAND)


if __name__ == "__main__":
    main()
