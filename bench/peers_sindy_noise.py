"""Peers side by side (SINDy under noise): pysindy 2.1.0's noise tools against our kSINDYc.

The records are those of :mod:`bench.bench_noise_robust` (one ``nlsysid-run`` job's data
per cell, :func:`bench.harness.job_data`): the holdout protocol on PRBS records, white
measurement noise at an SNR on the training and test records, the free run from the test
record's (noisy) first state scored against the fresh record's noise-free output.

Every contender sees the same training record and the same candidate library: kSINDYc's
own (the fitted estimator's ``library_``, a pysindy library, so its columns are ours in
our order). Ours is ``nlsysid.methods.get("ksindyc", plant=p)`` with its defaults. The
pysindy tools (:data:`TOOLS`), each with pysindy's own defaults:

* ``sfd``: ``SmoothedFiniteDifference`` (Savitzky-Golay, window 11, order 3, over the whole
  record) + ``STLSQ``; the library is evaluated on the smoothed states (``save_smooth``);
* ``weak``: ``WeakPDELibrary(function_library=<our library>, spatiotemporal_grid=t)``
  (K = 100 random windows of half-width L/20, test functions ``(1 - s^2)^4``) + ``STLSQ``.
  pysindy 2.1.0's weak form takes the control input as it is: ``SINDy.fit`` computes the
  weak derivative of the *states* only, then appends ``u`` to them before the library, so
  ``u`` enters the integrals ``∫ φ θ(x, u) dt`` (piecewise-linear quadrature, so a
  zero-order-hold switch is smeared over one sample) and is never differentiated;
* ``ensemble``: ``SmoothedFiniteDifference`` + ``EnsembleOptimizer(STLSQ, bagging=True)``
  (20 bootstrap models, median coefficients).

**λ, the same way for all.** One STLSQ threshold serves every equation, so pysindy's
users must normalise (pysindy #477); each tool is given the states divided by their
derivative RMS (:class:`StateScaledLibrary` evaluates our library on the physical states)
and ``normalize_columns=True``. A normalised coefficient over the norm of its target is
then our scaled coefficient (:mod:`nlsysid.identify.sindy.regression`), so the
threshold is ``λ × median ||target_i||`` over the grid of our sweep (``n_coarse +
n_fine`` points log-spaced on ``[lambda_min, lambda_max]``, read from kSINDYc's defaults).
λ is chosen as ours is: by the free-run error on the training record (RMSE per state
over its std, averaged), the sparsest candidate within ``parsimony``
(:func:`nlsysid.identify.sindy.selection.choose`); pysindy's ``score`` (R² of the
derivatives, on the training record) would favour the densest model.

**Scoring is identical**: each pysindy model's coefficients (library order checked by name
against ``feature_names_``) are put into a copy of our fitted estimator, so the free run is
our zero-order-hold run with our divergence rules. The time of a tool is the wall and CPU
time of its whole fit: every λ of the grid and the free runs that choose among them, as
for ours.

Run: ``python -m bench.peers_sindy_noise [--seeds 3] [--snr 30 20] [--plants ...]
[--tools sfd weak ensemble] [--jobs 2] [--json rows.json] [--no-write]``.
"""

from __future__ import annotations

import argparse
import copy
import inspect
import json
import math
import statistics
import warnings
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pysindy as ps
from numpy.typing import NDArray
from pysindy.feature_library.base import BaseFeatureLibrary, x_sequence_or_item
from pysindy.utils import AxesArray

import nlsysid
from bench.bench_noise_robust import PLANTS
from bench.harness import (
    Session,
    clock,
    fit_seed,
    job_data,
    md_table,
    score_free_run,
    write_section,
)
from nlsysid.blas_threads import one_blas_thread
from nlsysid.data import Trajectory
from nlsysid.identify.base import IdentificationError
from nlsysid.identify.ksindyc import KSINDYc
from nlsysid.identify.sindy.selection import choose
from nlsysid.metrics import evaluate
from nlsysid.noise import add_measurement_noise
from nlsysid.signals import PRBS

COMMAND = "python -m bench.peers_sindy_noise"
OURS = "ksindyc"
#: the empty model's free run (the first state held): what a model must beat
HOLD = "hold"
#: the pysindy tools, in table order
TOOLS = ("sfd", "weak", "ensemble")
LABELS = {
    OURS: "ours (kSINDYc defaults)",
    "sfd": "pysindy SmoothedFD + STLSQ",
    "weak": "pysindy weak form + STLSQ",
    "ensemble": "pysindy SmoothedFD + Ensemble(STLSQ)",
    HOLD: "the first test state held (any empty model)",
}


# ---------------------------------------------------------------- library and mapping


class StateScaledLibrary(BaseFeatureLibrary):
    """A library on scaled states ``x / scale``: evaluates ``library`` on ``x`` itself.

    pysindy hands a library ``[x / scale, u]`` (states first); this one multiplies the
    first ``len(scale)`` columns back before calling ``library``, so the columns, their
    order and their names are those of ``library`` on the physical states.

    Parameters
    ----------
    library : BaseFeatureLibrary
        The library on physical states (here kSINDYc's ``library_``).
    scale : array_like (n_x,)
        The state scales.
    """

    def __init__(self, library: BaseFeatureLibrary, scale: Sequence[float]) -> None:
        self.library = library
        self.scale = scale

    def _physical(self, x: AxesArray) -> AxesArray:
        s = np.asarray(self.scale, dtype=float)
        arr = np.array(x, dtype=float)
        arr[..., : s.size] *= s
        return AxesArray(arr, x.axes)

    @x_sequence_or_item
    def fit(self, x_full: list[AxesArray], y: Any = None) -> StateScaledLibrary:
        """Fit ``library`` on the physical states."""
        self.library.fit([self._physical(x) for x in x_full])
        self.n_features_in_ = self.library.n_features_in_
        self.n_output_features_ = self.library.n_output_features_
        return self

    @x_sequence_or_item
    def transform(self, x_full: list[AxesArray]) -> list[AxesArray]:
        """``library`` evaluated on the physical states."""
        return self.library.transform([self._physical(x) for x in x_full])

    def get_feature_names(
        self, input_features: Sequence[str] | None = None
    ) -> list[str]:
        """``library``'s names."""
        return self.library.get_feature_names(input_features)


def physical_coef(model: ps.SINDy, scale: NDArray) -> NDArray:
    """A model's coefficients for ``dx/dt`` from those for ``d(x/scale)/dt`` (n_x, p)."""
    return np.asarray(model.coefficients(), dtype=float) * np.asarray(scale)[:, None]


def check_order(host: KSINDYc, model: ps.SINDy) -> None:
    """Raise unless the pysindy model's columns are ``host``'s, in the same order."""
    names = list(model.get_feature_names())
    if names != list(host.feature_names_):
        raise AssertionError(
            f"pysindy's columns {names} are not ours {list(host.feature_names_)}"
        )


def with_coef(host: KSINDYc, coef: NDArray) -> KSINDYc:
    """A copy of the fitted ``host`` whose model is ``coef`` (our free run, our bounds)."""
    est = copy.copy(host)
    est.coef_ = np.asarray(coef, dtype=float)
    return est


# ---------------------------------------------------------------- the pysindy fits


def derivative_scale(rec: Trajectory) -> NDArray:
    """RMS of each state's derivative by pysindy's smoothed differences (never 0)."""
    dx = np.asarray(ps.SmoothedFiniteDifference()(rec.x, t=rec.t))
    ds = np.sqrt(np.mean(dx**2, axis=0))
    return np.where(ds > 0, ds, 1.0)


def make_model(tool: str, threshold: float, library: BaseFeatureLibrary) -> ps.SINDy:
    """One pysindy model of ``tool`` at an STLSQ threshold (``library`` as given)."""
    opt: ps.BaseOptimizer = ps.STLSQ(threshold=threshold, normalize_columns=True)
    if tool == "ensemble":
        opt = ps.EnsembleOptimizer(opt, bagging=True)
    diff = None if tool == "weak" else ps.SmoothedFiniteDifference()
    return ps.SINDy(optimizer=opt, feature_library=library, differentiation_method=diff)


def tool_library(
    tool: str, host: KSINDYc, scale: NDArray, t: NDArray, seed: int
) -> BaseFeatureLibrary:
    """Our library on scaled states; for ``weak`` inside pysindy's weak form."""
    from sklearn.base import clone

    lib = StateScaledLibrary(clone(host.library_), scale)
    if tool != "weak":
        return lib
    # pysindy draws the windows from the global generator (pysindy #485)
    np.random.seed(seed)  # noqa: NPY002
    return ps.WeakPDELibrary(function_library=lib, spatiotemporal_grid=t)


def target_norm(
    tool: str, library: BaseFeatureLibrary, xs: NDArray, t: NDArray
) -> float:
    """Median over the states of the norm of what the optimizer regresses on."""
    if tool == "weak":
        target = library.convert_u_dot_integral(xs)
    else:
        target = np.asarray(ps.SmoothedFiniteDifference()(xs, t=t))
    return float(np.median(np.linalg.norm(target, axis=0)))


def lambda_grid() -> NDArray:
    """Our sweep's λ values: ``n_coarse + n_fine`` log-spaced points on kSINDYc's range."""
    d = {
        k: v.default
        for k, v in inspect.signature(KSINDYc).parameters.items()
        if v.default is not inspect.Parameter.empty
    }
    n = int(d["n_coarse"]) + int(d["n_fine"])
    return np.logspace(math.log10(d["lambda_min"]), math.log10(d["lambda_max"]), n)


def train_error(est: KSINDYc, rec: Trajectory) -> tuple[float, str]:
    """Free-run error on the training record: RMSE per state over its std, averaged."""
    sim = est.simulate(rec)
    if sim.meta.get("status", "ok") != "ok" or not np.all(np.isfinite(sim.x)):
        return math.inf, "diverged"
    e = np.sqrt(np.mean((sim.x[1:] - rec.x[1:]) ** 2, axis=0))
    sd = np.std(rec.x, axis=0)
    return float(np.mean(e / np.where(sd > 0, sd, 1.0))), "ok"


def fit_tool(
    tool: str, host: KSINDYc, rec: Trajectory, seed: int
) -> tuple[NDArray, dict[str, Any]]:
    """Fit ``tool`` over the λ grid on the training record; its chosen coefficients.

    Returns the physical coefficients (our column order) and the chosen sweep record
    (``lambda``, ``n_active``, ``train_error``, ``status``).
    """
    scale = derivative_scale(rec)
    xs = rec.x / scale
    library = tool_library(tool, host, scale, rec.t, seed)
    norm = target_norm(tool, library, xs, rec.t)
    plant = host.plant
    names = [*plant.state_names, *plant.input_names]
    fitted: dict[bytes, tuple[NDArray, float, str]] = {}
    sweep = []
    for lam in lambda_grid():
        model = make_model(tool, float(lam) * norm, library)
        np.random.seed(seed)  # noqa: NPY002  (the bags, as the windows above)
        with warnings.catch_warnings():
            # "eliminated all coefficients" etc. are sweep outcomes here
            warnings.simplefilter("ignore")
            model.fit(xs, t=rec.t, u=rec.u, feature_names=names)
        check_order(host, model)
        coef = physical_coef(model, scale)
        key = coef.tobytes()
        if key not in fitted:
            fitted[key] = (coef, *train_error(with_coef(host, coef), rec))
        _, err, status = fitted[key]
        sweep.append(
            {
                "lambda": float(lam),
                "n_active": int(np.count_nonzero(coef)),
                "train_error": err,
                "status": status,
                "_key": key,
            }
        )
    chosen = choose(sweep, float(host.parsimony))
    return fitted[chosen["_key"]][0], {k: v for k, v in chosen.items() if k != "_key"}


# ---------------------------------------------------------------- one cell


def hold(jd: Any) -> dict[str, Any]:
    """The score of an empty model: its free run holds the test record's first state."""
    y = np.repeat(jd.split.test.y[:1], jd.split.test.n_samples, axis=0)
    sc = evaluate(jd.truth_test.y, y, jd.split.test_mask, n_warmup=1)
    return {"status": "ok", "rmse": sc["rmse"], "fit": sc["fit_percent"]}


def _fit_ours(p: Any, seed: int, jd: Any) -> tuple[KSINDYc | None, dict[str, Any]]:
    est = nlsysid.methods.get(OURS, plant=p)
    if "random_state" in est.get_params():
        est.set_params(random_state=fit_seed(seed))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, wall, cpu = clock(est.fit, jd.split.train, jd.split.train_mask)
    except IdentificationError as err:
        return None, {"status": "error", "error": f"{type(err).__name__}: {err}"[:200]}
    row = {"wall_s": wall, "cpu_s": cpu, "lambda": float(est.lambda_)}
    return est, {**row, **score_free_run(est, jd)}


def _host(p: Any, ours: KSINDYc | None, jd: Any) -> KSINDYc:
    """Our fitted estimator, whose free run scores every model.

    Where ours failed, a one-λ kSINDYc fit on the smoothed states (its ``smoothed_fd``):
    the free run, its bounds and scales depend on the plant and the training states only,
    so they are those ours would have used.
    """
    if ours is not None:
        return ours
    host = KSINDYc(plant=p, threshold=1.0, differentiation="smoothed_fd")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return host.fit(jd.split.train, jd.split.train_mask)


def run_cell(
    plant: str, snr: float, seed: int, tools: Sequence[str]
) -> list[dict[str, Any]]:
    """Ours and every pysindy tool on one (plant, SNR, seed) cell (never raises)."""
    p = nlsysid.plants.get(plant)
    jd = job_data(
        p, PRBS(), "holdout", seed, partial(add_measurement_noise, snr_db=snr)
    )
    if not np.all(jd.split.train_mask):
        raise ValueError("this benchmark needs a whole training record (holdout)")
    base = {"plant": plant, "snr": snr, "seed": seed}
    ours, row = _fit_ours(p, seed, jd)
    rows = [{**base, "tool": HOLD, **hold(jd)}, {**base, "tool": OURS, **row}]
    try:
        host = _host(p, ours, jd)
    except IdentificationError as err:
        msg = f"no free run to score with: {err}"[:200]
        return rows + [
            {**base, "tool": t, "status": "error", "error": msg} for t in tools
        ]
    rec = jd.split.train
    for tool in tools:
        try:
            with one_blas_thread():
                (coef, chosen), wall, cpu = clock(
                    fit_tool, tool, host, rec, fit_seed(seed) % 2**32
                )
            row = {"wall_s": wall, "cpu_s": cpu, "lambda": chosen["lambda"]}
            row.update(score_free_run(with_coef(host, coef), jd))
        except Exception as err:  # a failing peer is a result, named in the row
            row = {"status": "error", "error": f"{type(err).__name__}: {err}"[:200]}
        rows.append({**base, "tool": tool, **row})
    return rows


# ---------------------------------------------------------------- the report


def _cell(rows: list[dict[str, Any]], plant: str, snr: float, tool: str) -> list[dict]:
    return [r for r in rows if (r["plant"], r["snr"], r["tool"]) == (plant, snr, tool)]


def _median_rmse(rs: list[dict[str, Any]]) -> float:
    """Median test RMSE over the seeds; a diverged or failed fit counts as infinite."""
    return statistics.median(r.get("rmse", math.inf) for r in rs) if rs else math.nan


def _median_time(rs: list[dict[str, Any]], key: str) -> float:
    v = [r[key] for r in rs if key in r]  # the fits that ran to the end
    return statistics.median(v) if v else math.nan


def _winner(med: dict[str, float], held: float) -> tuple[str | None, list[str]]:
    """The contender with the lowest median RMSE below ``held`` (the empty model's),
    and those within 1 % of it."""
    finite = {t: v for t, v in med.items() if math.isfinite(v) and not v >= held}
    if not finite:
        return None, []
    best = min(finite, key=lambda t: finite[t])
    return best, [
        t for t, v in finite.items() if t != best and v <= 1.01 * finite[best]
    ]


def _cost(rs: list[dict[str, Any]]) -> str:
    """``wall / CPU (diverged/errors/empty)`` of one contender's fits in a row."""
    div = sum(r["status"] == "diverged" for r in rs)
    err = sum(r["status"] == "error" for r in rs)
    empty = sum(r.get("complexity") == 0 for r in rs)
    wall, cpu = _median_time(rs, "wall_s"), _median_time(rs, "cpu_s")
    times = "-" if math.isnan(wall) else f"{wall:.2g} / {cpu:.2g}"
    return f"{times} ({div}/{err}/{empty})"


def summarise(rows: list[dict[str, Any]], snrs: Sequence[float]) -> str:
    """Median test RMSE and fit time per plant x SNR, failures, the winner per row and
    overall."""
    names = [OURS, *[t for t in TOOLS if any(r["tool"] == t for r in rows)]]
    plants = [p for p in PLANTS if any(r["plant"] == p for r in rows)]
    rmse_rows, time_rows, meds = [], [], []
    for snr in snrs:
        for p in plants:
            cells = {t: _cell(rows, p, snr, t) for t in names}
            if not cells[OURS]:
                continue
            med = {t: _median_rmse(cells[t]) for t in names}
            held = _median_rmse(_cell(rows, p, snr, HOLD))
            best, ties = _winner(med, held)
            win = "none better than the held state" if best is None else best
            if ties:
                win += f" (within 1 %: {', '.join(ties)})"
            meds.append({**med, HOLD: held})
            rmse_rows.append(
                [
                    p,
                    f"{snr:g}",
                    len(cells[OURS]),
                    f"{held:.3g}",
                    *[f"{med[t]:.3g}" for t in names],
                    win,
                ]
            )
            time_rows.append([p, f"{snr:g}", *[_cost(cells[t]) for t in names]])
    out = [
        "Contenders: " + "; ".join(f"`{t}` {LABELS[t]}" for t in names) + ".",
        "",
        "Median test RMSE over the seeds (first output, in its units; inf: the median "
        "fit diverged or failed), against the empty model's (`hold`: the first test "
        "state held), and the contender with the lowest of those below it:",
        "",
        *md_table(["plant", "SNR [dB]", "seeds", HOLD, *names, "winner"], rmse_rows),
        "",
        "Median fit time, wall / CPU [s] (λ selection included; '-': no fit ran to the "
        "end), and (diverged / errors / empty models) over the seeds:",
        "",
        *md_table(["plant", "SNR [dB]", *names], time_rows),
        "",
    ]
    return "\n".join(out + _verdict(rows, names, meds))


def _verdict(
    rows: list[dict[str, Any]], names: list[str], meds: list[dict[str, float]]
) -> list[str]:
    """The overall lines: rows won, each tool against ours, pysindy's best tool."""
    wins = dict.fromkeys(names, 0)
    for med in meds:
        best = _winner({t: med[t] for t in names}, med[HOLD])[0]
        if best is not None:
            wins[best] += 1
    n_won = sum(wins.values())
    lines = [
        "Rows won (lowest median RMSE): "
        + ", ".join(f"`{t}` {wins[t]}" for t in names)
        + f", of {len(meds)} rows ({len(meds) - n_won} where no median beats `hold`)."
    ]
    beats = {t: sum(m[t] < m[OURS] for m in meds) for t in names[1:]}
    for t in names[1:]:
        both = [m[t] / m[OURS] for m in meds if math.isfinite(m[t] + m[OURS])]
        geo = (
            f"; where both are finite ({len(both)} rows) its median RMSE is "
            f"{math.exp(statistics.fmean(math.log(v) for v in both)):.2g}x ours "
            "(geometric mean)"
            if both and min(both) > 0
            else ""
        )
        lines.append(
            f"`{t}` has a lower median RMSE than ours in {beats[t]} of {len(meds)} "
            f"rows{geo}."
        )
    if len(names) > 1:
        best = max(names[1:], key=lambda t: (wins[t], beats[t]))
        cpu = {
            t: _median_time([r for r in rows if r["tool"] == t], "cpu_s")
            for t in (OURS, best)
        }
        lines.append(
            f"pysindy's best noise tool on these records: `{best}` ({wins[best]} rows "
            f"won, lower than ours in {beats[best]} of {len(meds)}); median fit CPU "
            f"time over all its fits {cpu[best]:.2g} s against ours {cpu[OURS]:.2g} s."
        )
    for t in names:
        errs = [r["error"][:60] for r in rows if r["tool"] == t and "error" in r]
        if errs:
            kinds = "; ".join(
                f"`{e}...` ({errs.count(e)})" for e in dict.fromkeys(errs)
            )
            lines.append(f"Errors of `{t}`: {kinds}.")
    top = max(wins.values())
    leaders = [f"`{t}` ({LABELS[t]})" for t in names if wins[t] == top]
    lines.append(
        f"**Overall winner: {' and '.join(leaders)}**, lowest median RMSE in {top} of "
        f"{len(meds)} rows."
    )
    return lines


def main(argv: list[str] | None = None) -> None:
    """Run the cells in parallel, print the section and write it to RESULTS.md."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--snr", type=float, nargs="+", default=[30.0, 20.0])
    ap.add_argument("--plants", nargs="+", default=list(PLANTS))
    ap.add_argument("--tools", nargs="+", default=list(TOOLS), choices=TOOLS)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", type=Path, help="write the rows here")
    ap.add_argument("--no-write", action="store_true", help="do not touch RESULTS.md")
    args = ap.parse_args(argv)
    session = Session()
    cells = [
        (p, s, k) for s in args.snr for p in args.plants for k in range(args.seeds)
    ]
    with ProcessPoolExecutor(args.jobs) as pool:
        futs = [pool.submit(run_cell, *c, args.tools) for c in cells]
        rows = [r for f in futs for r in f.result()]
    session.stop()
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1, default=str))
    text = summarise(rows, args.snr)
    text += (
        f"\n\n{len(cells)} cells ({len(rows)} fits) in {session.total:.0f} s wall, "
        f"{args.jobs} workers, load {session.load0:.1f} -> {session.load1:.1f} (2 "
        "cores shared: wall times provisional)."
    )
    print(text)
    if not args.no_write:
        write_section(
            "peers_sindy_noise",
            "Peers side by side: pysindy's noise tools against kSINDYc",
            text,
            COMMAND,
        )


if __name__ == "__main__":
    main()
