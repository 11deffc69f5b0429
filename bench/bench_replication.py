"""Wall time of the whole replication pipeline (``dvc repro``) from a fresh checkout.

Copies the working tree (tracked and untracked-but-not-ignored files, as a fresh clone
of it would have them) into a temporary git repository, runs the four DVC stages one by
one (sweep -> tables -> figures -> report) with the copy's own code first on the path, and
checks that Tables 4-6, Figs. 2-13, REPORT.md and the metrics exist. Writes the section
``replication`` of bench/RESULTS.md.

Usage::

    python -m bench.bench_replication               # 3 seeds, as params.yaml says
    python -m bench.bench_replication --quick       # quick mode, one seed (smoke test)
    python -m bench.bench_replication --in-place    # run dvc repro in the repository itself
                                                    # (writes dvc.lock and replication/)
    python -m bench.bench_replication --export --keep   # fresh copy (isolated from edits
                                                    # made meanwhile), outputs copied back
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from bench.harness import write_section

REPO = Path(__file__).resolve().parents[1]
STAGES = ("sweep", "tables", "figures", "report")


def snapshot(dst: Path) -> str:
    """A fresh clone of the repository with the working tree's uncommitted files laid
    over it (tracked and untracked-but-not-ignored), so the runs' code version reads
    ``<HEAD>+dirty`` when there are uncommitted changes. Returns the HEAD sha."""
    subprocess.run(
        ["git", "clone", "-q", "--no-hardlinks", str(REPO), str(dst)], check=True
    )
    files = (
        subprocess.run(
            ["git", "ls-files", "-co", "--exclude-standard", "-z"],
            cwd=REPO,
            capture_output=True,
            check=True,
        )
        .stdout.decode()
        .split("\0")
    )
    for f in filter(None, files):
        src = REPO / f
        if src.is_file():
            (dst / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / f)
        elif not src.exists():
            (dst / f).unlink(missing_ok=True)  # deleted in the working tree
    (dst / "dvc.lock").unlink(missing_ok=True)  # a fresh run: every stage runs
    return subprocess.run(
        ["git", "rev-parse", "HEAD"],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="quick mode, one seed")
    ap.add_argument(
        "--in-place", action="store_true", help="run in the repository itself"
    )
    ap.add_argument("--keep", action="store_true", help="keep the temporary checkout")
    ap.add_argument(
        "--experiments", default=None, help="comma-separated subset of the experiments"
    )
    ap.add_argument(
        "--export",
        action="store_true",
        help="copy the generated replication/ outputs and dvc.lock back into the repository",
    )
    return ap.parse_args()


def params_for(root: Path, args: argparse.Namespace) -> dict:
    """``params.yaml`` of the checkout, with ``--quick`` / ``--experiments`` applied
    (and written back, for dvc to read)."""
    params_path = root / "params.yaml"
    params = yaml.safe_load(params_path.read_text())
    if args.quick:
        params["replication"].update(quick=True, seeds=[0], ablation_seeds=[0])
    if args.experiments:
        params["replication"]["experiments"] = args.experiments.split(",")
    if args.quick or args.experiments:
        params_path.write_text(yaml.safe_dump(params, sort_keys=False))
    return params


def run_stages(root: Path, env: dict[str, str], dvc: str) -> tuple[dict, float]:
    """``dvc repro`` stage by stage; wall seconds per stage and in all."""
    times = {}
    t_all = time.perf_counter()
    for stage in STAGES:
        t0 = time.perf_counter()
        subprocess.run(
            [dvc, "repro", "--single-item", stage], cwd=root, env=env, check=True
        )
        times[stage] = time.perf_counter() - t0
    return times, time.perf_counter() - t_all


def missing_outputs(root: Path) -> list[str]:
    """The expected outputs (Tables 4-6, Figs. 2-13, REPORT.md, metrics) not written."""
    rep = root / "replication"
    expect = [rep / "REPORT.md", rep / "metrics.json"]
    expect += [
        rep / "tables" / f"table{n}.{e}"
        for n in (4, 5, 6)
        for e in ("md", "csv", "tex")
    ]
    expect += [
        next(
            iter((rep / "figures").glob(f"fig{n:02d}_*.png")),
            rep / f"fig{n:02d}-missing",
        )
        for n in range(2, 12)
    ]
    expect += [
        next(iter((rep / "figures").glob(f"fig{n}_*_{e}.png")), rep / f"fig{n}-missing")
        for n, e in ((12, "step"), (13, "prbs"))
    ]
    return [
        str(p.relative_to(root))
        for p in expect
        if not p.is_file() or p.stat().st_size == 0
    ]


def report(
    root: Path,
    head: str | None,
    params: dict,
    times: dict,
    total: float,
    metrics: str,
    missing: list[str],
) -> list[str]:
    """The section's body (``head``: the cloned sha, None when run in place)."""
    store = root / params["replication"]["store"]
    sweep = (
        json.loads((store / "sweep_timing.json").read_text())
        if (store / "sweep_timing.json").is_file()
        else {}
    )
    timing = root / "replication" / "tables" / "timing.md"
    p = params["replication"]
    where = (
        "the repository itself"
        if head is None
        else f"a fresh clone of {head[:12]} with the uncommitted working tree laid "
        "over it"
    )
    return [
        f"Pipeline `dvc repro` from {where}; "
        f"quick={p['quick']}, seeds {p['seeds']} (paper, holdout), ablation seeds "
        f"{p['ablation_seeds']}, {p['n_jobs']} joblib workers, experiments "
        f"{p['experiments']}.",
        "",
        f"**Total wall time: {total:.0f} s ({total / 60:.1f} min)** (goal: under 10 "
        "min with 3 seeds)",
        "",
        "| stage | wall s |",
        "|---|---|",
        *[f"| {s} | {t:.1f} |" for s, t in times.items()],
        "",
        "Sweep, per experiment: "
        + ", ".join(
            f"{e} {v['wall_s']:.0f} s (seeds {v['seeds']})" for e, v in sweep.items()
        ),
        "",
        "Job times per method (from the tracked runs):",
        "",
        timing.read_text() if timing.is_file() else "_no timing table_",
        "",
        "Outputs checked: Tables 4-6 (md, csv, tex), Figs. 2-13 (png), REPORT.md, "
        "metrics.json: "
        + ("all present" if not missing else "MISSING " + ", ".join(missing)),
        "",
        "`dvc metrics show`:",
        "",
        "```",
        metrics.strip(),
        "```",
    ]


def main() -> int:
    args = parse_args()
    venv_bin = Path(sys.executable).parent
    tmp = None if args.in_place else Path(tempfile.mkdtemp(prefix="nlsysid-repro-"))
    root = REPO if tmp is None else tmp
    head = None
    if tmp is not None:
        tmp.rmdir()  # git clone wants to create it
        head = snapshot(tmp)
    params = params_for(root, args)
    env = {**os.environ, "PATH": f"{venv_bin}{os.pathsep}{os.environ.get('PATH', '')}"}
    env["PYTHONPATH"] = str(root / "src")  # the copy's code, not the editable install's
    dvc = str(venv_bin / "dvc")
    times, total = run_stages(root, env, dvc)
    metrics = subprocess.run(
        [dvc, "metrics", "show"], cwd=root, env=env, capture_output=True, text=True
    ).stdout
    missing = missing_outputs(root)
    body = report(root, head, params, times, total, metrics, missing)
    cmd = (
        "python -m bench.bench_replication"
        + (" --quick" if args.quick else "")
        + (" --in-place" if args.in_place else "")
        + (f" --experiments {args.experiments}" if args.experiments else "")
    )
    write_section(
        "replication", "Replication pipeline (dvc repro)", "\n".join(body), cmd
    )
    print("\n".join(body))
    if tmp is not None and args.export and not missing:
        for rel in ("replication/tables", "replication/figures"):
            shutil.rmtree(REPO / rel, ignore_errors=True)
            shutil.copytree(tmp / rel, REPO / rel)
        for rel in ("replication/REPORT.md", "replication/metrics.json", "dvc.lock"):
            shutil.copy2(tmp / rel, REPO / rel)
        store = root / params["replication"]["store"]
        print(f"outputs and dvc.lock copied into {REPO}; the store stays in {store}")
    if tmp is not None and not args.keep:
        shutil.rmtree(tmp, ignore_errors=True)
    return 1 if missing else 0


if __name__ == "__main__":
    sys.exit(main())
