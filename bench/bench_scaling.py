"""Scaling runs: fit and free-run simulation time against the number of training samples N
(writes bench/RESULTS.md, section "scaling", and bench/figures/scaling.png).

Methods, all on one record of one plant:

* our kSINDYc (``KSINDYc``, default settings: the coarse 11 + fine 8 λ sweep, each
  distinct support scored by a free run over the training record's first
  ``select_samples`` = 1e5 samples (the regression uses all N), segment ends "auto");
* our SINDYc (``SINDYc(degree=2)``, the same pipeline on a polynomial library);
* both again with λ fixed (no sweep; ``threshold`` and ``drop_endpoints`` set to what the
  default fit chose at the largest N it ran, a λ at the grid's end moved one coarse step
  inward so that the model does not empty at another N; ``max_seconds`` raised so that a
  long free run is not cut by the wall-clock safety net): the cost of one regression plus
  one training free run, the part of a fit that can be timed at N = 1e6 within the time
  limits;
* plain pysindy 2.1.0 as its documentation shows it: ``ps.SINDy(feature_library=
  ps.PolynomialLibrary(degree=2))`` (default ``STLSQ(threshold=0.1)``, default
  ``FiniteDifference``), ``fit(x, t=dt, u=u)``, ``simulate(x0, t, u=u)`` with the input as
  an array (pysindy interpolates it cubically and returns N - 1 rows; anchors.md §2.2);
* our NL2SQ (``NL2SQ(random_state=0)``: Levenberg–Marquardt with forward sensitivities from
  a seeded start 30 % off), fit up to N = 1e5.

**Plant: the bioreactor.** Two states and one input (the cheapest right-hand side of the
five), a PRBS clock of 50 samples (1 h at dt = 0.02 h; the CSTR switches every 25 samples,
which doubles the number of integration segments per sample), every method fits and free-
runs it (plain pysindy's threshold 0.1 zeroes the CSTR's concentration equation, whose
state is of order 0.1 mol/l, and its free run blows up; the bioreactor's states are of
order 1 and its pysindy model simulates). One PRBS record of ``max(N)`` samples is
simulated once (``simulate_excitation`` with ``horizon = (N_max - 1) dt``) and every N uses
its first N samples (the whole prefix is training data). Our free runs and derivatives
cost per input segment (one initial-value problem per constant-input interval), so the
record's seed is the first whose every prefix holds within 15 % of the expected number of
segments (seed 0's first 1000 samples hold 3 where 10.5 are expected, which would make
the small sizes look cheap); the choice reads the input only, never a timing. The record starts at the plant's
initial state, which lies on the invariant line ``X + Yxs S = Yxs Sin`` (the record stays
on it): this affects which terms are selected, not what a sample costs.

**Simulation.** Every method's free run is timed with one model per method, the one
fitted at ``N_REF`` = 1e4 samples, over the first N samples of the record: only N
changes, not the model (a sparser or stiffer model would change the cost per sample).
Our SINDy models and NL2SQ are simulated with ``max_seconds`` = 600 s. NL2SQ's default is
20 s; kSINDYc and SINDYc had the same default until this benchmark showed that it cut
healthy free runs of 1e6 samples, and now have none (their evaluation budget bounds every
run).

**Repeats.** A call under 1 s is run 3 times and the fastest kept (timeit practice:
the noise of a shared machine only adds time).

**Limits.** A run is started only when its predicted wall time (from the nearest smaller N
measured, grown with the measured exponent, at least 1) stays under its cap (fit: 180 s,
NL2SQ's fit 300 s so that its required N = 1e5 runs; pysindy's ``simulate``: 60 s; our
simulations: 120 s) and under what is left of the time
budget; otherwise the table says "not run" with the prediction. Predictions are never
reported as measurements. The decades (1e3 ... 1e6) run first, the intermediate sizes
(3e3, 3e4, 3e5) after, while the budget lasts. Above the SINDy fits' selection window
(1e5) that growth law overstates a default fit (the λ sweep stops growing there): a
default fit it ruled out is tried again after the fixed-λ fits, predicted as
``t(window) + t_fixed(N) - t_fixed(window)``.

**Growth exponent.** The least-squares slope of log(time) against log(N) over the sizes
measured (status ok), and over the upper half of them (N at or above the geometric middle
of the measured range, at least the two largest; where fixed overheads matter less). The verdict "grows no worse
than linearly" uses the upper-half slope of the CPU time (less sensitive than wall time to
other processes on the shared machine): slope <= 1.1 counts as linear within the timing
noise.

Run: ``python -m bench.bench_scaling`` (about 12 minutes on two cores);
``--quick`` for a smoke run (small sizes; prints, writes neither RESULTS.md nor
bench/figures/, only a figure in the temporary directory).
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pysindy as ps

import nlsysid
from bench.harness import FIGURES, Session, clock, load, write_section
from nlsysid.data import Trajectory
from nlsysid.signals import PRBS
from nlsysid.simulate import simulate_excitation, time_grid

COMMAND = "python -m bench.bench_scaling"
FIGURE = FIGURES / "scaling.png"
PLANT = "bioreactor"
#: the required sizes (run first) and the intermediate ones (while the budget lasts)
DECADES = (1_000, 10_000, 100_000, 1_000_000)
INTERMEDIATE = (3_000, 30_000, 300_000)
#: pysindy's simulate is slow: also time it below 1e3 so that it has a slope
PS_SIM_EXTRA = (100, 300)
#: NL2SQ fits up to this size
NL2SQ_MAX = 100_000
#: the simulations use the models fitted at this size
N_REF = 10_000
#: per-call caps on the predicted wall time [s]
FIT_CAP = 180.0
#: NL2SQ's fit at 1e5 is required by the plan and takes about 2-3 minutes
NL2SQ_FIT_CAP = 300.0
PS_SIM_CAP = 60.0
SIM_CAP = 120.0
#: default budget of the measurements [s] (record generation and warm-up not included)
BUDGET = 660.0
#: upper-half slope below which growth counts as linear within the timing noise
LINEAR = 1.1
#: our simulations: a cap that never cuts a healthy run in this benchmark
SIM_MAX_SECONDS = 600.0
#: calls faster than this are repeated (REPEATS in all) and the fastest is kept
REPEAT_BELOW = 1.0
#: pysindy's fit stays within seconds and is the noisiest (LAPACK on its default threads):
#: always the fastest of REPEATS, so that no size's single call bends its slope
PS_FIT_REPEAT_BELOW = 10.0
REPEATS = 3
#: the record's seed: the first whose every prefix holds this close (relative) to the
#: expected number of input segments
SEGMENT_TOLERANCE = 0.15

QUICK = {
    "decades": (300, 1_000, 3_000),
    "intermediate": (),
    "ps_sim_extra": (50, 100),
    "n_ref": 1_000,
    "budget": 150.0,
}


@dataclass
class Row:
    """One timed (or skipped) call."""

    n: int
    wall: float = math.nan
    cpu: float = math.nan
    status: str = "not run"
    note: str = ""
    load: float = math.nan
    rss_mb: float = math.nan


def reset_peak_rss() -> bool:
    """Reset the kernel's peak-RSS counter of this process (Linux >= 4.0)."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        return False
    return True


def peak_rss_mb() -> float:
    """Peak resident memory since the last reset (else since the start) [MB]."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    # ru_maxrss is in KiB on Linux: the process's peak so far
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def slope(rows: dict[int, Row], key: str = "cpu", upper: bool = False) -> float:
    """Least-squares slope of log(time) vs log(N) over the ok rows (NaN below 2 points)."""
    pts = sorted(
        (n, getattr(r, key))
        for n, r in rows.items()
        if r.status == "ok" and getattr(r, key) > 0
    )
    if upper:
        keep = set(sizes_used(rows, upper=True))
        pts = [p for p in pts if p[0] in keep]
    if len(pts) < 2:
        return math.nan
    n, t = np.array(pts, dtype=float).T
    return float(np.polyfit(np.log(n), np.log(t), 1)[0])


def sizes_used(rows: dict[int, Row], upper: bool = False) -> list[int]:
    ns = sorted(n for n, r in rows.items() if r.status == "ok" and r.cpu > 0)
    if upper and len(ns) >= 2:
        mid = math.sqrt(ns[0] * ns[-1])
        # at least the two largest (three sizes can leave one above the middle)
        ns = [n for i, n in enumerate(ns) if n >= mid * (1 - 1e-9) or i >= len(ns) - 2]
    return ns


class Bench:
    """Runs timed calls within per-call caps and a total budget; keeps every row."""

    def __init__(self, budget: float) -> None:
        self.budget = budget
        self.t0 = time.perf_counter()
        self.rows: dict[str, dict[int, Row]] = {}

    def left(self) -> float:
        return self.budget - (time.perf_counter() - self.t0)

    def predict(self, key: str, n: int) -> float | None:
        """Wall time from the nearest smaller measured N, grown as N^max(1, slope)."""
        done = {m: r for m, r in self.rows.get(key, {}).items() if np.isfinite(r.wall)}
        below = [m for m in done if m < n]
        if not below:
            return None
        m = max(below)
        s = slope(done, "wall") if len(done) >= 2 else 1.0
        s = min(max(s if np.isfinite(s) else 1.0, 1.0), 2.0)
        return done[m].wall * (n / m) ** s

    def attempt(
        self,
        key: str,
        n: int,
        cap: float,
        fn: Callable[[], tuple[Any, ...]],
        repeat_below: float = REPEAT_BELOW,
        predicted: float | None = None,
    ) -> Row:
        """Run ``fn() -> (wall, cpu, status, note)`` unless predicted too slow.

        ``predicted`` replaces the growth-law prediction (a model that knows more)."""
        rows = self.rows.setdefault(key, {})
        if n in rows:
            return rows[n]
        pred = self.predict(key, n) if predicted is None else predicted
        left = self.left()
        if pred is not None and pred > cap:
            row = Row(n, note=f"not run: predicted {pred:.0f} s > cap {cap:.0f} s")
        elif pred is not None and pred > left:
            row = Row(
                n, note=f"not run: predicted {pred:.0f} s > budget left {left:.0f} s"
            )
        elif left <= 0:
            row = Row(n, note="not run: budget spent")
        else:
            reset_peak_rss()
            wall, cpu, status, note = fn()
            if status == "ok" and wall < repeat_below:
                # short calls are noisy on a shared machine: the fastest of REPEATS
                for _ in range(REPEATS - 1):
                    w2, c2, s2, n2 = fn()
                    if s2 == "ok" and w2 < wall:
                        wall, cpu, note = w2, c2, n2
                note = (
                    f"{note}; fastest of {REPEATS}" if note else f"fastest of {REPEATS}"
                )
            row = Row(n, wall, cpu, status, note, load(), peak_rss_mb())
        rows[n] = row
        shown = "-" if not np.isfinite(row.wall) else f"{row.wall:.3f} s"
        print(
            f"{key:16s} N={n:>8d} {shown:>10s} {row.status:8s} {row.note}", flush=True
        )
        return row


# ---------------------------------------------------------------------- the calls


def free_runs(model: Any) -> list[str]:
    """Status of each free run of a fitted model's λ sweep (one per distinct support)."""
    runs: dict[tuple, str] = {}
    for r in model.sweep_:
        runs[(r["segment_ends"], r["n_active"], r["train_error"])] = r["status"]
    return list(runs.values())


def sweep_note(model: Any) -> str:
    """λ, active terms and the free runs of the sweep (distinct supports scored)."""
    st = free_runs(model)
    return (
        f"λ = {model.lambda_:.3g} ({model.segment_ends_}), {model.complexity()} terms, "
        f"{len(st)} free runs ({st.count('pruned')} pruned, "
        f"{st.count('diverged')} diverged)"
    )


def fit_ours(
    plant: Any, rec: Trajectory, n: int, method: str, models: dict, **kw: Any
) -> tuple[float, float, str, str]:
    model = nlsysid.methods.get(method, plant=plant, **kw)
    _, wall, cpu = clock(lambda: model.fit(rec[:n]))
    models[n] = model
    if method == "nl2sq":
        err = max(
            abs(v / plant.params[k] - 1.0) for k, v in model.params_.items()
        )  # distance from the true values (the record is noise-free)
        note = f"{model.n_ode_solves_} ODE solves, max rel. parameter error {err:.1e}"
    else:
        note = (
            sweep_note(model)
            if kw.get("threshold") is None
            else (
                f"{model.complexity()} terms, training free run {model.train_status_}"
            )
        )
    status = "ok"
    if method != "nl2sq" and model.complexity() == 0:
        # an empty model free-runs as a constant: not the cost of a real fit
        status = "empty"
        note += " (empty model: excluded from the slopes)"
    if getattr(model, "train_status_", "ok") == "diverged":
        note += "; chosen model's training free run diverged"
    return wall, cpu, status, note


def sim_ours(model: Any, rec: Trajectory, n: int) -> tuple[float, float, str, str]:
    sim, wall, cpu = clock(lambda: model.simulate(rec[:n]))
    status = sim.meta["status"]
    note = "" if status == "ok" else f"free run {status}: time of a run cut short"
    return wall, cpu, status, note


def fit_pysindy(
    rec: Trajectory, n: int, dt: float, models: dict
) -> tuple[float, float, str, str]:
    x, u = rec.x[:n], rec.u[:n]
    model = ps.SINDy(feature_library=ps.PolynomialLibrary(degree=2))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _, wall, cpu = clock(lambda: model.fit(x, t=dt, u=u))
    models[n] = model
    return wall, cpu, "ok", f"{model.complexity} nonzero coefficients"


def sim_pysindy(model: Any, rec: Trajectory, n: int) -> tuple[float, float, str, str]:
    t, u = rec.t[:n], rec.u[:n]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "the last time point is dropped"
        try:
            xs, wall, cpu = clock(lambda: model.simulate(rec.x[0], t, u=u))
        except ValueError as err:  # non-finite state inside predict: a blow-up
            return math.nan, math.nan, "diverged", f"raised {str(err)[:60]}"
    ok = xs.shape[0] == n - 1 and bool(np.all(np.isfinite(xs)))
    note = f"{xs.shape[0]} rows ({1e3 * wall / n:.1f} ms per sample)"
    return wall, cpu, "ok" if ok else "diverged", note


def segment_counts(u: np.ndarray, sizes: list[int]) -> dict[int, int]:
    """Input segments (intervals of constant u) of each prefix ``u[:n]``."""
    switches = np.concatenate([[0], np.cumsum(np.any(np.diff(u, axis=0) != 0, axis=1))])
    return {n: int(switches[n - 1]) + 1 for n in sizes}


def choose_seed(plant: Any, sizes: list[int]) -> tuple[int, dict[int, int]]:
    """The first seed whose PRBS prefixes hold about the expected number of segments.

    Our free runs and derivatives cost per input segment (one initial-value problem per
    constant-input interval), so a prefix with few switches by chance would look cheap
    (seed 0: 3 segments in its first 1000 samples where about 10.5 are expected) and
    bend the slope. The choice reads the input only, never a timing.
    """
    t = time_grid(plant, (max(sizes) - 1) * plant.dt, None)
    clock_samples = round(plant.prbs_period / plant.dt)
    for seed in range(100):
        u = PRBS().sample(t, plant=plant, rng=np.random.default_rng(seed))
        counts = segment_counts(u, sizes)
        # each clock interval after the first switches with probability 1/2
        expect = {n: 1 + 0.5 * (math.ceil(n / clock_samples) - 1) for n in sizes}
        if all(abs(counts[n] / expect[n] - 1) <= SEGMENT_TOLERANCE for n in sizes):
            return seed, counts
    raise RuntimeError("no seed below 100 gives evenly switching prefixes")


# ---------------------------------------------------------------------- report


def fmt(r: Row) -> str:
    if r.status == "not run":
        return "not run"
    s = f"{r.wall:.3g} ({r.cpu:.3g})"
    return s if r.status == "ok" else f"{s} {r.status}"


#: method label -> (fit key, fixed-λ fit key or None, simulate key)
METHODS = {
    "kSINDYc": ("ksindyc.fit", "ksindyc_fixed.fit", "ksindyc.sim"),
    "SINDYc-2": ("sindyc.fit", "sindyc_fixed.fit", "sindyc.sim"),
    "pysindy 2.1.0": ("pysindy.fit", None, "pysindy.sim"),
    "NL2SQ": ("nl2sq.fit", None, "nl2sq.sim"),
}


def method_table(bench: Bench, label: str, u: np.ndarray) -> list[str]:
    fk, xk, sk = METHODS[label]
    fits, fixed, sims = (bench.rows.get(k, {}) if k else {} for k in (fk, xk, sk))
    ns = sorted(set(fits) | set(fixed) | set(sims))
    segs = segment_counts(u, ns)
    head = "| N | input segments | fit s, wall (CPU) |"
    sep = "|---|---|---|"
    if xk:
        head += " fit s, fixed λ, wall (CPU) |"
        sep += "---|"
    head += " simulate s, wall (CPU) | load (1 min) | peak RSS MB | notes |"
    sep += "---|---|---|---|"
    lines = [f"**{label}**", "", head, sep]
    for n in ns:
        rs = [fits.get(n, Row(n))]
        if xk:
            rs.append(fixed.get(n, Row(n)))
        rs.append(sims.get(n, Row(n)))
        loads = [r.load for r in rs if np.isfinite(r.load)]
        rss = [r.rss_mb for r in rs if np.isfinite(r.rss_mb)]
        notes = []
        for tag, r, present in zip(
            ("fit", "fixed λ", "simulate") if xk else ("fit", "simulate"),
            rs,
            (n in fits, n in fixed, n in sims) if xk else (n in fits, n in sims),
            strict=True,
        ):
            if present and r.note:
                notes.append(f"{tag}: {r.note}")
            elif not present:
                notes.append(f"{tag}: size not in its plan")
        cells = " | ".join(fmt(r) for r in rs)
        load = f"{max(loads):.1f}" if loads else "-"
        peak = f"{max(rss):.0f}" if rss else "-"
        lines.append(
            f"| {n:.0e} | {segs[n]} | {cells} | {load} | {peak} | {'; '.join(notes)} |"
        )
    return lines


def exponent_rows(bench: Bench) -> list[str]:
    lines = [
        "| method | quantity | slope, all sizes (CPU) | slope, upper half (CPU) | "
        "slope, upper half (wall) | sizes (upper half) | no worse than linear? |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, (fk, xk, sk) in METHODS.items():
        for what, key in (("fit", fk), ("fit, fixed λ", xk), ("simulate", sk)):
            if key is None:
                continue
            rows = bench.rows.get(key, {})
            s_all = slope(rows, "cpu")
            s_up = slope(rows, "cpu", upper=True)
            s_upw = slope(rows, "wall", upper=True)
            up = sizes_used(rows, upper=True)
            if not np.isfinite(s_up):
                verdict = "not determined (fewer than 2 sizes)"
            elif s_up <= LINEAR:
                verdict = "yes"
            else:
                verdict = f"**no** (N^{s_up:.2f})"
            span = f"{up[0]:.0e} ... {up[-1]:.0e} ({len(up)})" if up else "-"
            lines.append(
                f"| {label} | {what} | {s_all:.2f} | {s_up:.2f} | {s_upw:.2f} | "
                f"{span} | {verdict} |"
            )
    return lines


def fmt_slope(s: float) -> str:
    return f"{s:.2f}" if np.isfinite(s) else "n/a"


def plot(bench: Bench, path: Path = FIGURE) -> None:
    """Log-log CPU time against N: fit (left) and free-run simulation (right)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 6.2))
    style = {
        "ksindyc": ("kSINDYc", "o", "C0"),
        "sindyc": ("SINDYc-2", "s", "C1"),
        "pysindy": ("pysindy 2.1.0", "^", "C2"),
        "nl2sq": ("NL2SQ", "d", "C3"),
    }
    panels = (
        (axes[0], ("fit", "_fixed.fit"), "training samples N", "fit"),
        (axes[1], ("sim",), "simulated samples N", "free-run simulation"),
    )
    all_n: list[float] = []
    for ax, kinds, xlabel, title in panels:
        for m, (label, marker, color) in style.items():
            for kind in kinds:
                key = f"{m}{kind}" if kind.startswith("_") else f"{m}.{kind}"
                rows = bench.rows.get(key, {})
                bad = [(n, r.cpu) for n, r in rows.items() if r.status == "empty"]
                if bad:
                    ax.loglog(
                        *np.array(bad).T,
                        marker="x",
                        ms=9,
                        ls="none",
                        color=color,
                        label=f"{label}{' (λ sweep)' if kind == 'fit' else ''}: fit "
                        "returned an empty model (excluded)",
                    )
                pts = sorted((n, r.cpu) for n, r in rows.items() if r.status == "ok")
                if not pts:
                    continue
                n, t = np.array(pts).T
                all_n += list(n)
                fixed = kind.startswith("_")
                extra = (
                    ", fixed λ"
                    if fixed
                    else (
                        " (λ sweep)"
                        if kind == "fit" and m in ("ksindyc", "sindyc")
                        else ""
                    )
                )
                ax.loglog(
                    n,
                    t,
                    marker=marker,
                    color=color,
                    ls="--" if fixed else "-",
                    mfc="none" if fixed else color,
                    label=f"{label}{extra}: slope {fmt_slope(slope(rows))}, "
                    f"upper half {fmt_slope(slope(rows, upper=True))}",
                )
        ax.set_xlabel(xlabel)
        ax.set_ylabel("CPU time [s]")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
    if all_n:
        ref = np.array([min(all_n), max(all_n)])
        for ax in axes:
            ax.loglog(
                ref, 1e-4 * ref / ref[0], color="0.6", ls=":", label="∝ N (guide)"
            )
    for ax in axes:  # below the axes: the lines rise across the whole panel
        ax.legend(fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.16))
    fig.suptitle(
        f"Time against N ({PLANT} PRBS record; provisional: shared 2 cores, see "
        "RESULTS.md for wall times)",
        fontsize=10,
    )
    fig.tight_layout()
    path.parent.mkdir(exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ---------------------------------------------------------------------- the plan

#: our methods and their settings (besides the plant)
OURS: dict[str, dict[str, Any]] = {
    "ksindyc": {},
    "sindyc": {"degree": 2},
    "nl2sq": {"random_state": 0},
}


def make_record(plant: Any, sizes: list[int]) -> tuple[Trajectory, int, float]:
    """The PRBS record of ``max(sizes)`` samples, its seed (:func:`choose_seed`) and the
    seconds it took to simulate."""
    n_max = sizes[-1]
    seed, seg_counts = choose_seed(plant, sizes)
    rec, t_gen, _ = clock(
        lambda: simulate_excitation(
            plant,
            PRBS(),
            rng=np.random.default_rng(seed),
            horizon=(n_max - 1) * plant.dt,
        )
    )
    if segment_counts(rec.u, sizes) != seg_counts:  # the same draw as the seed check
        raise RuntimeError(
            "the record's input differs from the one the seed was chosen on"
        )
    print(f"record: {rec.n_samples} samples (seed {seed}) in {t_gen:.1f} s", flush=True)
    return rec, seed, t_gen


def warm_up(plant: Any, rec: Trajectory) -> None:
    """Imports and first-call caches of every method, untimed."""
    w = rec[:500]
    nlsysid.methods.get("ksindyc", plant=plant).fit(w).simulate(w)
    nlsysid.methods.get("sindyc", plant=plant, degree=2).fit(w)
    nlsysid.methods.get("nl2sq", plant=plant, random_state=0).fit(w)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        wm = ps.SINDy(feature_library=ps.PolynomialLibrary(degree=2))
        wm.fit(w.x, t=plant.dt, u=w.u)
        wm.simulate(w.x[0], w.t[:20], u=w.u[:20])


class Plan:
    """The calls of one scaling run on one record: fits, fixed-λ fits, free runs."""

    def __init__(self, plant: Any, rec: Trajectory, bench: Bench, n_ref: int) -> None:
        self.plant, self.rec, self.bench, self.n_ref = plant, rec, bench, n_ref
        self.models: dict[str, dict[int, Any]] = {
            k: {} for k in ("ksindyc", "sindyc", "nl2sq", "pysindy")
        }
        self.fixed_cfg: dict[str, dict[str, Any]] = {}

    def fits(self, n: int) -> None:
        plant, rec, models = self.plant, self.rec, self.models
        self.bench.attempt(
            "pysindy.fit",
            n,
            FIT_CAP,
            lambda: fit_pysindy(rec, n, plant.dt, models["pysindy"]),
            repeat_below=PS_FIT_REPEAT_BELOW,
        )
        for m, kw in OURS.items():
            if m == "nl2sq" and n > NL2SQ_MAX:
                continue
            self.bench.attempt(
                f"{m}.fit",
                n,
                NL2SQ_FIT_CAP if m == "nl2sq" else FIT_CAP,
                lambda m=m, kw=kw: fit_ours(plant, rec, n, m, models[m], **kw),
            )

    def ref_model(self, m: str) -> Any:
        """The model of method ``m`` the free runs time (fitted at or below ``n_ref``)."""
        got = self.models[m]
        if not got:
            return None
        below = [k for k in got if k <= self.n_ref]
        model = got[max(below) if below else min(got)]
        if m != "pysindy":
            model.set_params(max_seconds=SIM_MAX_SECONDS)
        return model

    def sims(self, n: int, extra: tuple[int, ...] = ()) -> None:
        rec = self.rec
        for m in ("ksindyc", "sindyc", "nl2sq"):
            if m == "nl2sq" and n > NL2SQ_MAX:
                continue
            model = self.ref_model(m)
            if model is not None:
                self.bench.attempt(
                    f"{m}.sim", n, SIM_CAP, lambda mo=model: sim_ours(mo, rec, n)
                )
        model = self.ref_model("pysindy")
        if model is not None:
            for k in (*extra, n):
                self.bench.attempt(
                    "pysindy.sim", k, PS_SIM_CAP, lambda k=k: sim_pysindy(model, rec, k)
                )

    def fixed_settings(self, m: str) -> dict[str, Any] | None:
        """λ and segment ends of the fixed-λ fits of ``m``, from the largest N whose
        default fit gave a real model (None before there is one)."""
        if m not in self.fixed_cfg:
            fitted = self.bench.rows.get(f"{m}.fit", {})
            got = {
                k: v
                for k, v in self.models[m].items()
                if fitted.get(k, Row(k)).status == "ok"
            }
            if not got:
                return None
            src = got[max(got)]
            lam = float(src.lambda_)
            if lam >= src.lambda_max * (1 - 1e-9):
                # at the grid's end (SINDYc: every λ up to 10 within the slack) a
                # slightly smaller scaled coefficient at another N empties the
                # model: one coarse grid step inward
                step = (math.log10(src.lambda_max) - math.log10(src.lambda_min)) / (
                    src.n_coarse - 1
                )
                lam = src.lambda_max / 10.0**step
            self.fixed_cfg[m] = {
                **OURS[m],
                "threshold": lam,
                "drop_endpoints": src.segment_ends_ == "dropped",
                "max_seconds": SIM_MAX_SECONDS,
                "_from": max(got),
                "_chosen": float(src.lambda_),
            }
        return self.fixed_cfg[m]

    def fixed(self, n: int) -> None:
        plant, rec = self.plant, self.rec
        for m in ("ksindyc", "sindyc"):
            cfg = self.fixed_settings(m)
            if cfg is None:
                continue
            kw = {k: v for k, v in cfg.items() if not k.startswith("_")}
            self.bench.attempt(
                f"{m}_fixed.fit",
                n,
                FIT_CAP,
                lambda m=m, kw=kw: fit_ours(plant, rec, n, m, {}, **kw),
            )

    def above_window(self, m: str, kw: dict[str, Any], decades: tuple) -> None:
        """Default fits above the selection window that the growth law ruled out, again.

        Above ``select_samples`` (W) the λ sweep's free runs cover W samples whatever N
        is, and only the regression grows, as in the fixed-λ fit: the prediction is
        ``t(W) + t_fixed(N) - t_fixed(W)`` (the growth law extrapolated the sweep's cost
        too, an upper bound). Needs the default fit at W and both fixed-λ fits.
        """
        plant, rec, models, bench = self.plant, self.rec, self.models, self.bench
        window = nlsysid.methods.get(m, plant=plant).get_params()["select_samples"]
        rows, fixed_rows = (
            bench.rows.get(f"{m}.fit", {}),
            bench.rows.get(f"{m}_fixed.fit", {}),
        )
        base, base_fixed = rows.get(window), fixed_rows.get(window)
        if window is None or base is None or base_fixed is None:
            return
        if not (base.status == "ok" and np.isfinite(base_fixed.wall)):
            return
        for n in decades:
            row, row_fixed = rows.get(n), fixed_rows.get(n)
            if n <= window or row is None or row_fixed is None:
                continue
            if not row.note.startswith("not run: predicted") or not np.isfinite(
                row_fixed.wall
            ):
                continue
            del rows[n]
            pred = base.wall + max(row_fixed.wall - base_fixed.wall, 0.0)
            bench.attempt(
                f"{m}.fit",
                n,
                FIT_CAP,
                lambda m=m, kw=kw, n=n: fit_ours(plant, rec, n, m, models[m], **kw),
                predicted=pred,
            )

    def run(self, cfg: dict[str, Any]) -> None:
        """Every call in the plan's order: the decades first, then the intermediate
        sizes while the budget lasts."""
        decades, inter = cfg["decades"], cfg["intermediate"]
        n_max = max(*decades, *inter)
        for n in decades:  # the required sizes first
            self.fits(n)
        for i, n in enumerate(decades):
            self.sims(n, cfg["ps_sim_extra"] if i == 0 else ())
        for n in decades:
            self.fixed(n)
        for m, kw in OURS.items():
            if m != "nl2sq":
                self.above_window(m, kw, decades)
        for n in sorted(inter):  # then the intermediate sizes, while the budget lasts
            self.fits(n)
            self.sims(n)
            self.fixed(n)
        if n_max > NL2SQ_MAX:  # NL2SQ's simulate beyond its fit range, last
            for n in (k for k in decades if k > NL2SQ_MAX):
                model = self.ref_model("nl2sq")
                if model is not None:
                    self.bench.attempt(
                        "nl2sq.sim",
                        n,
                        SIM_CAP,
                        lambda mo=model, n=n: sim_ours(mo, self.rec, n),
                    )


# ---------------------------------------------------------------------- the section


def fixed_text(fixed_cfg: dict[str, dict[str, Any]]) -> str:
    """What the fixed-λ fits used, per method."""
    return "; ".join(
        f"{m}: λ = {c['threshold']:.3g}, segment ends "
        f"{'dropped' if c['drop_endpoints'] else 'kept'} (the default fit's choice at "
        f"N = {c['_from']:.0e}"
        + (
            f"; it chose λ = {c['_chosen']:.3g}, the grid's end, moved one coarse step "
            "inward so that the model does not empty at other N)"
            if c["threshold"] != c["_chosen"]
            else ")"
        )
        for m, c in fixed_cfg.items()
    )


def cap_caveat(plan: Plan, m: str, label: str) -> str | None:
    """Where one free run outlasted the default ``max_seconds`` of method ``m``."""
    bench, models = plan.bench, plan.models
    sim = bench.rows.get(f"{m}.sim", {})
    cap = nlsysid.methods.get(m, plant=plan.plant).get_params().get("max_seconds")
    slow = [
        n
        for n, r in sim.items()
        if cap is not None and r.status == "ok" and r.wall > float(cap)
    ]
    if not slow:
        return None
    n = min(slow)
    text = (
        f"- {label}: one free run over {n:.0e} samples took {sim[n].wall:.0f} s "
        "here (rtol 1e-8; the sweep's rtol 1e-6 is somewhat cheaper), beyond the "
        f"default `max_seconds = {cap:g}` s wall-clock safety net of every free run, "
        "which then stops the run as 'diverged'. "
    )
    fit_row = bench.rows.get(f"{m}.fit", {}).get(n)
    model = models[m].get(n)
    if fit_row is not None and fit_row.status != "not run" and model:
        runs = {
            (r["segment_ends"], r["n_active"], r["train_error"]): r["status"]
            for r in model.sweep_
        }
        n_div = list(runs.values()).count("diverged")
        text += (
            f"The default fit at this N ran ({fit_row.wall:.0f} s): {n_div} of "
            f"its {len(runs)} free runs stopped as 'diverged' and it returned a "
            f"{model.complexity()}-term model" + "."
        )
        fixed_row = bench.rows.get(f"{m}_fixed.fit", {}).get(n)
        if n_div and fixed_row is not None and fixed_row.status == "ok":
            text += (
                " With the cap raised, the fixed-λ fit at this N free-ran its "
                f"model to the end ({fixed_row.note.split(',')[0]}): the "
                "'diverged' runs are the cap's doing, not the models'."
            )
    else:
        text += "A default fit at this N would stop healthy λ candidates that way."
    return (
        text + " Hence `max_seconds` raised for the fixed-λ fits and the simulations."
    )


def caveats(plan: Plan) -> list[str]:
    """Where a slope mixes in a changing model, or a free run hit its time cap."""
    out = []
    for m, label in (("ksindyc", "kSINDYc"), ("sindyc", "SINDYc-2")):
        rows = plan.bench.rows.get(f"{m}_fixed.fit", {})
        terms = {
            n: int(r.note.split()[0])
            for n, r in sorted(rows.items())
            if r.status in ("ok", "empty") and r.note.split()[0].isdigit()
        }
        if len(set(terms.values())) > 1:
            out.append(
                f"- {label}, fixed λ: the same λ selects a different support at each N "
                f"({', '.join(f'{n:.0e}: {k}' for n, k in terms.items())} terms), so "
                "the model, and with it the free run's cost per sample, changes with N; "
                "its slope mixes that in."
            )
        text = cap_caveat(plan, m, label)
        if text is not None:
            out.append(text)
    return out


def report(
    plan: Plan, session: Session, seed: int, t_gen: float, n_ref: int, budget: float
) -> str:
    """The section's body: the set-up, the growth exponents and the per-method tables."""
    plant, rec, bench = plan.plant, plan.rec, plan.bench
    exps = exponent_rows(bench)
    mem_gb = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    nonlinear = [ln for ln in exps if "**no**" in ln]
    notes = caveats(plan)
    body_lines = [
        f"Plant: {PLANT} (dt = {plant.dt} h, PRBS clock {plant.prbs_period} h = "
        f"{round(plant.prbs_period / plant.dt)} samples); one PRBS record of "
        f"{rec.n_samples} samples (seed {seed}, the first whose prefixes all hold "
        f"within {100 * SEGMENT_TOLERANCE:.0f} % of the expected number of input "
        f"segments; simulated in {t_gen:.0f} s), every N its first N "
        "samples, all of them training data. Calls under 1 s: fastest of 3. "
        "Simulations: one model per method (fitted "
        f"at N = {n_ref:.0e}) free-running over the first N samples. Fixed λ: "
        f"{fixed_text(plan.fixed_cfg) or 'not run'}. Times in seconds, wall (CPU of "
        "the whole process, all "
        "threads; our fits and free runs limit BLAS to one thread, pysindy uses the "
        "default threads). Peak RSS: the process's resident peak during that N's calls "
        "(the 1e6-sample record and the imported libraries included; kernel counter "
        f"reset before each call), machine memory {mem_gb:.0f} GiB. 'not run' rows "
        "give the predicted time that ruled them "
        "out (caps: fit 180 s, NL2SQ fit 300 s, pysindy simulate 60 s, our simulations "
        "120 s, plus the "
        f"budget of {budget:.0f} s); nothing in the tables is extrapolated.",
        "",
        f"1-minute load average {session.load0:.1f} at the start, "
        f"{session.load1:.1f} at the end "
        "(2 cores; above 2, other processes shared the machine); the per-row load is the "
        "highest 1-minute load seen right after that row's calls. Provisional numbers.",
        "",
        "### Growth exponents (log time vs log N, least squares)",
        "",
        *exps,
        "",
        f"Rule: 'no worse than linear' when the upper-half slope of the CPU time is <= "
        f"{LINEAR} (timing noise on a shared machine). Upper half: the measured sizes at "
        "or above the geometric middle of the measured range (at least the two largest). "
        "Rows marked 'empty' (a fit that returned no terms) are excluded.",
        "",
        "Faster than linear: "
        + (
            "; ".join(
                f"{ln.split('|')[1].strip()} {ln.split('|')[2].strip()}"
                for ln in nonlinear
            )
            if nonlinear
            else "none"
        )
        + ".",
        "",
        *([*notes, ""] if notes else []),
        "### Per method",
        "",
    ]
    for label in METHODS:
        body_lines += [*method_table(bench, label, rec.u), ""]
    body_lines += [
        f"Figure: `bench/figures/{FIGURE.name}`. Total bench time {session.total:.0f} s "
        f"(measurements {time.perf_counter() - bench.t0:.0f} s).",
    ]
    return "\n".join(body_lines)


# ---------------------------------------------------------------------- main


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes, print only")
    ap.add_argument("--budget", type=float, default=None, help="measurement budget [s]")
    args = ap.parse_args()
    cfg = (
        QUICK
        if args.quick
        else {
            "decades": DECADES,
            "intermediate": INTERMEDIATE,
            "ps_sim_extra": PS_SIM_EXTRA,
            "n_ref": N_REF,
            "budget": BUDGET,
        }
    )
    budget = cfg["budget"] if args.budget is None else args.budget
    session = Session()
    plant = nlsysid.plants.get(PLANT)
    rec, seed, t_gen = make_record(
        plant, sorted({*cfg["decades"], *cfg["intermediate"]})
    )
    warm_up(plant, rec)
    plan = Plan(plant, rec, Bench(budget), cfg["n_ref"])
    plan.run(cfg)
    session.stop()
    body = report(plan, session, seed, t_gen, cfg["n_ref"], budget)
    print(body, flush=True)
    if args.quick:  # smoke-test the figure too, outside the repository
        tmp = Path(tempfile.gettempdir()) / "bench_scaling_quick.png"
        plot(plan.bench, tmp)
        print(f"quick mode: nothing written to RESULTS.md; figure at {tmp}")
        return
    plot(plan.bench)
    command = COMMAND if args.budget is None else f"{COMMAND} --budget {args.budget:g}"
    write_section(
        "scaling",
        "Scaling with the number of samples: fit and free-run time",
        body,
        command,
    )


if __name__ == "__main__":
    main()
