"""DVC stage ``sweep``: run the engine's experiments into the pipeline's MLflow store.

Thin wrapper: it fits nothing itself. It reads ``params.yaml`` (``replication:``), and
for each experiment calls ``nlsysid-run -m experiment=<name> seed=<seeds>`` (the paper,
holdout, realistic and MIMO grids at ``seeds``, the data-size, noise and regime ablations at ``ablation_seeds``) with
the store in ``<store>/mlflow.db`` and Hydra's joblib launcher on ``n_jobs`` workers. A job
already finished in the store is skipped by the engine, so a killed sweep resumes. The
wall time of each experiment goes to ``<store>/sweep_timing.json``.

Usage: ``python replication/sweep.py [--params params.yaml]``
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
#: experiments run at the main seeds (the MIMO and mismatch grids too: their cells are
#: compared with the holdout grid seed by seed); the others (ablations) at
#: ``ablation_seeds``
MAIN = (
    "paper",
    "holdout",
    "realistic",
    "mimo",
    "mismatch_param",
    "mismatch_mechanism",
)


def command(exp: str, seeds: list[int], cfg: dict, store: Path) -> list[str]:
    """The ``nlsysid-run`` command line of one experiment."""
    exe = Path(sys.executable).with_name("nlsysid-run")
    cmd = [
        str(exe) if exe.exists() else (shutil.which("nlsysid-run") or "nlsysid-run"),
        "-m",
    ]
    cmd += [
        f"experiment={exp}",
        "seed=" + ",".join(str(int(s)) for s in seeds),
        f"quick={str(bool(cfg.get('quick', False))).lower()}",
        f"paths.log_dir={store}",
        f"artifacts.figure={str(bool(cfg.get('run_figures', True))).lower()}",
    ]
    n_jobs = int(cfg.get("n_jobs", 1))
    if n_jobs > 1:
        cmd += ["hydra/launcher=joblib", f"hydra.launcher.n_jobs={n_jobs}"]
    return cmd


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--params", type=Path, default=REPO / "params.yaml")
    args = ap.parse_args(argv)
    cfg = yaml.safe_load(args.params.read_text())["replication"]
    store = Path(cfg.get("store", "results/replication"))
    store = store if store.is_absolute() else REPO / store
    store.mkdir(parents=True, exist_ok=True)
    timing = {}
    for exp in cfg["experiments"]:
        seeds = (
            cfg["seeds"] if exp in MAIN else cfg.get("ablation_seeds", cfg["seeds"][:1])
        )
        cmd = command(exp, list(seeds), cfg, store)
        print("+", " ".join(cmd), flush=True)
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, cwd=REPO)
        timing[exp] = {
            "seeds": list(seeds),
            "wall_s": round(time.perf_counter() - t0, 1),
        }
        print(f"{exp}: {timing[exp]['wall_s']} s", flush=True)
    (store / "sweep_timing.json").write_text(json.dumps(timing, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
