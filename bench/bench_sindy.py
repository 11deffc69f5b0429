"""Benchmarks of kSINDYc and the plain SINDYc baseline (writes bench/RESULTS.md, "sindy").

(a) Simulating one identified SINDYc model over 10 000 samples: our zero-order-hold free
    run (``integrate_zoh`` + vectorised right-hand side) against pysindy 2.1.0's
    ``SINDy.simulate`` on the *same* model (same library and coefficients, a callable
    zero-order-hold ``u``, the same LSODA tolerances): agreement and speed-up.
(b) kSINDYc fit time including the λ sweep, per plant (PRBS, paper protocol).
(c) kSINDYc against plain SINDYc (degree 2 and 3), per plant and excitation, paper
    protocol: active terms, fit time, test RMSE (physical units) and NRMSE.

Run: ``python -m bench.bench_sindy [--seeds 3]``.
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings

import numpy as np

import nlsysid
from bench.harness import write_section
from nlsysid import protocols
from nlsysid.metrics import evaluate
from nlsysid.signals import PRBS, Step
from nlsysid.simulate import simulate_excitation

COMMAND = "python -m bench.bench_sindy"


def part_a() -> str:
    """Our free run vs pysindy's ``simulate`` on the same SINDYc model, 10 001 samples."""
    plant = nlsysid.plants.get("cstr")
    train = simulate_excitation(plant, PRBS(), rng=np.random.default_rng(0))
    model = nlsysid.methods.get("sindyc", plant=plant, degree=2).fit(train)
    long = simulate_excitation(
        plant, PRBS(), rng=np.random.default_rng(1), horizon=100.0
    )  # 10 001 samples at dt = 0.01 min
    rtol = 1e-10
    model.set_params(rtol=rtol)
    atol = 1e-3 * rtol * model.x_scale_  # what our free run uses
    t0, c0 = time.perf_counter(), time.process_time()
    ours = model.simulate(long)
    t_ours, c_ours = time.perf_counter() - t0, time.process_time() - c0

    ps_model = model.to_pysindy(train)
    t, u = long.t, long.u

    def u_zoh(tt: float) -> np.ndarray:
        k = int(np.clip(np.searchsorted(t, tt, side="right") - 1, 0, t.size - 1))
        return u[k]

    t0, c0 = time.perf_counter(), time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        theirs = ps_model.simulate(
            long.x[0],
            t,
            u=u_zoh,
            integrator_kws={"method": "LSODA", "rtol": rtol, "atol": atol},
        )
    t_ps, c_ps = time.perf_counter() - t0, time.process_time() - c0
    rows = theirs.shape[0]
    lines = [
        f"Model: SINDYc degree 2 on the CSTR (10 min PRBS record), {model.complexity()} "
        f"active terms; free run over a fresh 100 min PRBS, {t.size} samples; both with "
        f"LSODA, rtol = {rtol:g}, atol = 1e-13 x state scale; pysindy gets a callable "
        "zero-order-hold u (searchsorted).",
        "",
    ]
    if ours.meta["status"] != "ok" or rows != t.size:
        lines.append(
            f"Not comparable: ours {ours.meta['status']}, pysindy returned {rows} rows "
            f"of {t.size}."
        )
        return "\n".join(lines)
    diff = np.abs(ours.x - theirs)
    rel_mag = float(np.max(diff / np.max(np.abs(ours.x), axis=0)))
    rel_rng = float(np.max(diff / np.ptp(ours.x, axis=0)))
    lines += [
        "| | ours (`integrate_zoh`) | pysindy `SINDy.simulate` |",
        "|---|---|---|",
        f"| wall time | {t_ours:.3f} s | {t_ps:.2f} s |",
        f"| CPU time | {c_ours:.3f} s | {c_ps:.2f} s |",
        f"| speed-up (wall / CPU) | {t_ps / t_ours:.0f}x / {c_ps / c_ours:.0f}x | 1x |",
        "",
        f"Agreement: max |Δx| / max|x| = {rel_mag:.1e}; max |Δx| / range(x) = "
        f"{rel_rng:.1e} (goal 1e-6 relative).",
    ]
    return "\n".join(lines)


def fit_and_score(name, exc, seed, method, **kw):
    plant = nlsysid.plants.get(name)
    rng = np.random.default_rng(seed)
    data = simulate_excitation(plant, PRBS() if exc == "prbs" else Step(), rng=rng)
    split = protocols.get("paper").split(data, None, rng)
    model = nlsysid.methods.get(method, plant=plant, **kw)
    t0, c0 = time.perf_counter(), time.process_time()
    model.fit(split.train, split.train_mask)
    t_fit, c_fit = time.perf_counter() - t0, time.process_time() - c0
    sim = model.simulate(split.test)
    ev = evaluate(split.test.y, sim.y, split.test_mask, n_warmup=model.n_warmup_)
    return model, (t_fit, c_fit), ev, sim.meta["status"]


def part_b(seeds: int) -> str:
    lines = [
        "PRBS, paper protocol (random 70 % training samples), default hyperparameters "
        f"(coarse 11 + fine 8 λ, segment ends 'auto'); {seeds} seeds, median fit time.",
        "",
        "| plant | fit wall time (s), median [min, max] | fit CPU time (s), median "
        "| λ (seed 0) | active terms (seed 0) "
        "| free runs (simulated / pruned / diverged) | goal ≤ 2 s (wall) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in nlsysid.plants.PAPER_PLANTS:
        times, cpus, first = [], [], None
        for seed in range(seeds):
            model, (t_fit, c_fit), _, _ = fit_and_score(name, "prbs", seed, "ksindyc")
            times.append(t_fit)
            cpus.append(c_fit)
            first = first or model
        runs = {}
        for r in first.sweep_:
            runs[(r["segment_ends"], r["n_active"], r["train_error"])] = r["status"]
        st = list(runs.values())
        med = statistics.median(times)
        lines.append(
            f"| {name} | {med:.2f} [{min(times):.2f}, {max(times):.2f}] | "
            f"{statistics.median(cpus):.2f} | {first.lambda_:.3g} | {first.complexity()} | {len(st)} / "
            f"{st.count('pruned')} / {st.count('diverged')} | "
            f"{'yes' if med <= 2.0 else 'no'} |"
        )
    return "\n".join(lines)


def part_c(seeds: int) -> str:
    methods = [
        ("kSINDYc", "ksindyc", {}),
        ("SINDYc-2", "sindyc", {"degree": 2}),
        ("SINDYc-3", "sindyc", {"degree": 3}),
    ]
    lines = [
        "Paper protocol (random 70/30 split of one record; free run from the record's "
        "initial state, scored on the test samples). PRBS: median over "
        f"{seeds} seeds (with [min, max] of the RMSE); step: one record (deterministic). "
        "RMSE in the output's physical unit.",
        "",
        "| plant | excitation | method | active terms | fit wall / CPU time (s) | "
        "test RMSE | test NRMSE | diverged |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in nlsysid.plants.PAPER_PLANTS:
        unit = nlsysid.plants.get(name).output_units[0]
        for exc in ("step", "prbs"):
            n = seeds if exc == "prbs" else 1
            for label, method, kw in methods:
                act, tf, cf, rm, nr, div = [], [], [], [], [], 0
                for seed in range(n):
                    model, (t_fit, c_fit), ev, status = fit_and_score(
                        name, exc, seed, method, **kw
                    )
                    act.append(model.complexity())
                    tf.append(t_fit)
                    cf.append(c_fit)
                    rm.append(ev["rmse"])
                    nr.append(ev["nrmse"])
                    div += status != "ok"
                spread = f" [{min(rm):.3g}, {max(rm):.3g}]" if n > 1 else ""
                lines.append(
                    f"| {name} | {exc} | {label} | {statistics.median(act):.0f} | "
                    f"{statistics.median(tf):.2f} / {statistics.median(cf):.2f} | "
                    f"{statistics.median(rm):.3g} {unit}"
                    f"{spread} | {statistics.median(nr):.2g} | {div}/{n} |"
                )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3, help="PRBS seeds per cell")
    args = ap.parse_args()
    t0 = time.perf_counter()
    a = part_a()
    print(a, flush=True)
    b = part_b(args.seeds)
    print(b, flush=True)
    c = part_c(args.seeds)
    print(c, flush=True)
    body = (
        "### (a) Free-run simulation: ours vs pysindy `SINDy.simulate`\n\n"
        f"{a}\n\n### (b) kSINDYc fit time including the λ sweep\n\n{b}\n\n"
        f"### (c) kSINDYc vs plain SINDYc\n\n{c}\n\n"
        f"Total bench time {time.perf_counter() - t0:.0f} s. Timings are provisional "
        "(2 shared cores)."
    )
    command = COMMAND if args.seeds == 3 else f"{COMMAND} --seeds {args.seeds}"
    write_section("sindy", "kSINDYc and SINDYc", body, command)


if __name__ == "__main__":
    main()
