"""N3ARX trained by Adam (the default) against Levenberg-Marquardt (``solver="lm"``), each
with and without the LM output-error fine-tuning (``finetune_solver="lm"``), on the
holdout grid over seeds (writes bench/RESULTS.md, section "n3arx_solvers").

One real sweep through the project's command line, in a temporary directory with its own
SQLite store::

    nlsysid-run -m experiment=holdout method=n3arx method.solver=adam,lm \\
        method.finetune_solver=lm method.finetune_steps=0,50 seed=0,1,2 \\
        hydra/launcher=joblib hydra.launcher.n_jobs=2

Every job is the default N3ARX fit (validation grid over lags and widths, early stopping;
Adam refits the chosen recipe on all training samples, LM does not: ``refit=None``) on the
holdout protocol (train on one realisation, test on a fresh one); with
``finetune_steps=50`` the chosen network then runs at most 50 LM steps on the free-run
error of the training record, early-stopped on the validation free run (the refit replays
the chosen step count). Read from the store: free-run test RMSE and the job's fit seconds
(``time/fit_s``; two jobs run at once on the two cores, so every configuration's times
carry the same load). Per cell: the mean and standard deviation over seeds; overall, the
geometric mean over (cell, seed) pairs of RMSE and fit-time ratios.

Run: ``python -m bench.n3arx_solvers`` (about ten minutes on two cores);
``--seeds 0`` for a smaller run; ``--quick`` runs the quick grid and only prints.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.harness import load, write_section

#: the fine-tuning budget of the "+ft" configurations (LM steps on the free-run error)
FINETUNE_STEPS = 50
#: configuration label -> (solver, fine-tuning steps)
CONFIGS = {
    "adam": ("adam", 0),
    "adam+ft": ("adam", FINETUNE_STEPS),
    "lm": ("lm", 0),
    "lm+ft": ("lm", FINETUNE_STEPS),
}
#: ratios reported: (numerator, denominator)
RATIOS = (("lm", "adam"), ("adam+ft", "adam"), ("lm+ft", "lm"), ("lm+ft", "adam"))


def run_sweep(workdir: Path, seeds: list[int], jobs: int, quick: bool) -> float:
    """The sweep through the console script; returns its wall seconds."""
    exe = Path(sys.executable).with_name("nlsysid-run")
    cmd = [
        str(exe),
        "-m",
        "experiment=holdout",
        "method=n3arx",
        "method.solver=adam,lm",
        "method.finetune_solver=lm",
        f"method.finetune_steps=0,{FINETUNE_STEPS}",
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
    """Every run of the sweep, configuration included (``nlsysid.replication.runs.load_runs``
    keys a job by plant, excitation, method, protocol and seed, so it would keep one of
    the configurations' runs)."""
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
                "config": _label(
                    r.data.params["method.solver"],
                    int(r.data.params["method.finetune_steps"]),
                ),
                "status": r.data.tags.get("status"),
                "rmse": r.data.metrics.get("test/rmse", np.nan),
                "fit_s": r.data.metrics.get("time/fit_s", np.nan),
            }
        )
    return rows


def gmean(v: list[float]) -> float:
    a = np.asarray(v, dtype=float)
    return float(np.exp(np.mean(np.log(a)))) if a.size and np.all(a > 0) else np.nan


def _label(solver: str, steps: int) -> str:
    for label, cfg in CONFIGS.items():
        if cfg == (solver, steps):
            return label
    raise SystemExit(f"run of an unexpected configuration: {solver}, {steps} steps")


def summarise(rows: list[dict], seeds: list[int]) -> tuple[list[str], list[str]]:
    """Per-cell table and the overall ratio lines."""
    cells = sorted({(r["plant"], r["excitation"]) for r in rows})
    table = []
    ratios: dict[tuple[str, str], dict[str, list[float]]] = {
        q: {"rmse": [], "time": []} for q in RATIOS
    }
    tot = dict.fromkeys(CONFIGS, 0.0)
    for plant, exc in cells:
        by = {
            s: {
                r["config"]: r
                for r in rows
                if (r["plant"], r["excitation"]) == (plant, exc) and r["seed"] == s
            }
            for s in seeds
        }
        full = [b for b in by.values() if set(CONFIGS) <= set(b)]
        cols = []
        for c in CONFIGS:
            e = np.array([b[c]["rmse"] for b in full])
            f = np.array([b[c]["fit_s"] for b in full])
            tot[c] += float(f.sum())
            sd = f" ± {e.std(ddof=1):.3g}" if e.size > 1 else ""
            cols.append(f"{e.mean():.4g}{sd} ({f.mean():.2f} s)")
        for num, den in RATIOS:
            ratios[(num, den)]["rmse"] += [
                b[num]["rmse"] / b[den]["rmse"] for b in full
            ]
            ratios[(num, den)]["time"] += [
                b[den]["fit_s"] / b[num]["fit_s"] for b in full
            ]
        cell_r = [b["lm+ft"]["rmse"] / b["lm"]["rmse"] for b in full]
        table.append(
            f"| {plant} | {exc} | " + " | ".join(cols) + f" | {gmean(cell_r):.2f} |"
        )
    lines = []
    for (num, den), v in ratios.items():
        rr, tt = v["rmse"], v["time"]
        if not rr:
            continue
        lines.append(
            f"- {num} / {den} test RMSE over {len(rr)} (cell, seed) pairs: geometric "
            f"mean {gmean(rr):.2f}, median {np.median(rr):.2f}, range "
            f"{min(rr):.2f}-{max(rr):.2f}; {num} lower in {sum(x < 1 for x in rr)}, "
            f"higher in {sum(x > 1 for x in rr)}; {den} / {num} fit time: geometric "
            f"mean {gmean(tt):.2f}x."
        )
    lines.append(
        "- Fit seconds summed over the jobs: "
        + ", ".join(f"{c} {t:.0f} s" for c, t in tot.items())
        + "."
    )
    return table, lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="quick grid; prints only")
    args = ap.parse_args()
    load0 = load()
    with tempfile.TemporaryDirectory(prefix="n3arx_solvers_") as tmp:
        wall = run_sweep(Path(tmp), args.seeds, args.jobs, args.quick)
        rows = read_runs(Path(tmp), args.quick)
    bad = [r for r in rows if r["status"] != "ok"]
    table, summary = summarise([r for r in rows if r["status"] == "ok"], args.seeds)
    head = [
        "| plant | exc. | "
        + " | ".join(f"{c} RMSE (mean ± sd; fit s)" for c in CONFIGS)
        + " | lm+ft / lm RMSE (geo. mean) |",
        "|" + "---|" * (3 + len(CONFIGS)),
    ]
    notes = [
        f"- Jobs not ok: {len(bad)}"
        + (
            " ("
            + ", ".join(
                f"{r['plant']}/{r['excitation']}/{r['config']}/s{r['seed']}: {r['status']}"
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
            f"{load0:.2f} before it). Default N3ARX hyperparameters except `solver` "
            f"and, for '+ft', `finetune_solver=lm finetune_steps={FINETUNE_STEPS}` (LM "
            "on the free-run error of the training record after the one-step training, "
            "early-stopped on the validation free run). Adam refits the chosen recipe, LM "
            "does not (`refit=None`). RMSE: free-run test RMSE in the output unit; fit s: "
            "the job's `time/fit_s` (validation grid included), two jobs at a time on the "
            "two cores.",
            "",
            *head,
            *table,
            "",
            *summary,
            *notes,
            "",
            "The replication's configuration (`conf/method/n3arx.yaml`) uses "
            "`solver: adam` and `finetune_steps: 0`.",
        ]
    )
    write_section(
        "n3arx_solvers",
        "N3ARX: Adam vs Levenberg-Marquardt training, with and without output-error "
        "fine-tuning, on the holdout grid",
        body,
        "python -m bench.n3arx_solvers",
    )


if __name__ == "__main__":
    main()
