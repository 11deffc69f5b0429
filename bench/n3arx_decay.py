"""N3ARX's L2 weight decay over seeds: the default against weaker decays and none.

The decay (``weight_decay``, default 1e-3, on the network's weight matrices in
standardised units) pulls the model towards its linear term. On clean records the
linear start's one-step residual can be tiny (the table reports its mean square,
``history_["start_loss"]``), so the default penalty can outweigh the data term; :mod:`peers_narx` found our N3ARX scoring as its ARX start on
the step-inside cells, with the decay one candidate reason. This script measures what a
weaker decay does, on every cell and several seeds, so the default is judged on more
than the cells that prompted the question:

* cells: the five paper plants x (step, PRBS), and the step inside the record
  (``Step(t_step_fraction=0.25)``) on the plants whose step changes the input;
  holdout protocol (``bench.peers_narx.cells.holdout``, the records of an experiment job
  at that seed: a step is tested at another level, a PRBS on a fresh realisation);
* per cell and seed: our N3ARX with its defaults (validation grid, early stopping; the
  job's ``random_state``),
  ``solver="adam"`` and ``solver="lm"``, at ``weight_decay`` in ``DECAYS``; the ARX of
  the lags the default chose, for scale;
* reported: free-run test RMSE, and per excitation family and solver the geometric
  mean of (RMSE at that decay / RMSE at the default), the worst such ratio, and the
  number of seeds x cells where it is at least as accurate as the default.

Only RMSEs are reported, so the fits run in two worker processes (every fit is seeded:
the numbers do not depend on the scheduling).

Run: ``python -m bench.n3arx_decay [--seeds 0 1 2]`` (about ten minutes on
two cores; writes its section of RESULTS.md).
"""

from __future__ import annotations

import argparse
import time
import warnings
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from bench.harness import fit_seed, write_section
from bench.peers_narx.cells import (
    STEP_INSIDE,
    holdout,
    paper_cells,
    score,
    step_inside_cells,
)
from nlsysid.excitation_order import ExcitationWarning
from nlsysid.identify.arx import ARX
from nlsysid.identify.n3arx import N3ARX

#: the default first: every ratio is against it
DECAYS = (1e-3, 1e-5, 0.0)
SOLVERS = ("adam", "lm")


def cells() -> list[tuple[str, str]]:
    """The paper's cells, then the step-inside cells (as :mod:`peers_narx` has them)."""
    return paper_cells() + step_inside_cells()


def job(args: tuple[str, str, str, int]) -> dict:
    """Every decay of one solver on one cell and seed: test RMSEs (and the ARX's)."""
    plant, exc, solver, seed = args
    warnings.filterwarnings("ignore", category=ExcitationWarning)
    split = holdout(plant, exc, seed)
    out: dict = {"plant": plant, "exc": exc, "solver": solver, "seed": seed}
    for wd in DECAYS:
        m = N3ARX(solver=solver, weight_decay=wd, random_state=fit_seed(seed))
        m.fit(split.train, split.train_mask)
        out[wd] = score(split, m.simulate(split.test).y, m.n_warmup_)
        if wd == DECAYS[0]:
            out["structure"] = (m.na_, m.nb_, m.width_)
            out["start_loss"] = m.history_["start_loss"]
            arx = ARX(na=m.na_, nb=m.nb_).fit(split.train, split.train_mask)
            out["arx"] = score(split, arx.simulate(split.test).y, m.n_warmup_)
    return out


def family(exc: str) -> str:
    return {"step": "paper step", "prbs": "PRBS"}.get(exc, exc)


def ratios(sub: list[dict], wd: float) -> np.ndarray:
    """RMSE at ``wd`` / RMSE at the default, per run (a diverged fit scores inf: its
    ratio is capped so that the geometric mean stays finite)."""
    return np.array([min(r[wd] / r[DECAYS[0]], 1e6) for r in sub])


def geo_mean_ratio(sub: list[dict], wd: float) -> float:
    return float(np.exp(np.mean(np.log(ratios(sub, wd)))))


def summary(res: list[dict]) -> list[str]:
    """Per solver x excitation family: ratios to the default at each weaker decay."""
    head = "| solver | excitation | runs |" + "".join(
        f" weight_decay={wd:g}: geo. mean ratio / worst / >= default |"
        for wd in DECAYS[1:]
    )
    rows = [head, "|---|---|---|" + "---|" * (len(DECAYS) - 1)]
    for solver in SOLVERS:
        for exc in ("step", "prbs", STEP_INSIDE):
            sub = [r for r in res if r["solver"] == solver and r["exc"] == exc]
            if not sub:
                continue
            row = f"| {solver} | {family(exc)} | {len(sub)} |"
            for wd in DECAYS[1:]:
                rat = ratios(sub, wd)
                wins = sum(r[wd] <= r[DECAYS[0]] for r in sub)
                gm = geo_mean_ratio(sub, wd)
                row += f" {gm:.3f} / {rat.max():.3g} / {wins} of {len(sub)} |"
            rows.append(row)
    return rows


def notes(res: list[dict]) -> list[str]:
    adam = [r for r in res if r["solver"] == SOLVERS[0]]
    out = [
        "- The linear start's one-step MSE (`history_['start_loss']` of the default "
        "Adam fit: standardised target, 1 = its variance), median [min, max] per "
        "family: "
        + "; ".join(
            f"{family(e)} {np.median(v):.2g} [{min(v):.2g}, {max(v):.2g}]"
            for e in ("step", "prbs", STEP_INSIDE)
            if (v := [r["start_loss"] for r in adam if r["exc"] == e])
        )
        + ". The default decay's penalty at the start, 0.5 x 1e-3 x |W1|^2 with "
        "PyTorch's initialisation, is of order 1e-3 (|W1|^2 is about width / 3): "
        "larger than the data term wherever that MSE is smaller."
    ]
    for solver in SOLVERS:
        fams = sorted({r["exc"] for r in res})
        for wd in DECAYS[1:]:
            gms = {
                e: geo_mean_ratio(
                    [r for r in res if r["solver"] == solver and r["exc"] == e], wd
                )
                for e in fams
            }
            worse = [family(e) for e, g in gms.items() if g > 1]
            out.append(
                f"- {solver}, weight_decay={wd:g}: "
                + (
                    "more accurate than the default in geometric mean on every "
                    "excitation family."
                    if not worse
                    else "less accurate than the default in geometric mean on "
                    + ", ".join(worse)
                    + "."
                )
            )
    for solver in SOLVERS:
        sub = [r for r in res if r["solver"] == solver]
        for wd in DECAYS[1:]:
            rat = ratios(sub, wd)
            gm = geo_mean_ratio(sub, wd)
            better = sum(r[wd] < r[DECAYS[0]] for r in sub)
            worse10 = sum(rat > 1.1)
            out.append(
                f"- {solver}, weight_decay={wd:g}: geometric-mean RMSE ratio to the "
                f"default {gm:.3f} over all {len(sub)} runs; more accurate in {better}, "
                f"more than 10 % worse in {worse10}; worst ratio {rat.max():.3g}."
            )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    jobs = [(p, e, s, seed) for seed in args.seeds for p, e in cells() for s in SOLVERS]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        res = []
        for r in pool.map(job, jobs):
            res.append(r)
            print(
                f"{r['plant']}/{r['exc']}/{r['solver']}/{r['seed']}: "
                + ", ".join(f"{wd:g} {r[wd]:.4g}" for wd in DECAYS),
                flush=True,
            )
    total = time.perf_counter() - t0
    table = [
        "| plant | exc. | seed | (na, nb, w) | linear start's one-step MSE | ARX RMSE | "
        + " | ".join(f"{s} wd={wd:g}" for s in SOLVERS for wd in DECAYS)
        + " |",
        "|---|---|---|---|---|---|" + "---|" * (len(SOLVERS) * len(DECAYS)),
    ]
    by = {(r["plant"], r["exc"], r["seed"], r["solver"]): r for r in res}
    for seed in args.seeds:
        for p, e in cells():
            rs = [by[(p, e, seed, s)] for s in SOLVERS]
            table.append(
                f"| {p} | {e} | {seed} | {rs[0]['structure']} | "
                f"{rs[0]['start_loss']:.2g} | {rs[0]['arx']:.4g} | "
                + " | ".join(f"{r[wd]:.4g}" for r in rs for wd in DECAYS)
                + " |"
            )
    body = "\n".join(
        [
            f"Seeds {', '.join(map(str, args.seeds))}; holdout protocol; our N3ARX with "
            "its defaults except `solver` and `weight_decay` (each solver's own structure "
            "choice per decay; the structure column is the default's, Adam's in the "
            "table). Free-run test RMSE in the output unit; ratios are against the "
            f"default decay {DECAYS[0]:g} of the same solver, cell and seed (below 1: "
            f"the weaker decay is more accurate). {len(jobs)} jobs on {args.workers} "
            f"worker processes, {total:.0f} s. A diagnostic, not a tuning: these are "
            "test-record RMSEs, so a default chosen from them would be tuned on the "
            "benchmark itself; the default stays unless a weaker decay is more accurate "
            "on every excitation family (the notes say whether one is).",
            "",
            *summary(res),
            "",
            *notes(res),
            "",
            *table,
        ]
    )
    print(body)
    write_section(
        "n3arx_decay",
        "N3ARX weight decay over seeds: the default against weaker decays",
        body,
        "python -m bench.n3arx_decay",
    )


if __name__ == "__main__":
    main()
