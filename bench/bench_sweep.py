"""Wall time of the paper's grid (``experiment=paper``, one seed) through ``nlsysid-run``:
sequential (basic launcher) and with the joblib launcher on 2 workers, each into a fresh
SQLite MLflow store. Goal: under 5 minutes, at least 1.7x faster with 2 workers.

The two modes alternate, ``--repeats`` times each (default 3), and the speed-up is the
ratio of the medians: on this 2-core virtual machine the same sweep's wall time varies
by 10-20 % from run to run, more than the effects measured.

    python -m bench.bench_sweep            # full horizons (the benchmark)
    python -m bench.bench_sweep --quick    # quick mode (a smoke test)
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

from bench.harness import load, write_section

RUN = Path(sys.executable).with_name("nlsysid-run")
JOBLIB = ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"]
MODES = {"sequential": [], "joblib(2)": JOBLIB}


def command(logs: Path, extra: list[str], quick: bool) -> list[str]:
    """``nlsysid-run`` for the paper grid at seed 0 into the store under ``logs``."""
    cmd = [str(RUN), "-m", "experiment=paper", "seed=0", f"quick={quick}"]
    return [*cmd, f"paths.log_dir={logs}", *extra]


def sweep(logs: Path, extra: list[str], quick: bool) -> tuple[float, Counter, list]:
    cmd = command(logs, extra, quick)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=logs.parent, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")
    from mlflow.tracking import MlflowClient

    client = MlflowClient(f"sqlite:///{logs / 'mlflow.db'}")
    exp = client.get_experiment_by_name("paper_quick" if quick else "paper")
    runs = client.search_runs([exp.experiment_id], max_results=1000)
    slow = sorted(runs, key=lambda r: r.info.start_time - r.info.end_time)[:5]
    top = [
        f"{r.info.run_name} {(r.info.end_time - r.info.start_time) / 1000:.0f} s"
        for r in slow
    ]
    return wall, Counter(r.data.tags.get("status", r.info.status) for r in runs), top


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="quick mode (short horizons)")
    ap.add_argument("--repeats", type=int, default=3, help="runs per mode [3]")
    args = ap.parse_args()
    rows, walls, slowest = [], {m: [] for m in MODES}, {}
    load0 = load()
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeats):
            for mode, extra in MODES.items():
                name = mode.replace("(", "").replace(")", "")
                logs = Path(tmp) / f"{name}-{rep}" / "logs"
                logs.mkdir(parents=True)
                wall, counts, slowest[mode] = sweep(logs, extra, args.quick)
                walls[mode].append(wall)
                status = ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
                rows.append(
                    f"| {rep + 1} | {mode} | {wall:.1f} | {wall / 60:.2f} | "
                    f"{sum(counts.values())} | {status} | {load():.1f} |"
                )
                print(rows[-1], flush=True)
    med = {m: statistics.median(w) for m, w in walls.items()}
    speedup = med["sequential"] / med["joblib(2)"]
    pairs = [
        s / p for s, p in zip(walls["sequential"], walls["joblib(2)"], strict=True)
    ]
    load1 = load()
    body = "\n".join(
        [
            f"The paper's grid (5 plants x step/PRBS x kSINDYc, N3ARX, NL2SQ, SINDYc = 40 jobs, "
            f"seed 0{', quick mode' if args.quick else ''}) through `nlsysid-run -m`, each run "
            "into a fresh SQLite MLflow store (start-up, validation and logging included). "
            f"The modes alternate, {args.repeats} runs each.",
            "",
            "| run | launcher | wall [s] | wall [min] | runs | status | load after |",
            "|---|---|---|---|---|---|---|",
            *rows,
            "",
            "| launcher | median wall [s] | min | max |",
            "|---|---|---|---|",
            *(
                f"| {m} | {med[m]:.1f} | {min(w):.1f} | {max(w):.1f} |"
                for m, w in walls.items()
            ),
            "",
            f"Speed-up with 2 workers (ratio of the medians): **{speedup:.3f}x** "
            f"(goal >= 1.7x; {'met' if speedup >= 1.7 else 'missed'}); per pair of runs "
            f"{', '.join(f'{r:.2f}' for r in pairs)}. Sequential median "
            f"{'under' if med['sequential'] < 300 else 'over'} the 5-minute goal.",
            f"Slowest jobs (last sequential run): {'; '.join(slowest['sequential'])}.",
            f"1-minute load average {load0:.1f} at the start, {load1:.1f} at the end "
            "(2 cores; a sweep itself keeps it near 1 (sequential) or 2 (joblib)).",
        ]
    )
    name = "sweep_quick" if args.quick else "sweep"
    write_section(
        name,
        f"Paper sweep wall time{' (quick mode)' if args.quick else ''}",
        body,
        "python -m bench.bench_sweep" + (" --quick" if args.quick else ""),
    )
    print(body)


if __name__ == "__main__":
    main()
