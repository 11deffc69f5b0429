"""N3ARX trained by Adam (the default) against Levenberg-Marquardt (``solver="lm"``) on the
holdout grid, over seeds (writes bench/RESULTS.md, section "n3arx_solvers").

One real sweep through the project's command line, in a temporary directory with its own
SQLite store::

    nlsysid-run -m experiment=holdout method=n3arx method.solver=adam,lm seed=0,1,2 \\
        hydra/launcher=joblib hydra.launcher.n_jobs=2

Every job is the default N3ARX fit (validation grid over lags and widths, early stopping;
Adam refits the chosen recipe on all training samples, LM does not: ``refit=None``) on the
holdout protocol (train on one realisation, test on a fresh one). Read from the store:
free-run test RMSE and the job's fit seconds (``time/fit_s``; two jobs run at once on the
two cores, so both solvers' times carry the same load). Per cell: the mean and standard
deviation over seeds, and the geometric mean over seeds of LM / Adam (RMSE) and of
Adam / LM (fit time).

Run: ``.venv/bin/python bench/n3arx_solvers.py`` (about four minutes on two cores);
``--seeds 0`` for a smaller run; ``--quick`` runs the quick grid and only prints.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _results import write_section


def run_sweep(workdir: Path, seeds: list[int], jobs: int, quick: bool) -> float:
    """The sweep through the console script; returns its wall seconds."""
    exe = Path(sys.executable).with_name("nlsysid-run")
    cmd = [
        str(exe),
        "-m",
        "experiment=holdout",
        "method=n3arx",
        "method.solver=adam,lm",
        f"seed={','.join(map(str, seeds))}",
        "hydra/launcher=joblib",
        f"hydra.launcher.n_jobs={jobs}",
    ]
    if quick:
        cmd.append("quick=true")
    t0 = time.perf_counter()
    done = subprocess.run(cmd, cwd=workdir, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        sys.stderr.write(done.stderr[-4000:])
        raise SystemExit(f"the sweep failed with status {done.returncode}")
    return wall


def read_runs(workdir: Path, quick: bool) -> list[dict]:
    """Every run of the sweep, solver included (``nlsysid.replicate.load_runs`` keys a
    job by plant, excitation, method, protocol and seed, so it would keep one of the
    two solvers' runs)."""
    import mlflow

    client = mlflow.MlflowClient(tracking_uri=f"sqlite:///{workdir}/logs/mlflow.db")
    name = "holdout_quick" if quick else "holdout"
    exp = client.get_experiment_by_name(name)
    if exp is None:
        raise SystemExit(f"no experiment {name!r} in the sweep's store")
    rows = []
    for r in client.search_runs([exp.experiment_id], max_results=10_000):
        rows.append(
            {
                "plant": r.data.tags["plant"],
                "excitation": r.data.tags["excitation"],
                "seed": int(r.data.tags["seed"]),
                "solver": r.data.params["method.solver"],
                "status": r.data.tags.get("status"),
                "rmse": r.data.metrics.get("test/rmse", np.nan),
                "fit_s": r.data.metrics.get("time/fit_s", np.nan),
            }
        )
    return rows


def gmean(v: list[float]) -> float:
    a = np.asarray(v, dtype=float)
    return float(np.exp(np.mean(np.log(a)))) if a.size and np.all(a > 0) else np.nan


def summarise(
    rows: list[dict], seeds: list[int]
) -> tuple[list[str], list[str], tuple[float, float]]:
    cells = sorted({(r["plant"], r["excitation"]) for r in rows})
    table, all_r, all_t, better, n_pairs = [], [], [], 0, 0
    tot = {"adam": 0.0, "lm": 0.0}
    for plant, exc in cells:
        by = {
            s: {
                r["solver"]: r
                for r in rows
                if (r["plant"], r["excitation"]) == (plant, exc) and r["seed"] == s
            }
            for s in seeds
        }
        pairs = [b for b in by.values() if {"adam", "lm"} <= set(b)]
        rr = [b["lm"]["rmse"] / b["adam"]["rmse"] for b in pairs]
        tt = [b["adam"]["fit_s"] / b["lm"]["fit_s"] for b in pairs]
        all_r += rr
        all_t += tt
        better += sum(x < 1 for x in rr)
        n_pairs += len(rr)
        stats = {}
        for sv in ("adam", "lm"):
            e = np.array([b[sv]["rmse"] for b in pairs])
            f = np.array([b[sv]["fit_s"] for b in pairs])
            tot[sv] += float(f.sum())
            sd = f" ± {e.std(ddof=1):.3g}" if e.size > 1 else ""
            stats[sv] = (f"{e.mean():.4g}{sd}", f"{f.mean():.2f}")
        table.append(
            f"| {plant} | {exc} | {stats['adam'][0]} | {stats['lm'][0]} | "
            f"{gmean(rr):.2f} | {stats['adam'][1]} | {stats['lm'][1]} | {gmean(tt):.1f} |"
        )
    summary = [
        f"- LM / Adam test RMSE over all {n_pairs} (cell, seed) pairs: geometric mean "
        f"{gmean(all_r):.2f}, median {np.median(all_r):.2f}, min {min(all_r):.2f}, "
        f"max {max(all_r):.2f}; LM lower in {better} of {n_pairs}.",
        f"- Adam / LM fit time: geometric mean {gmean(all_t):.1f}x, min "
        f"{min(all_t):.1f}x, max {max(all_t):.1f}x; fit seconds summed over the jobs: "
        f"Adam {tot['adam']:.0f} s, LM {tot['lm']:.0f} s.",
    ]
    return table, summary, (gmean(all_r), gmean(all_t))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="quick grid; prints only")
    args = ap.parse_args()
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="n3arx_solvers_") as tmp:
        wall = run_sweep(Path(tmp), args.seeds, args.jobs, args.quick)
        rows = read_runs(Path(tmp), args.quick)
    bad = [r for r in rows if r["status"] != "ok"]
    table, summary, (r_all, t_all) = summarise(
        [r for r in rows if r["status"] == "ok"], args.seeds
    )
    head = [
        "| plant | exc. | Adam RMSE (mean ± sd) | LM RMSE (mean ± sd) | LM / Adam RMSE "
        "(geo. mean) | Adam fit s | LM fit s | Adam / LM fit time (geo. mean) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    notes = [
        f"- Jobs not ok: {len(bad)}"
        + (
            " ("
            + ", ".join(
                f"{r['plant']}/{r['excitation']}/{r['solver']}/s{r['seed']}: {r['status']}"
                for r in bad
            )
            + ")"
            if bad
            else ""
        )
        + "."
    ]
    out = [*head, *table, "", *summary, *notes]
    print("\n".join(out))
    if args.quick:
        return
    body = "\n".join(
        [
            f"Holdout grid (5 plants x step, PRBS), seeds {', '.join(map(str, args.seeds))}, "
            f"{len(rows)} jobs through `nlsysid-run` with the joblib launcher "
            f"({args.jobs} workers; the sweep took {wall:.0f} s; 1-minute load "
            f"{load0:.2f} before it). Default N3ARX hyperparameters except `solver`; "
            "Adam refits the chosen recipe, LM does not (`refit=None`). RMSE: free-run "
            "test RMSE in the output unit; fit s: the job's `time/fit_s` (validation grid "
            "included), two jobs at a time on the two cores.",
            "",
            *head,
            *table,
            "",
            *summary,
            *notes,
            "",
            f"On this grid LM fits {t_all:.1f}x faster (geometric mean) at "
            f"{r_all:.2f}x Adam's test RMSE (geometric mean; below 1: LM more accurate). "
            "The replication's configuration (`conf/method/n3arx.yaml`) uses "
            "`solver: adam`.",
        ]
    )
    write_section(
        "n3arx_solvers",
        "N3ARX: Adam vs Levenberg-Marquardt training on the holdout grid",
        body,
        "python bench/n3arx_solvers.py",
    )


if __name__ == "__main__":
    main()
