"""Peers side by side (NL2SQ part): scipy ``least_squares`` with its default
finite-difference Jacobian against our NL2SQ — ODE solves, wall time and final error at the
same tolerance. Goal: ours needs at least 3x fewer ODE solves for the same final error.

Every row solves the same problem: default grid of the plant, one seeded PRBS record, the
paper protocol, the same start (every estimated parameter exactly 30 % off), the same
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

Rows: every plant with its default grey-box parameters (``plant.greybox_params``), plus the
two one-parameter plants (heat exchanger ``UA``, column ``alpha``) with the larger,
identifiable parameter sets of :data:`EXTRA_SETS` (a forward-difference Jacobian costs
``p`` extra solves per iteration, so with ``p = 1`` the 3x goal is out of reach).

Two counts per fit: the ODE solves to scipy's convergence, and the solves spent until the
fit FIRST held a point within :data:`TARGET` of the true parameters (every residual
evaluation is traced: :func:`trace_solves`).

Run: ``python -m bench.peers_nl2sq [--seed 0] [--plants cstr,...] [--no-extra] [--quick]``
"""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Iterator
from typing import Any

import numpy as np
from numpy.typing import NDArray

import nlsysid
from bench.bench_nl2sq import fmt_err, problem, run
from bench.harness import Session, write_section
from nlsysid.identify.nl2sq import _FitContext

OURS = "ours (lm, sensitivities)"
#: the peer that differs from ours in the Jacobian only (a step above integrator noise)
SAME_METHOD = "lm, 2-point, step 1e-4"

#: row label -> NL2SQ settings (``ours`` first: the ratios are taken against it)
VARIANTS: dict[str, dict[str, Any]] = {
    OURS: {},
    "lm, 2-point": {"jacobian": "2-point"},
    SAME_METHOD: {"jacobian": "2-point", "diff_step": 1e-4},
    "scipy defaults (trf, 2-point)": {
        "jacobian": "2-point",
        "method": "trf",
        "initial_step": 1.0,  # trf's own first radius with q0 = 0 (x_scale = 1)
        "max_nfev": None,
    },
}

#: larger parameter sets of the one-parameter plants used for the extra rows; each is among
#: :data:`CANDIDATES` and is checked there (recovered to SAME_ERROR by ours from the seeded
#: ±30 % start on the same record)
EXTRA_SETS: dict[str, tuple[tuple[str, ...], ...]] = {
    "heat_exchanger": (("UA", "Mc", "Mp"), ("UA", "Mc", "Mp", "Cpc")),
    "distillation": (("alpha", "MD"), ("alpha", "MD", "MT", "MB")),
}

#: parameter sets tried for the identifiability check (ours only, same record and seed).
#: Heat exchanger: ``UA``, ``Cpc`` and ``Cpp`` enter the balances only as ``UA/Cpc`` and
#: ``UA/Cpp``, so a set holding all three is structurally unidentifiable (kept as the
#: failing control); ``Fp`` with ``UA`` is identifiable but almost collinear.
CANDIDATES: dict[str, tuple[tuple[str, ...], ...]] = {
    "heat_exchanger": (
        ("UA", "Mc"),
        ("UA", "Mp"),
        ("UA", "Mc", "Mp"),
        ("UA", "Mc", "Mp", "Cpc"),
        ("UA", "Mc", "Mp", "Fp"),
        ("UA", "Cpc", "Cpp"),
        ("UA", "Mc", "Mp", "Cpc", "Cpp"),
    ),
    "distillation": (
        ("alpha", "MD"),
        ("alpha", "MT"),
        ("alpha", "MB"),
        ("alpha", "zF"),
        ("alpha", "qF"),
        ("alpha", "V"),
        ("alpha", "F"),
        ("alpha", "MD", "MT"),
        ("alpha", "zF", "MD"),
        ("alpha", "MD", "MT", "MB"),
    ),
}

#: final error at which a fit counts as converged to the answer ours reaches
SAME_ERROR = 1e-3

#: common target error: solves until the fit first held a point this close to the truth
TARGET = 1e-6


@contextlib.contextmanager
def trace_solves() -> Iterator[list[tuple[float, float]]]:
    """Record ``(cost, max relative parameter error)`` of every ODE solve of NL2SQ fits.

    Wraps the two residual functions of :class:`nlsysid.identify.nl2sq._FitContext` (plain
    residual for the difference Jacobians, stacked state + sensitivity integration for
    ours) while the block runs. A trial point that is inadmissible (no integration, so no
    solve counted by NL2SQ either) is not recorded, so entry ``k`` is solve ``k + 1``.
    """
    log: list[tuple[float, float]] = []
    plain, sens = _FitContext.fun_plain, _FitContext._sens

    def record(ctx: _FitContext, q: NDArray, r: NDArray, before: int) -> None:
        if ctx.n_solves == before:
            return
        theta = ctx.transform.theta(q)
        true = np.array([float(ctx.est.plant.params[n]) for n in ctx.names])
        err = float(np.max(np.abs(theta - true) / np.abs(true)))
        log.append((0.5 * float(r @ r), err))

    def fun_plain(self: _FitContext, q: NDArray) -> NDArray:
        before = self.n_solves
        r = plain(self, q)
        record(self, q, r, before)
        return r

    def fun_sens(self: _FitContext, q: NDArray) -> tuple[NDArray, NDArray]:
        before = self.n_solves
        r, jac = sens(self, q)
        record(self, q, r, before)
        return r, jac

    _FitContext.fun_plain, _FitContext._sens = fun_plain, fun_sens  # type: ignore[method-assign]
    try:
        yield log
    finally:
        _FitContext.fun_plain, _FitContext._sens = plain, sens  # type: ignore[method-assign]


def solves_to(log: list[tuple[float, float]], target: float) -> int | None:
    """Solves until the lowest-cost point evaluated so far is within ``target`` of the truth.

    The lowest-cost point is the one the optimiser holds (LM accepts a trial point only when
    it lowers the cost), so a difference-Jacobian probe or a rejected trial that lands near
    the truth by chance does not count unless it is also the best point so far. None: the
    fit never got there.
    """
    best = np.inf
    best_err = np.inf
    for k, (cost, err) in enumerate(log, start=1):
        if cost < best:
            best, best_err = cost, err
        if best_err <= target:
            return k
    return None


def accepted_points(log: list[tuple[float, float]], k: int | None) -> int:
    """Points among the first ``k - 1`` solves that lowered the cost (the start counts).

    LM computes a new Jacobian at every accepted point (one that lowers the cost), so a
    forward-difference Jacobian on the same iterates would cost ``p`` solves at each.
    """
    if k is None:
        return 0
    best, n = np.inf, 0
    for cost, _ in log[: k - 1]:
        if cost < best:
            best, n = cost, n + 1
    return n


def fmt_count(n: int | None) -> str:
    return "-" if n is None else str(n)


def fit_line(p: NDArray, ratio: NDArray) -> str:
    """Least-squares line ``ratio ≈ a + b p`` and the mean of ``ratio / (1 + p)``."""
    if np.unique(p).size < 2:
        return "too few distinct p to fit"
    b, a = np.polyfit(p, ratio, 1)
    return (
        f"ratio ≈ {a:.2f} + {b:.2f} p over {p.size} rows; ratio / (1 + p) = "
        f"{np.mean(ratio / (1 + p)):.2f} on average (min {np.min(ratio / (1 + p)):.2f}, "
        f"max {np.max(ratio / (1 + p)):.2f})"
    )


def max_correlation(model: Any) -> str:
    """Largest |correlation| of a fit's parameter pairs, with six digits (``-``: p = 1)."""
    c = np.abs(np.asarray(model.correlation_, dtype=float))
    off = c[~np.eye(c.shape[0], dtype=bool)]
    off = off[np.isfinite(off)]
    return f"{off.max():.6f}" if off.size else "-"


def identifiability(
    name: str, seed: int, ours: dict[tuple[str, tuple[str, ...]], dict[str, Any]]
) -> list[str]:
    """Table rows of the identifiability check of :data:`CANDIDATES` for one plant.

    Sets already fitted by ours in the main table (``ours``) are not fitted again.
    """
    rows = []
    plant, split = problem(name, seed)
    for params in CANDIDATES.get(name, ()):
        r = ours.get((name, params))
        if r is None:
            r = run(plant, split, seed, params=list(params))
            print(name, params, "identifiability", fmt_err(r["err"]), flush=True)
        used = params in EXTRA_SETS.get(name, ())
        ok = r["err"] < SAME_ERROR
        if used and not ok:  # a row of the main table on a set that is not recovered
            raise RuntimeError(f"{name} {params}: not recovered ({fmt_err(r['err'])})")
        rows.append(
            f"| {name} | {', '.join(params)} | {len(params)} | {fmt_err(r['err'])} | "
            f"{'yes' if ok else 'no'} | {max_correlation(r['model'])} | "
            f"{r['solves']} | "
            f"{'yes' if used else '-'} |"
        )
    return rows


def fit_case(
    name: str, params: tuple[str, ...] | None, seed: int
) -> tuple[str, int, dict[str, dict[str, Any]]]:
    """Every solver variant on one case (``params``: None for the plant's default
    grey-box set); returns the row label, ``p`` and the fits by variant."""
    plant, split = problem(name, seed)
    names = tuple(plant.greybox_params) if params is None else params
    label = name if params is None else f"{name} ({', '.join(names)})"
    extra = {} if params is None else {"params": list(params)}
    t = f"{TARGET:g}"
    results = {}
    for solver, kw in VARIANTS.items():
        with trace_solves() as log:
            r = run(plant, split, seed, **kw, **extra)
        if len(log) != r["solves"]:  # the trace must see every solve NL2SQ counts
            raise RuntimeError(
                f"{label} {solver}: traced {len(log)} solves, NL2SQ counted "
                f"{r['solves']}"
            )
        r["to_target"] = solves_to(log, TARGET)
        r["accepted"] = accepted_points(log, r["to_target"])
        results[solver] = r
        print(
            label,
            solver,
            f"{r['wall']:.2f}s",
            r["solves"],
            fmt_err(r["err"]),
            f"to {t}:",
            fmt_count(r["to_target"]),
            flush=True,
        )
    return label, len(names), results


def case_rows(label: str, p: int, results: dict[str, dict[str, Any]]) -> list[str]:
    """The main table's rows of one case, one per solver variant."""
    ours = results[OURS]
    lines = []
    for solver, r in results.items():
        ratio = r["solves"] / ours["solves"]
        if r["to_target"] is not None and ours["to_target"] is not None:
            tratio = f"{r['to_target'] / ours['to_target']:.1f}"
        else:
            tratio = "-"
        lines.append(
            f"| {label} | {p} | {solver} | {r['solves']} | {r['wall']:.2f} | "
            f"{fmt_err(r['err'])} | {'yes' if r['err'] < SAME_ERROR else 'no'} | "
            f"{ratio:.1f} | {fmt_count(r['to_target'])} | {tratio} |"
        )
    return lines


def relation_row(p: int, results: dict[str, dict[str, Any]]) -> dict[str, float] | None:
    """``p``, the ratios at the target (cheapest peer, same method) and at convergence
    (same method), ours' solves k and accepted points a before the target, the
    same-method solves; None unless ours and the same-method peer reached TARGET."""
    ours, same = results[OURS], results[SAME_METHOD]
    if ours["to_target"] is None or same["to_target"] is None:
        return None
    cheapest = min(
        v["to_target"]
        for k, v in results.items()
        if k != OURS and v["to_target"] is not None
    )
    return {
        "p": p,
        "cheapest": cheapest / ours["to_target"],
        "same": same["to_target"] / ours["to_target"],
        "same_conv": same["solves"] / ours["solves"]
        if same["err"] < SAME_ERROR
        else np.nan,
        "k": ours["to_target"],
        "a": ours["accepted"],
        "n_same": same["to_target"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--plants", default=",".join(nlsysid.plants.PAPER_PLANTS))
    ap.add_argument(
        "--no-extra",
        action="store_true",
        help="only the default grey-box parameter sets (no extra rows, no "
        "identifiability check)",
    )
    ap.add_argument(
        "--quick",
        action="store_true",
        help="the heat exchanger's default set only; prints, writes nothing",
    )
    args = ap.parse_args()
    if args.quick:
        args.plants, args.no_extra = "heat_exchanger", True
    session = Session()
    t = f"{TARGET:g}"
    lines = [
        f"| plant (parameters) | p | solver | ODE solves | wall [s] | max rel. error | "
        f"reached {SAME_ERROR:g} | solves / ours | solves to {t} | "
        f"solves to {t} / ours |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    verdicts = []
    relation: list[dict[str, float]] = []
    fitted_ours: dict[tuple[str, tuple[str, ...]], dict[str, Any]] = {}
    plants = args.plants.split(",")
    cases: list[tuple[str, tuple[str, ...] | None]] = []
    for name in plants:
        cases.append((name, None))
        if not args.no_extra:
            cases.extend((name, s) for s in EXTRA_SETS.get(name, ()))
    for name, params in cases:
        label, p, results = fit_case(name, params, args.seed)
        if params is not None:
            fitted_ours[(name, params)] = results[OURS]
        lines += case_rows(label, p, results)
        verdicts.append(f"{label} (p = {p}): " + verdict(results) + ".")
        rel = relation_row(p, results)
        if rel is not None:
            relation.append(rel)
        print(verdicts[-1], flush=True)

    ident: list[str] = []
    if not args.no_extra:
        for name in plants:
            ident.extend(identifiability(name, args.seed, fitted_ours))
    session.stop()
    body = "\n".join(report(session, lines, verdicts, relation, ident))
    if args.quick:
        print(body)
        return
    write_section(
        "peers_nl2sq",
        "Peers side by side: NL2SQ against scipy least_squares' finite-difference Jacobian",
        body,
        "python -m bench.peers_nl2sq" + (f" --seed {args.seed}" if args.seed else ""),
    )


def report(
    session: Session,
    lines: list[str],
    verdicts: list[str],
    relation: list[dict[str, float]],
    ident: list[str],
) -> list[str]:
    """The section's body: the table, the verdicts, the p relation, identifiability."""
    t = f"{TARGET:g}"
    keys = ("p", "cheapest", "same", "same_conv", "k", "a", "n_same")
    col = {key: np.array([row[key] for row in relation], dtype=float) for key in keys}
    # a forward-difference LM walking ours' iterates: the same k points, plus a Jacobian
    # (p solves) at each of the a accepted ones before the target
    same_path = int(np.sum(col["n_same"] == col["k"] + col["p"] * col["a"]))
    conv = np.isfinite(col["same_conv"])
    body = [
        f"Load average (1 min) {session.load0:.2f} at the start, "
        f"{session.load1:.2f} at the end "
        "(2 cores shared: wall times provisional). "
        f"'solves to {t}': ODE solves until the lowest-cost point the fit had "
        f"evaluated was within {t} (max relative parameter error) of the true "
        "parameters, counted by tracing every residual evaluation ('-': never). Rows "
        "'plant (parameters)' estimate that larger set instead of the plant's default "
        "grey-box parameters.",
        "",
        *lines,
        "",
        "Verdict per row (the 3x goal, judged against the cheapest scipy variant: at "
        f"convergence among those that reached {SAME_ERROR:g}, and at the first solve "
        f"within {t}):",
        "",
        *[f"- {v}" for v in verdicts],
        "",
        f"Measured relation between p and the solve ratio at the target {t}: "
        "cheapest scipy variant / ours: "
        + fit_line(col["p"], col["cheapest"])
        + f"; same method ({SAME_METHOD}) / ours: "
        + fit_line(col["p"], col["same"])
        + ". At convergence, same method / ours: "
        + fit_line(col["p"][conv], col["same_conv"][conv])
        + ". Model: a forward-difference LM that walks ours' iterates evaluates the "
        "same k points and a Jacobian (p solves) at each of the a points accepted "
        "before the target, k + p a solves against ours' k, a ratio of 1 + p a/k "
        "(= 1 + p (k - 1)/k when every point is accepted: below 1 + p, as no Jacobian "
        f"is needed at the point that reaches the target); the {SAME_METHOD} count "
        f"equals k + p a exactly in {same_path} of {len(relation)} rows (in the rest "
        "its less accurate Jacobian led it along other iterates).",
        "",
        "Why the goal cannot hold for a one-parameter fit (heat exchanger `UA`, "
        "column `alpha`): per accepted LM step ours integrates once (state + "
        "sensitivity), a forward-difference Jacobian integrates 1 + p = 2 times, so "
        "with equal iteration counts the ratio is 2x, not 3x. With p = 3 it is about "
        "1 + p = 4x; counted to the first point within the target (see the model "
        "above) the ratio is 1 + p (k - 1)/k, which reaches 3 only for p > 2 "
        "(p >= 3 with k >= 3 points). Our stacked integration is dearer than a plain "
        "one (n_x (1 + p) states; per right-hand-side evaluation the plant's rhs, its "
        "Jacobian df/dx and its closed-form df/dtheta, `rhs_difference='analytic'`), so "
        "the wall-time gain is smaller than the solve-count gain, and on the "
        "one-parameter rows scipy can be faster in wall time (the verdicts above say "
        "where).",
    ]
    if ident:
        body += [
            "",
            "Identifiability of the larger parameter sets (ours, same record, same "
            f"seeded ±30 % start; recovered = max relative error below {SAME_ERROR:g}). "
            "Heat exchanger: `UA`, `Cpc` and `Cpp` enter the balances only as `UA/Cpc` "
            "and `UA/Cpp`, so any set holding all three is structurally unidentifiable "
            "(scaling the three by one factor leaves the output unchanged); `Fp` with "
            "`UA` is recovered but almost collinear with it.",
            "",
            "| plant | parameters | p | max rel. error | recovered | max abs. correlation "
            "| ODE solves | in the table above |",
            "|---|---|---|---|---|---|---|---|",
            *ident,
        ]
    return body


def verdict(results: dict[str, dict[str, Any]]) -> str:
    """The 3x goal for one row, at convergence and at the first solve within TARGET."""
    t = f"{TARGET:g}"
    ours = results[OURS]
    peers = {k: v for k, v in results.items() if k != OURS}
    # the goal compares equal final errors: against the peers that reached 1e-3
    ok_peers = {k: v for k, v in peers.items() if v["err"] < SAME_ERROR}
    if not ok_peers:
        final = (
            f"at convergence no scipy variant reached {SAME_ERROR:g}; ours did "
            f"({fmt_err(ours['err'])}, {ours['solves']} solves)"
        )
    else:
        best = min(ok_peers.items(), key=lambda kv: kv[1]["solves"])
        ratio = best[1]["solves"] / ours["solves"]
        final = (
            f"at convergence, fewest solves among the scipy variants that reached "
            f"{SAME_ERROR:g}: {best[1]['solves']} ({best[0]}) = {ratio:.1f}x ours "
            f"({'goal met' if ratio >= 3 else 'goal of 3x missed'})"
        )
    hit = {k: v for k, v in peers.items() if v["to_target"] is not None}
    if ours["to_target"] is None:
        first = f"ours never reached {t}"
    elif not hit:
        first = f"no scipy variant reached {t}; ours did in {ours['to_target']} solves"
    else:
        best = min(hit.items(), key=lambda kv: kv[1]["to_target"])
        ratio = best[1]["to_target"] / ours["to_target"]
        first = (
            f"first within {t}: ours {ours['to_target']} solves, cheapest scipy "
            f"variant {best[1]['to_target']} ({best[0]}) = {ratio:.1f}x "
            f"({'goal met' if ratio >= 3 else 'goal of 3x missed'})"
        )
    # wall time: fewer solves need not mean less time (our stacked solve is dearer)
    if ok_peers:
        fast = min(ok_peers.items(), key=lambda kv: kv[1]["wall"])
        if fast[1]["wall"] < ours["wall"]:
            wall = (
                f"wall time: **scipy is faster**, {fast[0]} {fast[1]['wall']:.2f} s "
                f"against ours {ours['wall']:.2f} s (single runs on shared cores)"
            )
        else:
            wall = (
                f"wall time: ours {ours['wall']:.2f} s, fastest scipy variant that "
                f"reached {SAME_ERROR:g} {fast[1]['wall']:.2f} s ({fast[0]})"
            )
    else:
        wall = f"wall time: ours {ours['wall']:.2f} s"
    return f"{final}; {first}; {wall}"


if __name__ == "__main__":
    main()
