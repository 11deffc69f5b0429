"""Peers side by side (NL2SQ part): scipy ``least_squares`` with its default
finite-difference Jacobian against our NL2SQ — ODE solves, wall time and final error at the
same tolerance. Goal: ours needs at least 3x fewer ODE solves for the same final error.

Every row solves the same problem: default grid of the plant, one seeded PRBS record, the
paper protocol, the same start (every grey-box parameter exactly 30 % off), the same
residual (output error at the training samples divided by the output's std), the same
log-parameterisation and termination tolerances ftol = xtol = gtol = 1e-8 (scipy's
defaults). Only the Jacobian and, in the last row, scipy's other defaults differ:

* ``ours``: Levenberg–Marquardt (``method="lm"``) with the forward-sensitivity Jacobian
  (one stacked integration per residual evaluation);
* ``lm, 2-point``: ``least_squares(fun, q0, method="lm", jac="2-point")``, scipy's default
  difference step (sqrt(eps) ≈ 1.5e-8, relative to max(1, |q|));
* ``lm, 2-point, step 1e-4``: the same with ``diff_step=1e-4`` (a step above the
  integrator's noise: what a careful user would set);
* ``scipy defaults``: ``least_squares(fun, q0)`` as it comes (``trf``, ``2-point``,
  ``x_scale=1``, ``max_nfev=100 n``).

Run: ``.venv/bin/python bench/peers_nl2sq.py [--seed 0] [--plants cstr,...]``
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import nlsysid

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_section
from bench_nl2sq import fmt_err, problem, run

#: row label -> NL2SQ settings (``ours`` first: the ratios are taken against it)
VARIANTS: dict[str, dict[str, Any]] = {
    "ours (lm, sensitivities)": {},
    "lm, 2-point": {"jacobian": "2-point"},
    "lm, 2-point, step 1e-4": {"jacobian": "2-point", "diff_step": 1e-4},
    "scipy defaults (trf, 2-point)": {
        "jacobian": "2-point",
        "method": "trf",
        "initial_step": 1.0,  # trf's own first radius with q0 = 0 (x_scale = 1)
        "max_nfev": None,
    },
}

#: final error at which a fit counts as converged to the answer ours reaches
SAME_ERROR = 1e-3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--plants", default=",".join(nlsysid.plants.PAPER_PLANTS))
    args = ap.parse_args()
    lines = [
        "| plant | p | solver | ODE solves | wall [s] | max rel. error | reached 1e-3 | "
        "solves / ours |",
        "|---|---|---|---|---|---|---|---|",
    ]
    verdicts = []
    for name in args.plants.split(","):
        plant, split = problem(name, args.seed)
        p = len(plant.greybox_params)
        results = {}
        for label, kw in VARIANTS.items():
            r = run(plant, split, args.seed, **kw)
            results[label] = r
            print(
                name,
                label,
                f"{r['wall']:.2f}s",
                r["solves"],
                fmt_err(r["err"]),
                flush=True,
            )
        ours = results["ours (lm, sensitivities)"]
        for label, r in results.items():
            ratio = r["solves"] / ours["solves"]
            lines.append(
                f"| {name} | {p} | {label} | {r['solves']} | {r['wall']:.2f} | "
                f"{fmt_err(r['err'])} | {'yes' if r['err'] < SAME_ERROR else 'no'} | "
                f"{ratio:.1f} |"
            )
        # the goal compares equal final errors: against the peers that reached 1e-3
        peers = {k: v for k, v in results.items() if k != "ours (lm, sensitivities)"}
        ok_peers = {k: v for k, v in peers.items() if v["err"] < SAME_ERROR}
        if not ok_peers:
            verdicts.append(
                f"{name} (p = {p}): no scipy variant reached {SAME_ERROR:g}; ours did "
                f"({fmt_err(ours['err'])}, {ours['solves']} solves)."
            )
        else:
            best = min(ok_peers.items(), key=lambda kv: kv[1]["solves"])
            ratio = best[1]["solves"] / ours["solves"]
            verdicts.append(
                f"{name} (p = {p}): fewest solves among the scipy variants that reached "
                f"{SAME_ERROR:g}: {best[1]['solves']} ({best[0]}) = {ratio:.1f}x ours "
                f"({'goal met' if ratio >= 3 else 'goal of 3x missed'})."
            )
    body = "\n".join(
        [
            *lines,
            "",
            "Verdict per plant (the 3x goal, judged against the cheapest scipy variant that "
            "reached the same final error):",
            "",
            *[f"- {v}" for v in verdicts],
            "",
            "Why the goal cannot hold for a one-parameter plant (heat exchanger `UA`, "
            "column `alpha`): per accepted LM step ours integrates once (state + "
            "sensitivity), a forward-difference Jacobian integrates 1 + p = 2 times, so "
            "with equal iteration counts the ratio is 2x, not 3x. With p = 3 it is about "
            "1 + p = 4x. Our stacked integration is dearer than a plain one (n_x (1 + p) "
            "states, 1 + p right-hand-side calls per step), so the wall-time gain is "
            "smaller than the solve-count gain.",
        ]
    )
    write_section(
        "peers_nl2sq",
        "Peers side by side: NL2SQ against scipy least_squares' finite-difference Jacobian",
        body,
        "python bench/peers_nl2sq.py" + (f" --seed {args.seed}" if args.seed else ""),
    )


if __name__ == "__main__":
    main()
