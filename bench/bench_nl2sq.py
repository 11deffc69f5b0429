"""NL2SQ fit time, ODE solves and final parameter error per plant (goal: <= 20 s a plant).

Default grids of every paper plant, PRBS data (noise-free, integrated at rtol 1e-10 while
the model runs at the default 1e-8), the paper protocol (a random 70 % of the samples train), a start exactly 30 % off
every grey-box parameter (random signs). Beside each fit: the same problem with scipy's
default finite-difference Jacobian (``least_squares(..., jac="2-point")`` on the residual
alone, same method, start, tolerances and residual), so the difference is only the Jacobian.

Run: ``python -m bench.bench_nl2sq [--seeds 3] [--plants cstr,...]``
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

import nlsysid
from bench.harness import write_section
from nlsysid import protocols
from nlsysid.identify.nl2sq import NL2SQ
from nlsysid.signals import PRBS
from nlsysid.simulate import simulate_excitation

GOAL_S = 20.0


#: fits per variant in the closed-form / differences comparison (fastest kept)
REPEATS = 3


def problem(name: str, seed: int) -> tuple[Any, protocols.Split]:
    """The plant and its paper-protocol split of one seeded PRBS record."""
    plant = nlsysid.plants.get(name)
    rng = np.random.default_rng(seed)
    # the data are integrated 100x more tightly than the model (rtol 1e-10 vs 1e-8): with
    # equal settings the model would retrace the data's own steps and fit them exactly
    data = simulate_excitation(plant, PRBS(), rng=rng, rtol=1e-10)
    return plant, protocols.get("paper").split(data, None, rng)


def run(plant: Any, split: protocols.Split, seed: int, **kw: Any) -> dict[str, Any]:
    """One NL2SQ fit; its wall time, ODE solves and largest relative parameter error."""
    model = NL2SQ(plant=plant, random_state=seed, **kw)
    t0 = time.perf_counter()
    model.fit(split.train, split.train_mask)
    wall = time.perf_counter() - t0
    s = model.summary()
    errs = {n: row["rel_error"] for n, row in s["parameters"].items()}
    return {
        "model": model,
        "wall": wall,
        "solves": model.n_ode_solves_,
        "nfev": model.nfev_,
        "err": max(errs.values()),
        "errs": errs,
        "se": {n: row["std_error"] / row["true"] for n, row in s["parameters"].items()},
        "cost": model.cost_,
        "method": model.method_used_,
        "corr": largest_correlation(model),
    }


def largest_correlation(model: NL2SQ) -> str:
    """The most correlated parameter pair of a fit, as ``"a/b -0.99"`` (or "-")."""
    c = np.asarray(model.correlation_, dtype=float)
    names = model.names_
    best, text = -1.0, "-"
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            if np.isfinite(c[i, j]) and abs(c[i, j]) > best:
                best, text = abs(c[i, j]), f"{names[i]}/{names[j]} {c[i, j]:+.4f}"
    return text


def fmt_err(e: float) -> str:
    return f"{e:.1e}" if np.isfinite(e) else "inf"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--plants", default=",".join(nlsysid.plants.PAPER_PLANTS))
    args = ap.parse_args()
    names = args.plants.split(",")

    lines = [
        "Ours: `NL2SQ()` defaults (Levenberg–Marquardt, scipy `least_squares(method='lm')`, "
        "Jacobian from forward sensitivities: one stacked state + sensitivity integration "
        f"per residual evaluation). Seeds 0..{args.seeds - 1} (data and start).",
        "",
        "| plant | p | samples (train) | fit time [s] mean / max | goal | ODE solves mean | "
        "max rel. error (worst seed) | rel. std error (seed 0) | largest correlation "
        "(seed 0) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    peer_lines = [
        "",
        "Same problem (seed 0), only the Jacobian differs: scipy's default "
        "`jac='2-point'` on the residual alone (relative step sqrt(eps) ≈ 1.5e-8), same "
        "method `lm`, start, tolerances (ftol = xtol = gtol = 1e-8) and residual. ODE solves "
        "counted by us (scipy's own `nfev` for `lm` hides the difference evaluations).",
        "",
        "| plant | p | ours: solves | ours: wall [s] | ours: error | 2-point: solves | "
        "2-point: wall [s] | 2-point: error | solves ratio |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    dfdth_lines = [
        "",
        "The sensitivities' forcing df/dθ (seed 0, same problem): in closed form "
        "(`rhs_difference='analytic'`, the default: `Plant.rhs_param_derivative`) against "
        "forward differences of `rhs` (`'forward'`, one extra `rhs` call per parameter "
        f"per right-hand-side evaluation). Wall: fastest of {REPEATS} fits each, the "
        "two alternating in one process.",
        "",
        "| plant | p | closed form: wall [s] | solves | error | forward differences: "
        "wall [s] | solves | error | wall ratio (differences / closed form) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name in names:
        rows = []
        for seed in range(args.seeds):
            plant, split = problem(name, seed)
            rows.append(run(plant, split, seed))
            print(
                name,
                seed,
                f"{rows[-1]['wall']:.2f}s",
                rows[-1]["solves"],
                fmt_err(rows[-1]["err"]),
                flush=True,
            )
        walls = [r["wall"] for r in rows]
        p = len(plant.greybox_params)
        se = ", ".join(f"{n} {v:.1e}" for n, v in rows[0]["se"].items())
        lines.append(
            f"| {name} | {p} | {split.train.n_samples} ({int(split.train_mask.sum())}) | "
            f"{np.mean(walls):.2f} / {max(walls):.2f} | "
            f"{'ok' if max(walls) <= GOAL_S else 'MISSED'} | "
            f"{np.mean([r['solves'] for r in rows]):.1f} | "
            f"{fmt_err(max(r['err'] for r in rows))} | {se} | {rows[0]['corr']} |"
        )
        plant, split = problem(name, 0)
        fd = run(plant, split, 0, jacobian="2-point")
        ours = rows[0]
        print(
            name,
            "2-point",
            f"{fd['wall']:.2f}s",
            fd["solves"],
            fmt_err(fd["err"]),
            flush=True,
        )
        peer_lines.append(
            f"| {name} | {p} | {ours['solves']} | {ours['wall']:.2f} | {fmt_err(ours['err'])} | "
            f"{fd['solves']} | {fd['wall']:.2f} | {fmt_err(fd['err'])} | "
            f"{fd['solves'] / ours['solves']:.1f} |"
        )
        runs: dict[str, list[dict]] = {"analytic": [], "forward": []}
        for _ in range(REPEATS):
            for scheme in runs:
                runs[scheme].append(run(plant, split, 0, rhs_difference=scheme))
        best = {k: min(v, key=lambda r: r["wall"]) for k, v in runs.items()}
        a, f = best["analytic"], best["forward"]
        print(name, "df/dtheta", f"{a['wall']:.2f}s vs {f['wall']:.2f}s", flush=True)
        dfdth_lines.append(
            f"| {name} | {p} | {a['wall']:.2f} | {a['solves']} | {fmt_err(a['err'])} | "
            f"{f['wall']:.2f} | {f['solves']} | {fmt_err(f['err'])} | "
            f"{f['wall'] / a['wall']:.2f} |"
        )
    body = "\n".join(
        [
            *lines,
            *peer_lines,
            *dfdth_lines,
            "",
            "Errors are relative to the true parameters; 'rel. std error' is the standard "
            "error from cov = s²(JᵀJ)⁻¹ divided by the true value (noise-free data: it "
            "measures the integration error, not noise). A 2-point error far above ours "
            "is what a difference Jacobian swamped by the adaptive integrator's error "
            "gives (step 1.5e-8 relative against rtol = 1e-8): with a step of 1e-4 the "
            "same fits converge (`python -m bench.peers_nl2sq`, which adds scipy's full "
            "defaults too).",
        ]
    )
    write_section(
        "nl2sq",
        "NL2SQ grey-box fit: time, ODE solves, parameter error",
        body,
        "python -m bench.bench_nl2sq"
        + (f" --seeds {args.seeds}" if args.seeds != 3 else ""),
    )


if __name__ == "__main__":
    main()
