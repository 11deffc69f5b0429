"""Speed of the true-plant simulator: each paper plant over its horizon under a seeded PRBS.

Reports the median of 5 runs of :func:`nlsysid.simulate.simulate` (the PRBS is drawn once,
outside the timing), the number of samples and of input switches (each switch starts a new
integration segment), and writes its section of ``bench/RESULTS.md``.

Run: ``python -m bench.bench_simulate``
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from bench.harness import write_section
from nlsysid import PRBS, plants
from nlsysid.plants import PAPER_PLANTS
from nlsysid.simulate import simulate, switch_segments, time_grid

REPEATS = 5
SEED = 0


def bench_plant(name: str) -> dict:
    p = plants.get(name)
    t = time_grid(p)
    u = PRBS().sample(t, plant=p, rng=np.random.default_rng(SEED))
    times = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        traj = simulate(p, t, u)
        times.append(time.perf_counter() - t0)
    assert traj.n_samples == t.size and np.all(np.isfinite(traj.x))
    return {
        "plant": name,
        "states": p.n_states,
        "horizon": f"{p.horizon:g} {p.time_unit}",
        "dt": f"{p.dt:g}",
        "prbs_period": f"{p.prbs_period:g}",
        "samples": t.size,
        "intervals": int(np.floor((t[-1] - t[0]) / p.prbs_period + 1e-9)) + 1,
        "switches": len(switch_segments(u)) - 1,
        "switches_seeds": [
            len(
                switch_segments(PRBS().sample(t, plant=p, rng=np.random.default_rng(k)))
            )
            - 1
            for k in range(100)
        ],
        "median_s": statistics.median(times),
        "min_s": min(times),
    }


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    rows = [bench_plant(name) for name in PAPER_PLANTS]
    head = (
        "| plant | n_x | horizon | dt | PRBS clock | samples | clock intervals "
        "| switches | switches, seeds 0-99: min / mean / max "
        "| median [s] | min [s] | per sample [µs] |"
    )
    lines = [head, "|" + "---|" * 12]
    for r in rows:
        lines.append(
            f"| {r['plant']} | {r['states']} | {r['horizon']} | {r['dt']} "
            f"| {r['prbs_period']} | {r['samples']} | {r['intervals']} | {r['switches']} "
            f"| {min(r['switches_seeds'])} / {np.mean(r['switches_seeds']):.1f} / "
            f"{max(r['switches_seeds'])} "
            f"| {r['median_s']:.4f} | {r['min_s']:.4f} "
            f"| {1e6 * r['median_s'] / r['samples']:.1f} |"
        )
    body = (
        f"`simulate` (LSODA, rtol 1e-8, atol 1e-10 x state scale, analytic Jacobian) over "
        f"each plant's default horizon and grid, under `PRBS()` with the plant's range and "
        f"clock, seed {SEED}; median of {REPEATS} runs, single process. Each input switch "
        f"starts a new integration segment. The PRBS draws independent bits per clock "
        f"interval (the default `kind`), so the number of switches varies with the seed "
        f"(column: over seeds 0-99).\n\n" + "\n".join(lines)
    )
    write_section(
        "simulate",
        "Simulation speed (true plants, PRBS)",
        body,
        "python -m bench.bench_simulate",
    )
    print(body)


if __name__ == "__main__":
    main()
