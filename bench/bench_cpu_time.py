"""Wall time against CPU time of a fit, without and with a competing load.

The timing claims of the report (Remarks 1 and 3) are decided on the fit's CPU time
(``time/fit_cpu_s``: process CPU, all threads) because wall time counts what else the
machine runs. This measures how much each clock moves: the same fit (the data and
``random_state`` of an ``nlsysid-run`` job, :func:`bench.harness.job_data`) is timed
``--reps`` times as the machine is, then again while ``--load`` busy-looping processes at the
bench's own priority compete for the cores (as a sweep's second worker or another
user's job would). Reported per method: median wall and CPU seconds in both settings
and their ratio with / without the added load.

Run: ``python -m bench.bench_cpu_time [--reps 3] [--load 2] [--no-write]``.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import statistics
import time

import nlsysid
from bench.harness import Session, clock, fit_seed, job_data, md_table, write_section
from nlsysid.signals import PRBS

COMMAND = "python -m bench.bench_cpu_time"
METHODS = ("ksindyc", "nl2sq", "n3arx")


def _spin(stop: float) -> None:
    """Burn one core until the wall clock passes ``stop``."""
    x = 0
    while time.time() < stop:
        x += 1


def _times(method: str, plant: str, reps: int) -> tuple[list[float], list[float]]:
    """Wall and CPU seconds of ``reps`` fits of ``method`` on a cell (PRBS, paper
    protocol, seed 0)."""
    p = nlsysid.plants.get(plant)
    split = job_data(p, PRBS(), "paper", 0).split
    wall, cpu = [], []
    for _ in range(reps):
        est = nlsysid.methods.get(method, plant=p)
        if "random_state" in est.get_params():
            est.set_params(random_state=fit_seed(0))
        _, w, c = clock(est.fit, split.train, split.train_mask)
        wall.append(w)
        cpu.append(c)
    return wall, cpu


def measure(plant: str, reps: int, n_load: int) -> list[dict[str, float | str]]:
    """Per method: median wall/CPU seconds alone and under ``n_load`` spinners."""
    rows = []
    for m in METHODS:
        _times(m, plant, 1)  # warm-up: imports, caches, JIT
        w0, c0 = _times(m, plant, reps)
        ctx = mp.get_context("fork")
        spinners = [
            ctx.Process(target=_spin, args=(time.time() + 3600,)) for _ in range(n_load)
        ]
        for s in spinners:
            s.start()
        try:
            time.sleep(1.0)  # let the load take the cores
            w1, c1 = _times(m, plant, reps)
        finally:
            for s in spinners:
                s.terminate()
                s.join()
        med = statistics.median
        rows.append(
            {
                "method": m,
                "wall_alone": med(w0),
                "wall_loaded": med(w1),
                "cpu_alone": med(c0),
                "cpu_loaded": med(c1),
            }
        )
    return rows


def render(rows: list[dict], plant: str, reps: int, n_load: int, s: Session) -> str:
    lines = [
        f"One fit per method on {plant} × PRBS (paper protocol, seed 0), {reps} times "
        f"without and {reps} times with {n_load} busy-looping processes at the same "
        f"priority (the machine has {os.cpu_count()} cores). Medians in seconds; "
        "ratio = with / without. Other users' processes ran in both: 1-minute load "
        f"{s.load0:.2f} before, {s.load1:.2f} after; total {s.total:.0f} s.",
        "",
    ]
    head = ["method", "wall without", "wall with", "wall ratio"]
    head += ["CPU without", "CPU with", "CPU ratio"]
    body = [
        [
            r["method"],
            f"{r['wall_alone']:.3g}",
            f"{r['wall_loaded']:.3g}",
            f"{r['wall_loaded'] / r['wall_alone']:.2f}",
            f"{r['cpu_alone']:.3g}",
            f"{r['cpu_loaded']:.3g}",
            f"{r['cpu_loaded'] / r['cpu_alone']:.2f}",
        ]
        for r in rows
    ]
    return "\n".join([*lines, *md_table(head, body)])


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plant", default="cstr")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--load", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--no-write", action="store_true")
    a = ap.parse_args(argv)
    s = Session()
    rows = measure(a.plant, a.reps, a.load)
    body = render(rows, a.plant, a.reps, a.load, s.stop())
    print(body)
    if not a.no_write:
        write_section(
            "cpu_time", "Fit time: wall against CPU under load", body, COMMAND
        )


if __name__ == "__main__":
    main()
