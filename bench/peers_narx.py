"""N3ARX and ARX side by side with SysIdentPy 0.9.0 (FROLS polynomial NARX, NARXNN).

Four parts, one process, same data for every method:

1. **Accuracy and time per plant x excitation at equal epochs** (holdout protocol, seed 0;
   a step is tested on another step level, a PRBS on a fresh realisation). Our N3ARX with
   its defaults (validation grid) chooses the lags and hidden width; every peer then gets
   the same lags, and NARXNN the same one-hidden-layer ReLU network (width as chosen),
   Adam, the same learning rate and batch size, and as many epochs ``E`` as our
   early-stopped training ran (``history_["epochs"]`` of the fixed-structure fit). Peers get
   the data standardised with our training statistics (their predictions are mapped
   back): neither SysIdentPy estimator scales by itself, and the three-tank input is of
   order 1e-5. SysIdentPy copies the first ``max_lag`` measured outputs into its
   predictions (anchors.md §3), so every method is scored on the same window: the test
   samples from ``max(our n_warmup_, peer max_lag)`` on.
2. **Time to quality.** NARXNN with that same recipe (lags, width, learning rate, batch,
   shuffled batches) trained for a ladder of epoch budgets ``E/4, E/2, E, 2E, 4E, 8E,
   16E``, climbing on by doubling (up to ``1024E``) while a rung costs less than
   ``CAP_RATIO`` (20) times our fixed-structure wall time and ``CAP_S`` (30 s); and
   SysIdentPy's documented recipe (docs, how-to "Create a NARX Neural Network": linear
   regressors ``Polynomial(degree=1)``, two tanh layers of 30, Adam with its default
   learning rate 0.01 and ``optim_params={"betas": (0.9, 0.999), "eps": 1e-05}``, the
   default batch of 100 unshuffled, 2000 epochs; our lags and seed), read at epochs 125,
   250, 500, 1000 and 2000 under the same cap. Each ladder is
   **one** call of SysIdentPy's own ``NARXNN.fit`` for the largest budget, its algorithm
   untouched: a wrapper around the instance's ``loss_batch`` counts batches, and at the end
   of a rung's epoch the clock is paused, the network free-runs the test record
   (``predict``) and the clock resumes. A rung's time is therefore the training seconds
   from the start of ``fit`` to that epoch plus that rung's ``predict``: what
   ``fit(epochs=k)`` + ``predict`` would take, with the same weights bit for bit (the rung
   ``E`` is checked against part 1's separate fit). Time-to-quality speed-up = time of the
   cheapest rung (either recipe) whose RMSE <= our N3ARX-fixed RMSE / our N3ARX-fixed time
   (fit + simulate); where no rung gets there it is a lower bound, the training seconds
   spent when the ladder was cut / ours. The same reading is made for our N3ARX trained
   by Levenberg-Marquardt (``solver="lm"``, same structure; its own table): the rungs
   are those above, read against the LM model's RMSE and time; and for that LM model
   fine-tuned by LM on the free-run error (``finetune_solver="lm"``, ``FT_STEPS`` = 50
   steps at most). Where the LM reading fails or holds by less than ``THIN`` (2) times
   the goal, it is repeated over ``SPREAD_SEEDS`` (5) seeds (each its own training and
   test records), and every cell states its training input's order
   of persistent excitation: a step record's input is constant (order 0), so the holdout
   test at another step level asks every black-box model for an extrapolation.
3. **A step inside the record** (not the paper's protocol): parts 1 and 2 again, with
   the same spread over seeds on every cell, on step records whose step comes at
   ``INSIDE`` (25 %) of the record (``Step(t_step_fraction=0.25)``), on the plants whose
   step changes the input, so the training input changes (the weight decay there is
   measured over seeds by ``bench/n3arx_decay.py``).
4. **Scaling**: fit and simulate time of N3ARX (Adam and LM, at most 10 steps), ARX,
   NARXNN and FROLS (lags ``LAG``; for
   the networks width 16, 10 epochs of batch 128, no validation or early stopping so that
   only the per-sample cost is timed) against the number of samples, 1e3 ... 1e5 (a
   bioreactor PRBS record simulated that long), each time the fastest of
   ``SCALING_REPEATS`` (3) runs, with the log-log slope per method. Our free-run loops
   (numba) are loaded before any clock starts (``narx_loops.warm_up``).

Run: ``.venv/bin/python bench/peers_narx.py`` (about fifteen minutes on two cores; writes
its section of RESULTS.md and ``figures/narx_scaling.png``). ``--quick`` (small scaling
sizes) or ``--cells plant/exc ...`` only print.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from sklearn.base import clone

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_section

import nlsysid
from nlsysid import protocols
from nlsysid.excitation_order import ExcitationWarning, excitation_order
from nlsysid.identify import narx_loops
from nlsysid.identify.arx import ARX
from nlsysid.identify.n3arx import N3ARX
from nlsysid.identify.narx_data import validation_split
from nlsysid.metrics import evaluate
from nlsysid.signals import PRBS, Step
from nlsysid.simulate import simulate_excitation

FIGURES = Path(__file__).resolve().parent / "figures"
#: lags of the scaling runs (1: with 10 epochs and no validation, lags 2 gave an unstable
#: N3ARX free run on the long records, which would time a run cut short)
LAG = 1
#: the speed goal of issue #6: N3ARX at least this many times faster at equal or lower RMSE
GOAL = 5.0
#: ladder multiples of E before the climb goes on by doubling
LADDER = (0.25, 0.5, 1, 2, 4, 8, 16)
#: the climb stops at a rung costing more than CAP_RATIO x our fixed time or CAP_S seconds
CAP_RATIO, CAP_S = 20.0, 30.0
#: SysIdentPy's documented NARXNN recipe: the epochs at which it is read (2000: the how-to)
DOC_EPOCHS = (125, 250, 500, 1000, 2000)
#: seeds of the spread check (cells where the LM goal fails or holds thinly at seed 0)
SPREAD_SEEDS = 5
#: a seed-0 LM speed-up below THIN x GOAL is spread over seeds (timed readings move)
THIN = 2.0
#: each scaling timing is the fastest of this many runs (every method alike)
SCALING_REPEATS = 3
#: LM steps of the output-error fine-tuning in the "LM + ft" reading
FT_STEPS = 50


#: the step time of the "step inside the record" cells, as a fraction of the record
INSIDE = 0.25
#: their excitation label
STEP_INSIDE = f"step@{INSIDE:.0%}"


def paper_cells() -> list[tuple[str, str]]:
    """The paper's cells: every paper plant x (step, prbs)."""
    return [(p, e) for p in nlsysid.plants.PAPER_PLANTS for e in ("step", "prbs")]


def step_inside_cells() -> list[tuple[str, str]]:
    """The step-inside cells: the paper plants whose step changes the input."""
    return [
        (p, STEP_INSIDE)
        for p in nlsysid.plants.PAPER_PLANTS
        if len(set(Step().levels(nlsysid.plants.get(p)))) == 2
    ]


def holdout(name: str, excitation: str, seed: int = 0) -> protocols.Split:
    """Training and test records of a cell (``excitation``: step, prbs or STEP_INSIDE)."""
    plant = nlsysid.plants.get(name)
    exc = {
        "prbs": PRBS(),
        "step": Step(),
        STEP_INSIDE: Step(t_step_fraction=INSIDE),
    }[excitation]
    rng = np.random.default_rng(seed)
    train = simulate_excitation(plant, exc, rng=rng)
    test_exc = protocols.fresh_excitation(exc, plant, rng)
    fresh = simulate_excitation(plant, test_exc, rng=np.random.default_rng(seed + 1))
    return protocols.get("holdout").split(train, fresh, rng)


class Scaled:
    """Standardise u, y with the training statistics of our model; map predictions back."""

    def __init__(self, model: N3ARX) -> None:
        self.s = model.scaler_

    def fwd(self, split: protocols.Split) -> tuple[np.ndarray, ...]:
        s = self.s
        return (
            s.u(split.train.u),
            s.y(split.train.y),
            s.u(split.test.u),
            s.y(split.test.y),
        )

    def back(self, ys: np.ndarray) -> np.ndarray:
        return self.s.y_inverse(np.asarray(ys, dtype=float).reshape(-1, 1))


def score(split: protocols.Split, y_pred: np.ndarray, window: int) -> float:
    """Free-run test RMSE on the common window; a non-finite prediction scores inf."""
    if y_pred.shape != split.test.y.shape:
        return np.inf
    with np.errstate(all="ignore"):
        r = evaluate(split.test.y, y_pred, split.test_mask, n_warmup=window)["rmse"]
    return r if np.isfinite(r) else np.inf


def timed(fn, *a, **kw):
    t0 = time.perf_counter()
    out = fn(*a, **kw)
    return out, time.perf_counter() - t0


def frols(na: int, nb: int):
    from sysidentpy.basis_function import Polynomial
    from sysidentpy.model_structure_selection import FROLS
    from sysidentpy.parameter_estimation import LeastSquares

    n_cand = 1 + (na + nb) + (na + nb) * (na + nb + 1) // 2
    return FROLS(
        ylag=na,
        xlag=nb,
        elag=na,
        basis_function=Polynomial(degree=2),
        estimator=LeastSquares(),
        order_selection=True,
        info_criteria="aic",
        n_info_values=min(20, n_cand - 1),
        model_type="NARMAX",
    )


def narxnn(na: int, nb: int, width: int, epochs: int, lr: float, batch: int, seed: int):
    """NARXNN with our recipe: one hidden ReLU layer, Adam, our rate and batch."""
    from sysidentpy.basis_function import Polynomial
    from sysidentpy.neural_network import NARXNN
    from torch import nn

    net = nn.Sequential(nn.Linear(na + nb, width), nn.ReLU(), nn.Linear(width, 1))
    return NARXNN(
        ylag=na,
        xlag=nb,
        basis_function=Polynomial(degree=1),
        epochs=int(epochs),
        batch_size=batch,
        learning_rate=lr,
        optimizer="Adam",
        net=net,
        shuffle_batches=True,
        random_state=seed,
    )


def narxnn_doc(na: int, nb: int, epochs: int, seed: int):
    """NARXNN as SysIdentPy's how-to builds it (two tanh layers of 30; library defaults
    for learning rate 0.01, batch 100, unshuffled batches); our lags and seed."""
    from sysidentpy.basis_function import Polynomial
    from sysidentpy.neural_network import NARXNN
    from torch import nn

    net = nn.Sequential(
        nn.Linear(na + nb, 30),
        nn.Tanh(),
        nn.Linear(30, 30),
        nn.Tanh(),
        nn.Linear(30, 1),
    )
    return NARXNN(
        ylag=na,
        xlag=nb,
        basis_function=Polynomial(degree=1),
        model_type="NARMAX",
        loss_func="mse_loss",
        optimizer="Adam",
        epochs=int(epochs),
        optim_params={"betas": (0.9, 0.999), "eps": 1e-05},
        net=net,
        random_state=seed,
    )


def peer_run(make, split, sc: Scaled, window: int) -> tuple[float, float, float, str]:
    """Fit seconds, predict seconds, RMSE on the common window, note."""
    u_tr, y_tr, u_te, y_te = sc.fwd(split)
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            model = make()
            _, t_fit = timed(model.fit, X=u_tr, y=y_tr)
            yh, t_sim = timed(model.predict, X=u_te, y=y_te)
        y_pred = sc.back(yh)
        if y_pred.shape != split.test.y.shape:
            return t_fit, t_sim, np.inf, f"prediction shape {y_pred.shape}"
        return t_fit, t_sim, score(split, y_pred, max(window, model.max_lag)), ""
    except Exception as err:  # a peer failing is a result
        return np.nan, np.nan, np.inf, f"{type(err).__name__}: {str(err)[:60]}"


class _Cut(Exception):
    """Raised from inside ``NARXNN.fit`` to end a ladder at its time cap."""


def ladder(
    make: Callable[[int], Any],
    rungs: dict[int, str],
    split: protocols.Split,
    sc: Scaled,
    window: int,
    cap_s: float,
) -> dict:
    """Train one NARXNN for ``max(rungs)`` epochs, reading it out at every rung.

    SysIdentPy's ``fit`` runs unchanged; only the instance's ``loss_batch`` is wrapped to
    count batches. At the end of epoch ``k`` in ``rungs`` the clock stops, ``predict``
    free-runs the test record (timed on its own), the RMSE is taken, and the clock goes
    on, so a rung's training seconds are those ``fit(epochs=k)`` would spend. After an epoch
    whose training seconds (or a rung whose training + simulation) exceed ``cap_s`` the
    ladder is cut.

    Returns
    -------
    dict
        ``rungs``: list of ``{label, epochs, fit, sim, rmse}``; ``cut``: None if every
        rung ran, else ``(epoch, training seconds)`` when it was cut; ``error``: a note.
    """
    u_tr, y_tr, u_te, y_te = sc.fwd(split)
    top = max(rungs)
    model = make(top)
    n_batches = -(-(len(y_tr) - model.max_lag) // model.batch_size)
    out: list[dict] = []
    clock = {"batches": 0, "paused": 0.0, "t0": 0.0}
    cut: list[tuple[int, float]] = []
    train_batch = model.loss_batch

    def train_s() -> float:
        return time.perf_counter() - clock["t0"] - clock["paused"]

    def counted(x, y, opt=None):
        res = train_batch(x, y, opt=opt)
        clock["batches"] += 1
        epoch, rest = divmod(clock["batches"], n_batches)
        if rest:
            return res
        over = False
        if epoch in rungs:
            t_fit = train_s()
            t_pause = time.perf_counter()
            try:
                yh = model.predict(X=u_te, y=y_te)
                t_sim = time.perf_counter() - t_pause
                rmse = score(split, sc.back(yh), max(window, model.max_lag))
            except Exception:  # an overflowing free run is a result
                t_sim, rmse = time.perf_counter() - t_pause, np.inf
            clock["paused"] += time.perf_counter() - t_pause
            out.append(
                {
                    "label": rungs[epoch],
                    "epochs": epoch,
                    "fit": t_fit,
                    "sim": t_sim,
                    "rmse": rmse,
                }
            )
            over = t_fit + t_sim > cap_s
        if epoch < top and (over or train_s() > cap_s):
            cut.append((epoch, train_s()))
            raise _Cut
        return res

    model.loss_batch = counted  # the instance attribute shadows the method in fit
    note = ""
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        clock["t0"] = time.perf_counter()
        try:
            model.fit(X=u_tr, y=y_tr)
        except _Cut:
            pass
        except Exception as err:  # a peer failing is a result
            note = f"{type(err).__name__}: {str(err)[:60]}"
    return {"rungs": out, "cut": cut[0] if cut else None, "error": note}


def ladder_rungs(epochs: int) -> dict[int, str]:
    """Epoch count -> label: E/4 ... 16E, then doubling to 1024E (the cap ends it)."""
    mults = [*LADDER, *(2.0**k for k in range(5, 11))]
    rungs: dict[int, str] = {}
    for f in mults:
        k = max(1, round(epochs * f))
        label = f"E/{round(1 / f)}" if f < 1 else ("E" if f == 1 else f"{f:g}E")
        rungs.setdefault(k, label)
    return rungs


def time_to_quality(rec: dict, ours: str = "ours_fixed") -> dict:
    """Cheapest rung (either recipe) at or below our fixed-structure RMSE, or the bound.

    ``ours``: which of our fits is the reference (``"ours_fixed"``: Adam, ``"ours_lm"``:
    Levenberg-Marquardt; both of the same structure, the ladder is the same).
    """
    r_ours = rec[ours][2]
    t_ours = rec[ours][0] + rec[ours][1]
    cand = [
        (g["fit"] + g["sim"], name, g)
        for name in ("ladder", "doc")
        for g in rec[name]["rungs"]
        if g["rmse"] <= r_ours
    ]
    every = [
        (g["rmse"], name, g) for name in ("ladder", "doc") for g in rec[name]["rungs"]
    ]
    best = min(every, key=lambda c: c[0]) if every else None
    if cand:
        t, name, g = min(cand, key=lambda c: c[0])
        return {
            "reached": True,
            "t": t,
            "recipe": name,
            "rung": g,
            "speed": t / t_ours,
            "best": best,
        }
    # no rung reached ours: a cut ladder bounds the cost of any later rung from below by
    # its training seconds at the cut; a recipe that ran all its rungs is exhausted
    bounds = [rec[n]["cut"][1] for n in ("ladder", "doc") if rec[n]["cut"] is not None]
    if not bounds:  # both recipes ran every rung (or failed): the dearest rung tried
        bounds = [max((g["fit"] + g["sim"] for _, _, g in every), default=np.nan)]
    x = min(bounds)
    return {"reached": False, "t": x, "speed": x / t_ours, "best": best}


def fmt_rung(g: dict, r_ours: float) -> str:
    txt = f"{g['rmse']:.4g} ({g['fit'] + g['sim']:.2f})"
    return f"**{txt}**" if g["rmse"] <= r_ours else txt


def val_motion(split: protocols.Split, model: N3ARX) -> float:
    """Range of the training output over the model's validation block / its range over
    the whole training record (near 0: the block sees a settled output)."""
    _, val = validation_split(split.train_mask, model.val_fraction, model.val_split)
    y = split.train.y[:, 0]
    every = np.ptp(y[split.train_mask])
    return float(np.ptp(y[val]) / every) if every > 0 else np.nan


def part_accuracy(
    seed: int, cells: list[tuple[str, str]]
) -> tuple[list[str], list[dict]]:
    rows, recs = [], []
    for name, exc in cells:
        split = holdout(name, exc, seed)
        ours = N3ARX(random_state=seed)
        _, f_grid = timed(ours.fit, split.train, split.train_mask)
        sim, s_ours = timed(ours.simulate, split.test)
        na, nb, width = ours.na_, ours.nb_, ours.width_
        window = ours.n_warmup_
        r_ours = score(split, sim.y, window)
        fixed = N3ARX(random_state=seed, na=na, nb=nb, width=width)
        _, f_fixed = timed(fixed.fit, split.train, split.train_mask)
        sim_f, s_fixed = timed(fixed.simulate, split.test)
        r_fixed = score(split, sim_f.y, window)
        # the same structure trained by Levenberg-Marquardt (solver="lm")
        lm = N3ARX(random_state=seed, na=na, nb=nb, width=width, solver="lm")
        _, f_lm = timed(lm.fit, split.train, split.train_mask)
        sim_lm, s_lm = timed(lm.simulate, split.test)
        r_lm = score(split, sim_lm.y, window)
        # ... then fine-tuned by LM on the free-run error (finetune_solver="lm")
        lmft = clone(lm).set_params(finetune_steps=FT_STEPS, finetune_solver="lm")
        _, f_lmft = timed(lmft.fit, split.train, split.train_mask)
        sim_lmft, s_lmft = timed(lmft.simulate, split.test)
        r_lmft = score(split, sim_lmft.y, window)
        arx = ARX(na=na, nb=nb)
        _, f_arx = timed(arx.fit, split.train, split.train_mask)
        sim_a, s_arx = timed(arx.simulate, split.test)
        r_arx = score(split, sim_a.y, window)
        sc = Scaled(ours)
        fr = peer_run(lambda na=na, nb=nb: frols(na, nb), split, sc, window)
        epochs = max(1, fixed.history_["epochs"])
        lr, bs = fixed.learning_rate, fixed.batch_size

        def ours_recipe(k, na=na, nb=nb, w=width, lr=lr, bs=bs):
            return narxnn(na, nb, w, k, lr, bs, seed)

        nn_ = peer_run(lambda e=epochs: ours_recipe(e), split, sc, window)
        t_fixed = f_fixed + s_fixed
        cap = min(CAP_RATIO * t_fixed, CAP_S)
        lad = ladder(ours_recipe, ladder_rungs(epochs), split, sc, window, cap)
        doc = ladder(
            lambda k, na=na, nb=nb: narxnn_doc(na, nb, k, seed),
            {k: str(k) for k in DOC_EPOCHS},
            split,
            sc,
            window,
            cap,
        )
        rec = {
            "plant": name,
            "excitation": exc,
            "split": split,  # the diagnostic of the step-inside cells fits on it again
            # order of persistent excitation of the training input (0: constant)
            "excitation_order": int(excitation_order(split.train.u).min()),
            "structure": (na, nb, width),
            "epochs": epochs,
            "ours_grid": (f_grid, s_ours, r_ours),
            "ours_fixed": (f_fixed, s_fixed, r_fixed),
            "ours_lm": (f_lm, s_lm, r_lm),
            "lm_steps": (lm.history_["epochs"], lm.history_["best_epoch"]),
            # one-step MSE of the linear start (standardised target; 1 = its variance)
            "start_loss": lm.history_["start_loss"],
            "val_motion": val_motion(split, lm),
            "val_fraction": float(lm.val_fraction),
            "fixed_best": fixed.history_["best_epoch"],
            "ours_lmft": (f_lmft, s_lmft, r_lmft),
            "lmft_steps": (
                lmft.history_["finetune"]["steps"],
                lmft.history_["finetune"].get("best_step", 0),
            ),
            "arx": (f_arx, s_arx, r_arx),
            "frols": fr,
            "narxnn": nn_,
            "ladder": lad,
            "doc": doc,
            "cap": cap,
        }
        rec["ttq"] = time_to_quality(rec)
        rec["ttq_lm"] = time_to_quality(rec, "ours_lm")
        rec["ttq_lmft"] = time_to_quality(rec, "ours_lmft")
        recs.append(rec)
        t_nn = nn_[0] + nn_[1]
        speed = t_nn / t_fixed if np.isfinite(t_nn) else np.nan
        rows.append(
            f"| {name} | {exc} | ({na}, {nb}, {width}) | {epochs} | {r_ours:.4g} | "
            f"{r_fixed:.4g} | {r_arx:.4g} | {fr[2]:.4g} | {nn_[2]:.4g} | "
            f"{f_grid:.2f} + {s_ours:.3f} | {f_fixed:.2f} + {s_fixed:.3f} | "
            f"{fr[0]:.2f} + {fr[1]:.3f} | {nn_[0]:.2f} + {nn_[1]:.3f} | "
            f"{speed:.1f} | {r_fixed / nn_[2] if np.isfinite(nn_[2]) else 0:.3f} | "
            f"{'; '.join(x for x in (fr[3], nn_[3]) if x)} |"
        )
        print(rows[-1], flush=True)
        print("   ", ttq_row(rec), flush=True)
        print("   ", ttq_row_lm(rec), flush=True)
        print("   ", ttq_row_lm(rec, "lmft"), flush=True)
    return rows, recs


def part_spread(
    recs: list[dict], seed0: int, n_seeds: int, every: bool = False
) -> tuple[list[str], list[str]]:
    """The LM time-to-quality reading over seeds, for the cells where at seed0 it fails
    or holds by a thin margin (speed-up below ``THIN`` x the goal: timed readings move
    by up to 2x between runs), or (``every``) for every cell, so that which cells are
    spread does not hang on one timed verdict.

    Every seed draws its own records (training excitation and test excitation; for a step
    another test level) and seeds every fit; structure, ladder rungs and time cap are the
    main seed's. Returns the table rows and one summary line per cell: in how many seeds
    the goal holds, and in how many NARXNN is more accurate than our LM model at its best
    rung (either recipe; chosen on the test record) and at rung E (equal epochs), which
    tells whether a peer's win at seed0 is one draw or the rule.
    """
    rows, lines = [], []
    for rec in recs:
        if not every and rec["ttq_lm"]["speed"] >= THIN * GOAL:
            continue
        name, exc = rec["plant"], rec["excitation"]
        na, nb, width = rec["structure"]
        defaults = N3ARX()
        lr, bs = defaults.learning_rate, defaults.batch_size
        held, beaten, beaten_e = [], [], []
        for seed in range(seed0, seed0 + n_seeds):
            if seed == seed0:
                sub = rec
            else:
                split = holdout(name, exc, seed)
                lm = N3ARX(random_state=seed, na=na, nb=nb, width=width, solver="lm")
                _, f_lm = timed(lm.fit, split.train, split.train_mask)
                sim_lm, s_lm = timed(lm.simulate, split.test)
                window = lm.n_warmup_
                arx = ARX(na=na, nb=nb).fit(split.train, split.train_mask)
                r_arx = score(split, arx.simulate(split.test).y, window)
                sc = Scaled(lm)

                def recipe(k, na=na, nb=nb, w=width, lr=lr, bs=bs, seed=seed):
                    return narxnn(na, nb, w, k, lr, bs, seed)

                sub = {
                    "ours_lm": (f_lm, s_lm, score(split, sim_lm.y, window)),
                    "arx": (0.0, 0.0, r_arx),
                    "ladder": ladder(
                        recipe,
                        ladder_rungs(rec["epochs"]),
                        split,
                        sc,
                        window,
                        rec["cap"],
                    ),
                    "doc": ladder(
                        lambda k, na=na, nb=nb, seed=seed: narxnn_doc(na, nb, k, seed),
                        {k: str(k) for k in DOC_EPOCHS},
                        split,
                        sc,
                        window,
                        rec["cap"],
                    ),
                }
                sub["ttq_lm"] = time_to_quality(sub, "ours_lm")
            f, s_, r = sub["ours_lm"]
            best, hit, t_hit, speed = _ttq_cells(sub["ttq_lm"])
            v = verdict(sub, "ttq_lm")
            held.append(v.startswith("holds"))
            q_best = sub["ttq_lm"]["best"]
            beaten.append(q_best is not None and q_best[0] < r)
            at_e = [g["rmse"] for g in sub["ladder"]["rungs"] if g["label"] == "E"]
            beaten_e.append(bool(at_e) and at_e[0] < r)
            rows.append(
                f"| {name} | {exc} | {seed} | {r:.4g} | {f + s_:.2f} | "
                f"{sub['arx'][2]:.4g} | {best} | {hit} | {t_hit} | {speed} | {v} |"
            )
            print("   ", rows[-1], flush=True)
        lines.append(
            f"- {name}/{exc} over seeds {seed0}-{seed0 + n_seeds - 1}: the LM goal holds "
            f"in {sum(held)} of {n_seeds} seeds. NARXNN is more accurate than our LM "
            f"model at its best rung in {sum(beaten)} of {n_seeds} (the best of every "
            "rung of both recipes, picked on the test record: an oracle choice), and "
            f"at equal epochs (our recipe, rung E) in {sum(beaten_e)} of {n_seeds}."
        )
    return rows, lines


def spread_block(
    rows: list[str], lines: list[str], seed0: int, every: bool = False
) -> list[str]:
    """RESULTS.md lines of a :func:`part_spread` table (none if no cell was spread)."""
    if not rows:
        return []
    which = (
        "every cell"
        if every
        else f"where the LM reading at seed {seed0} fails or holds by less than "
        f"{THIN:g}x the goal (speed-up below {THIN * GOAL:g}x)"
    )
    return [
        f"**Over seeds, {which}.** The same "
        f"comparison for seeds {seed0} to {seed0 + SPREAD_SEEDS - 1}: each seed draws "
        "its own training and test records (for a step, another test level) and seeds "
        f"every fit; structure, rungs and cap are seed {seed0}'s. ARX: the same lags, "
        "for scale.",
        "",
        "| plant | exc. | seed | N3ARX LM RMSE | N3ARX LM s | ARX RMSE | best NARXNN "
        "RMSE (rung) | cheapest NARXNN rung <= LM | its s | time-to-quality speed-up | "
        f"goal (>= {GOAL:g}x at <= RMSE) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        *lines,
        "",
    ]


def verdict(rec: dict, key: str = "ttq") -> str:
    q = rec[key]
    if q["reached"]:
        return "holds" if q["speed"] >= GOAL else "fails"
    if q["speed"] >= GOAL:
        return "holds (not reached: lower bound)"
    return "undetermined (ladder cut below 5x)"


def tally(recs: list[dict], key: str = "ttq") -> dict[str, list[dict]]:
    """The cells by verdict of reading ``key``: ``held`` (including the lower bounds),
    ``bound`` (held as a lower bound), ``failed`` and ``open`` (undetermined)."""
    v = [(r, verdict(r, key)) for r in recs]
    return {
        "held": [r for r, x in v if x.startswith("holds")],
        "bound": [r for r, x in v if x == "holds (not reached: lower bound)"],
        "failed": [r for r, x in v if x == "fails"],
        "open": [r for r, x in v if x.startswith("undetermined")],
    }


def _ttq_cells(q: dict) -> tuple[str, str, str, str]:
    """Best rung, cheapest rung <= ours, its seconds, speed-up (time-to-quality row)."""
    rmse_b, recipe_b, g_b = q["best"] if q["best"] else (np.inf, "-", {"label": "-"})
    best = f"{rmse_b:.4g} ({recipe_b} {g_b['label']})"
    if q["reached"]:
        g = q["rung"]
        hit = f"{q['recipe']} {g['label']} ({g['epochs']} ep.)"
        return best, hit, f"{q['t']:.2f}", f"{q['speed']:.1f}"
    return (
        best,
        "not reached",
        f"not reached within {q['t']:.1f} s",
        f">= {q['speed']:.1f} (lower bound)",
    )


def ttq_row(rec: dict) -> str:
    f, s, r = rec["ours_fixed"]
    best, hit, t_hit, speed = _ttq_cells(rec["ttq"])
    return (
        f"| {rec['plant']} | {rec['excitation']} | {rec['epochs']} | {r:.4g} | "
        f"{f + s:.2f} | {best} | {hit} | {t_hit} | {speed} | {verdict(rec)} |"
    )


def ttq_row_lm(rec: dict, key: str = "lm") -> str:
    """Time-to-quality row of ``rec["ours_" + key]`` (``"lm"``, or ``"lmft"``: LM then
    the LM fine-tuning on the free-run error)."""
    f, s, r = rec[f"ours_{key}"]
    _, hit, t_hit, speed = _ttq_cells(rec[f"ttq_{key}"])
    steps, best_step = rec[f"{key}_steps"]
    return (
        f"| {rec['plant']} | {rec['excitation']} | {rec['excitation_order']} | "
        f"{steps} ({best_step}) | {r:.4g} | "
        f"{f + s:.2f} | {rec['ours_fixed'][2]:.4g} | "
        f"{(rec['ours_fixed'][0] + rec['ours_fixed'][1]) / (f + s):.1f} | {hit} | "
        f"{t_hit} | {speed} | {verdict(rec, f'ttq_{key}')} |"
    )


def ladder_table(recs: list[dict]) -> list[str]:
    labels: list[str] = []
    for rec in recs:
        for g in rec["ladder"]["rungs"]:
            if g["label"] not in labels:
                labels.append(g["label"])
    head = (
        "| plant | exc. | N3ARX fixed RMSE (s) | "
        + " | ".join(f"NARXNN {x}" for x in labels)
        + " | ladder cut | "
        + " | ".join(f"doc {k} ep." for k in DOC_EPOCHS)
        + " | doc cut |"
    )
    rows = [head, "|" + "---|" * (head.count("|") - 1)]
    for rec in recs:
        r = rec["ours_fixed"][2]
        lad = {g["label"]: fmt_rung(g, r) for g in rec["ladder"]["rungs"]}
        doc = {g["label"]: fmt_rung(g, r) for g in rec["doc"]["rungs"]}
        cuts = []
        for name in ("ladder", "doc"):
            c, err = rec[name]["cut"], rec[name]["error"]
            cuts.append(
                err
                or (f"epoch {c[0]}, {c[1]:.1f} s" if c is not None else "all rungs ran")
            )
        t = rec["ours_fixed"][0] + rec["ours_fixed"][1]
        rows.append(
            f"| {rec['plant']} | {rec['excitation']} | {r:.4g} ({t:.2f}) | "
            + " | ".join(lad.get(x, "") for x in labels)
            + f" | {cuts[0]} | "
            + " | ".join(doc.get(str(k), "") for k in DOC_EPOCHS)
            + f" | {cuts[1]} |"
        )
    return rows


def part_scaling(sizes: list[int], seed: int) -> tuple[list[str], dict, dict]:
    plant = nlsysid.plants.get("bioreactor")
    n_max = max(sizes)
    rec_a = simulate_excitation(
        plant, PRBS(), rng=np.random.default_rng(seed), horizon=(n_max - 1) * plant.dt
    )
    rec_b = simulate_excitation(
        plant,
        PRBS(),
        rng=np.random.default_rng(seed + 1),
        horizon=(n_max - 1) * plant.dt,
    )
    methods = ("N3ARX", "N3ARX LM", "ARX", "NARXNN", "FROLS")
    times: dict[str, dict[str, list[float]]] = {
        m: {"fit": [], "sim": []} for m in methods
    }
    rows = []
    for n in sizes:
        train, test = rec_a[:n], rec_b[:n]
        ours = N3ARX(
            random_state=seed,
            na=LAG,
            nb=LAG,
            width=16,
            epochs=10,
            val_fraction=0.0,
            early_stopping="none",
            refit=False,
        )
        lm = clone(ours).set_params(solver="lm", max_iter=10)
        arx = ARX(na=LAG, nb=LAG)
        split = protocols.Split(
            train, np.ones(n, bool), test, np.ones(n, bool), "scaling"
        )
        lr, bs = ours.learning_rate, ours.batch_size
        runs: dict[str, list[tuple]] = {m: [] for m in methods}
        # every method SCALING_REPEATS times, each time kept as its fastest (timeit's
        # rule): one wall-clock reading on the shared cores moved by up to 1.7x
        for _ in range(SCALING_REPEATS):
            for m, model in (("N3ARX", ours), ("N3ARX LM", lm), ("ARX", arx)):
                _, f = timed(model.fit, train)
                sim, s_ = timed(model.simulate, test)
                runs[m].append((f, s_, sim))
            sc = Scaled(ours)
            runs["NARXNN"].append(
                peer_run(
                    lambda lr=lr, bs=bs: narxnn(LAG, LAG, 16, 10, lr, bs, seed),
                    split,
                    sc,
                    LAG,
                )
            )
            runs["FROLS"].append(peer_run(lambda: frols(LAG, LAG), split, sc, LAG))
        best = {
            m: (min(r[0] for r in v), min(r[1] for r in v)) for m, v in runs.items()
        }
        (f_o, s_o), (f_l, s_l), (f_a, s_a) = (
            best["N3ARX"],
            best["N3ARX LM"],
            best["ARX"],
        )
        (f_n, s_n), (f_f, s_f) = best["NARXNN"], best["FROLS"]
        sim_o, sim_l, sim_a = (runs[m][-1][2] for m in ("N3ARX", "N3ARX LM", "ARX"))
        _, _, r_n, note_n = runs["NARXNN"][-1]
        _, _, r_f, note_f = runs["FROLS"][-1]
        # a run that stopped early (diverged) would time less than a whole free run
        status = (
            f"N3ARX {sim_o.meta['status']}, N3ARX LM {sim_l.meta['status']} "
            f"({lm.history_['epochs']} steps), ARX {sim_a.meta['status']}, "
            + ("NARXNN ok" if np.isfinite(r_n) else "NARXNN non-finite")
            + (", FROLS ok" if np.isfinite(r_f) else ", FROLS non-finite")
        )
        note = "; ".join(x for x in (status, note_n, note_f) if x)
        for m, (f, s) in zip(
            methods,
            ((f_o, s_o), (f_l, s_l), (f_a, s_a), (f_n, s_n), (f_f, s_f)),
            strict=True,
        ):
            times[m]["fit"].append(f)
            times[m]["sim"].append(s)
        rows.append(
            f"| {n} | {f_o:.3f} | {s_o:.3f} | {f_l:.3f} | {s_l:.3f} | {f_a:.4f} | "
            f"{s_a:.4f} | {f_n:.3f} | "
            f"{s_n:.3f} | {f_f:.3f} | {s_f:.3f} | {note} |"
        )
        print(rows[-1], flush=True)
    slopes = {
        m: {
            k: float(np.polyfit(np.log(sizes), np.log(np.maximum(v, 1e-6)), 1)[0])
            for k, v in d.items()
        }
        for m, d in times.items()
    }
    return rows, times, slopes


def plot_scaling(sizes: list[int], times: dict, slopes: dict) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), sharex=True)
    for ax, key, title in zip(
        axes, ("fit", "sim"), ("fit", "free-run simulation"), strict=True
    ):
        for m, marker in zip(times, "osdv^", strict=True):
            ax.loglog(
                sizes,
                times[m][key],
                marker=marker,
                label=f"{m} (slope {slopes[m][key]:.2f})",
            )
        ax.set_xlabel("samples")
        ax.set_ylabel("wall time [s]")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    FIGURES.mkdir(exist_ok=True)
    path = FIGURES / "narx_scaling.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def cells_of(recs: list[dict]) -> str:
    """``plant/excitation`` of each record, comma-separated."""
    return ", ".join(f"{r['plant']}/{r['excitation']}" for r in recs)


def beats_notes(recs: list[dict]) -> list[str]:
    """Plain statements of where a peer's free-run RMSE beats ours, cell by cell."""
    notes = []
    for r in recs:
        cell = f"{r['plant']}/{r['excitation']}"
        r_o, r_f = r["ours_grid"][2], r["ours_fixed"][2]
        for peer in ("frols", "narxnn"):
            if r[peer][2] < r_o:
                notes.append(
                    f"- {cell}: {peer.upper()} (equal epochs) beats our N3ARX (grid) in "
                    f"free-run RMSE ({r[peer][2]:.4g} vs {r_o:.4g})."
                )
        better = [
            (g["rmse"], name, g)
            for name in ("ladder", "doc")
            for g in r[name]["rungs"]
            if g["rmse"] < r_f
        ]
        if better:
            rm, name, g = min(better, key=lambda c: c[0])
            notes.append(
                f"- {cell}: NARXNN beats our N3ARX (fixed) in free-run RMSE at "
                f"{len(better)} rung(s); best {rm:.4g} vs {r_f:.4g} ({name} recipe, "
                f"{g['epochs']} epochs, {g['fit'] + g['sim']:.2f} s)."
            )
    return notes


def notes_for(recs: list[dict]) -> list[str]:
    """Plain statements: where peers beat us, the rung-E check, and the speed goal."""
    notes = beats_notes(recs)
    # the ladder's rung E must be part 1's separate fit (same weights bit for bit)
    same = [
        g["rmse"] == r["narxnn"][2]
        for r in recs
        for g in r["ladder"]["rungs"]
        if g["epochs"] == r["epochs"]
    ]
    notes.append(
        f"- Check: the ladder's rung E gives the RMSE of part 1's separate "
        f"`fit(epochs=E)` exactly in {sum(same)} of {len(same)} cells."
    )
    eq = [
        (r["narxnn"][0] + r["narxnn"][1]) / (r["ours_fixed"][0] + r["ours_fixed"][1])
        >= GOAL
        and r["ours_fixed"][2] <= r["narxnn"][2]
        for r in recs
    ]
    notes.append(
        f"- Equal-epochs reading: 'N3ARX (fixed structure) >= {GOAL:g}x faster than "
        f"NARXNN at equal or lower RMSE' holds in {sum(eq)} of {len(recs)} cells."
    )
    t = tally(recs)
    notes.append(
        f"- Time-to-quality reading: the goal holds in {len(t['held'])} of {len(recs)} "
        f"cells ({len(t['bound'])} of them because no NARXNN rung reached our RMSE "
        f"within the cap, a lower bound); it fails in {len(t['failed'])}."
    )
    t = tally(recs, "ttq_lm")
    failed = t["failed"]
    notes.append(
        f"- Time-to-quality reading with `solver='lm'`: the goal holds in "
        f"{len(t['held'])} of {len(recs)} cells ({len(t['bound'])} of them as a lower "
        f"bound); it fails in "
        f"{len(failed)}" + (" (" + cells_of(failed) + ")." if failed else ".")
    )
    t = tally(recs, "ttq_lmft")
    failed = t["failed"]
    better = [r for r in recs if r["ours_lmft"][2] < r["ours_lm"][2]]
    notes.append(
        f"- Time-to-quality reading with LM and the LM fine-tuning on the free-run error "
        f"(`finetune_solver='lm'`, at most {FT_STEPS} steps): the goal holds in "
        f"{len(t['held'])} of {len(recs)} cells; it fails in {len(failed)}"
        + (" (" + cells_of(failed) + ")" if failed else "")
        + f". The fine-tuning lowers the LM model's test RMSE in {len(better)} of "
        f"{len(recs)} cells"
        + (
            " ("
            + ", ".join(
                f"{r['plant']}/{r['excitation']} {r['ours_lm'][2]:.4g} -> "
                f"{r['ours_lmft'][2]:.4g}"
                for r in better
            )
            + ")"
            if better
            else ""
        )
        + "."
    )
    flat = [r for r in recs if r["excitation_order"] == 0]
    if flat:
        notes.append(
            "- Training input constant (excitation order 0) in "
            + cells_of(flat)
            + ": the step starts at the first sample, so no black-box model (ours, "
            "ARX, FROLS, NARXNN) can learn from the record how the output depends on the "
            "input, and its free run at the test's other step level is an extrapolation "
            "the training data do not support; the RMSEs there rank those "
            "extrapolations (`nlsysid.excitation_order`; `fit` warns)."
        )
        rest = [r for r in recs if r["excitation_order"] > 0]
        notes.append(
            f"- Time-to-quality reading with `solver='lm'` on the {len(rest)} cells whose "
            f"training input is exciting: the goal holds in "
            f"{len(tally(rest, 'ttq_lm')['held'])} of {len(rest)}; "
            f"on the {len(flat)} constant-input cells in "
            f"{len(tally(flat, 'ttq_lm')['held'])} of {len(flat)}."
        )
    for r in recs:
        cell = f"{r['plant']}/{r['excitation']}"
        r_lm, r_adam = r["ours_lm"][2], r["ours_fixed"][2]
        if r_lm > r_adam:
            notes.append(
                f"- {cell}: our Adam training beats our LM training in free-run RMSE "
                f"({r_adam:.6g} vs {r_lm:.6g})."
            )
    return notes


def notes_inside(in_recs: list[dict], recs: list[dict]) -> list[str]:
    """The goal on the step-inside cells, and each plant's RMSEs beside its paper step."""
    if not in_recs:
        return []
    notes = beats_notes(in_recs)
    for key, label in (
        ("ttq", "Adam"),
        ("ttq_lm", "`solver='lm'`"),
        ("ttq_lmft", "LM + LM fine-tuning"),
    ):
        t = tally(in_recs, key)
        failed, open_ = t["failed"], t["open"]
        notes.append(
            f"- Step inside the record, time-to-quality reading with {label}: the goal "
            f"holds in {len(t['held'])} of {len(in_recs)} cells; it fails in "
            f"{len(failed)}"
            + (" (" + cells_of(failed) + ")" if failed else "")
            + (
                f"; undetermined in {len(open_)} (" + cells_of(open_) + ")"
                if open_
                else ""
            )
            + "."
        )
    paper = {r["plant"]: r for r in recs if r["excitation"] == "step"}
    for r in in_recs:
        p = paper.get(r["plant"])
        if p is None:
            continue
        notes.append(
            f"- {r['plant']}: test RMSE with the paper's step (training input order "
            f"{p['excitation_order']}) -> with the step inside the record (order "
            f"{r['excitation_order']}): N3ARX LM {p['ours_lm'][2]:.4g} -> "
            f"{r['ours_lm'][2]:.4g}, N3ARX Adam {p['ours_fixed'][2]:.4g} -> "
            f"{r['ours_fixed'][2]:.4g}, ARX {p['arx'][2]:.4g} -> {r['arx'][2]:.4g}, "
            f"FROLS {p['frols'][2]:.4g} -> {r['frols'][2]:.4g}, NARXNN (equal "
            f"epochs) {p['narxnn'][2]:.4g} -> {r['narxnn'][2]:.4g}."
        )
    at_arx = [
        r
        for r in in_recs
        if abs(r["ours_lm"][2] - r["arx"][2]) <= 0.01 * r["arx"][2]
        and abs(r["ours_fixed"][2] - r["arx"][2]) <= 0.01 * r["arx"][2]
    ]
    if at_arx:
        notes.append(
            "- Our N3ARX (Adam and LM) scores within 1 % of the ARX of the same lags in "
            + cells_of(at_arx)
            + ": it scores as its linear start (the ARX) does. That start already "
            "explains the one-step training data: its one-step MSE "
            "(`history_['start_loss']`, standardised target, 1 = the target's "
            "variance) is "
            + ", ".join(f"{r['plant']} {r['start_loss']:.2g}" for r in at_arx)
            + ", so the one-step objective leaves the network almost nothing to fit; "
            "and over the validation block (the last "
            + " / ".join(sorted({f"{r['val_fraction']:.0%}" for r in at_arx}))
            + " of the training samples) the output moves by "
            + ", ".join(f"{r['plant']} {r['val_motion']:.2g}" for r in at_arx)
            + " of its range over the record (the step has settled), so early "
            "stopping cannot tell apart models that differ only at other input "
            "levels. Another candidate, the L2 weight decay that pulls the network "
            "towards its linear term, is measured over seeds by "
            "`bench/n3arx_decay.py` (its section below)."
        )
    return notes


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--sizes", type=int, nargs="+", default=[1000, 3000, 10000, 30000, 100000]
    )
    ap.add_argument(
        "--cells",
        nargs="+",
        metavar="PLANT/EXC",
        help="only these cells, e.g. cstr/prbs (prints, writes nothing)",
    )
    ap.add_argument(
        "--quick",
        action="store_true",
        help="scaling sizes 1000 3000 only; prints, writes nothing",
    )
    args = ap.parse_args()
    logging.getLogger().setLevel(logging.WARNING)  # sysidentpy configures INFO logging
    # every step record warns (constant input); the notes say it once per cell
    warnings.filterwarnings("ignore", category=ExcitationWarning)
    import sysidentpy
    import torch

    # equal resources: NARXNN on one thread like our fit (on a shared two-core machine
    # torch's default two threads made NARXNN up to ten times slower from run to run)
    torch.set_num_threads(1)

    all_cells, inside_cells = paper_cells(), step_inside_cells()
    cells = [tuple(c.split("/")) for c in args.cells] if args.cells else all_cells
    for c in cells:
        if c not in all_cells + inside_cells:
            raise SystemExit(
                f"unknown cell {'/'.join(c)}; expected plant/step|prbs, or "
                f"{' '.join('/'.join(c) for c in inside_cells)}"
            )
    if args.cells:
        inside_cells = [c for c in cells if c[1] == STEP_INSIDE]
        cells = [c for c in cells if c[1] != STEP_INSIDE]
    sizes = [1000, 3000] if args.quick else args.sizes
    write = not (args.quick or args.cells)

    # our free runs are compiled (numba): load or compile them before any clock runs
    _, t_warm = timed(narx_loops.warm_up)
    load_start = os.getloadavg()[0]
    t_start = time.perf_counter()
    rows, recs = part_accuracy(args.seed, cells)
    spread_rows, spread_lines = part_spread(recs, args.seed, SPREAD_SEEDS)
    in_rows, in_recs = part_accuracy(args.seed, inside_cells)
    in_spread_rows, in_spread_lines = part_spread(
        in_recs, args.seed, SPREAD_SEEDS, every=True
    )
    srows, times, slopes = part_scaling(sizes, args.seed)
    t_total = time.perf_counter() - t_start
    load_end = os.getloadavg()[0]
    notes = notes_for(recs)
    in_notes = notes_inside(in_recs, recs)
    print(
        "\n".join([*ladder_table(recs + in_recs), *notes, *in_notes, *in_spread_lines])
    )
    print(f"total {t_total:.0f} s")
    if not write:
        return
    fig = plot_scaling(sizes, times, slopes)

    slope_txt = ", ".join(
        f"{m}: fit {s['fit']:.2f}, simulate {s['sim']:.2f}" for m, s in slopes.items()
    )
    body = "\n".join(
        [
            f"SysIdentPy {sysidentpy.__version__}, torch {torch.__version__}, every method "
            f"on {torch.get_num_threads()} thread; the whole script ran {t_total:.0f} s, "
            f"load average (1 min) {load_start:.2f} at the start and {load_end:.2f} at "
            "the end (2 shared cores: wall times provisional). Our N3ARX's free-run "
            f"loops are compiled by numba; loading (or compiling) them took {t_warm:.2f} s "
            "before "
            "the clocks started (`nlsysid.identify.narx_loops.warm_up`; once per "
            "process, not in any time below). "
            "Holdout protocol, seed "
            f"{args.seed}. Structure (na, nb, width) chosen by our N3ARX validation grid "
            "and given to every other method. RMSE in the output unit on the common "
            "scoring window (SysIdentPy's copied first max_lag samples excluded, like our "
            "warm-up). Times in seconds as fit + simulate. 'N3ARX grid': our default fit "
            "(validation grid, then refit); 'N3ARX fixed': the chosen structure only, the "
            "fair comparison with NARXNN. E: epochs of that run's early-stopped training.",
            "",
            "**Equal epochs.** NARXNN (one hidden ReLU layer of our width, Adam, our "
            "learning rate and batch size) trained for E epochs. Speed-up = NARXNN time / "
            "N3ARX-fixed time; RMSE ratio = N3ARX fixed / NARXNN. FROLS: polynomial "
            "degree 2, AIC order selection, least squares.",
            "",
            "| plant | exc. | (na, nb, w) | E | N3ARX grid RMSE | N3ARX fixed RMSE | "
            "ARX RMSE | FROLS RMSE | NARXNN RMSE | N3ARX grid s | N3ARX fixed s | "
            "FROLS s | NARXNN s | speed-up vs NARXNN | RMSE ratio vs NARXNN | notes |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
            *rows,
            "",
            "**Time to quality.** NARXNN trained for more epochs until it matches our "
            "N3ARX-fixed free-run RMSE. Two recipes: 'ladder', our recipe as above at E/4, "
            f"E/2, E, 2E, 4E, 8E, 16E and on by doubling until a rung costs more than "
            f"min({CAP_RATIO:g} x our fixed time, {CAP_S:g} s); 'doc', SysIdentPy's "
            "documented NARXNN recipe (how-to 'Create a NARX Neural Network': "
            "Polynomial(degree=1) regressors, two tanh layers of 30, Adam with the default "
            "learning rate 0.01 and betas (0.9, 0.999), eps 1e-5, the default batch of 100 "
            "unshuffled, 2000 epochs; our lags, data scaling and seed), read at "
            f"{', '.join(map(str, DOC_EPOCHS))} epochs under the same cap. Each recipe "
            "is one SysIdentPy `fit` for its largest budget, read out at each rung with "
            "the clock paused (a rung's time = training seconds to "
            "that epoch + that rung's free run = what `fit(epochs=k)` + `predict` costs; "
            "same weights bit for bit, checked below at rung E). Time-to-quality speed-up "
            "= time of the cheapest rung of either recipe with RMSE <= N3ARX fixed / "
            "N3ARX-fixed time. 'Not reached within X s': no rung got there; X is the "
            "training time when the ladder was cut, so any later rung costs more and "
            "X / ours is a lower bound (rungs are a factor 2 apart: an epoch count between "
            "two rungs was not tried).",
            "",
            "| plant | exc. | E | N3ARX fixed RMSE | N3ARX fixed s | best NARXNN RMSE "
            "(rung) | cheapest NARXNN rung <= ours | its s | time-to-quality speed-up | "
            f"goal (>= {GOAL:g}x at <= RMSE) |",
            "|---|---|---|---|---|---|---|---|---|---|",
            *(ttq_row(r) for r in recs),
            "",
            "**Time to quality, our N3ARX trained by Levenberg-Marquardt** "
            "(`solver='lm'`: the same structure, objective, initial weights and "
            "validation early stopping, no refit; the estimator's docstring). The same "
            "NARXNN rungs as above (the ladder is a multiple of the Adam run's E and its "
            "cap comes from the Adam time), read against the LM model's RMSE; speed-up = "
            "that rung's time / the LM fit + simulate time. Steps: LM steps taken (the "
            "kept one). Excitation order: of the training record's input about its "
            "mean (`nlsysid.excitation_order`, MATLAB `pexcit`'s measure, capped at "
            "50); 0 = constant.",
            "",
            "| plant | exc. | training input's excitation order | LM steps (kept) | "
            "N3ARX LM RMSE | N3ARX LM s | N3ARX Adam RMSE | Adam s / LM s | cheapest "
            "NARXNN rung <= LM | its s | time-to-quality speed-up | goal (>= "
            f"{GOAL:g}x at <= RMSE) |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
            *(ttq_row_lm(r) for r in recs),
            "",
            *spread_block(spread_rows, spread_lines, args.seed),
            "**Time to quality, LM then LM on the free-run error** (`solver='lm', "
            f"finetune_solver='lm', finetune_steps={FT_STEPS}`: the LM model above, "
            "then Levenberg-Marquardt on the simulation error of the whole training "
            "free run, early-stopped on the validation free run). Same rungs; columns "
            "as in the LM table (steps: fine-tuning steps taken (kept); 'Adam s / LM s' "
            "compares with this fit's time).",
            "",
            "| plant | exc. | training input's excitation order | fine-tuning steps "
            "(kept) | N3ARX LM+ft RMSE | N3ARX LM+ft s | N3ARX Adam RMSE | Adam s / "
            "LM+ft s | cheapest NARXNN rung <= LM+ft | its s | time-to-quality speed-up "
            f"| goal (>= {GOAL:g}x at <= RMSE) |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
            *(ttq_row_lm(r, "lmft") for r in recs),
            "",
            "Every rung: free-run RMSE (fit + simulate seconds); bold: RMSE <= N3ARX fixed.",
            "",
            *ladder_table(recs),
            "",
            "Where a peer does better, and the speed goal:",
            "",
            *notes,
            "",
            *(
                [
                    f"**A step inside the record** (not the paper's protocol). The "
                    "paper's step starts at the first sample, so the training input is "
                    f"constant. Here the step from u_init to u_nom comes at {INSIDE:.0%} "
                    f"of the record (`Step(t_step_fraction={INSIDE})`, Hydra "
                    f"`excitation.t_step_fraction={INSIDE}`); the holdout test is a step "
                    "at another level at the same time. Only the plants whose step "
                    f"changes the input ({cells_of(in_recs)}): the heat exchanger's and "
                    "the column's step records hold u_init = u_nom. Everything else as "
                    "above: our grid chooses the structure again on this record, every "
                    "peer gets it, the same ladders and caps. The excitation order "
                    "measures the rank of the finite record's lag covariance; one step "
                    "inside the record gives "
                    + ", ".join(
                        f"{r['plant']} {r['excitation_order']}" for r in in_recs
                    )
                    + " (cap 50).",
                    "",
                    "| plant | exc. | (na, nb, w) | E | N3ARX grid RMSE | N3ARX fixed RMSE | "
                    "ARX RMSE | FROLS RMSE | NARXNN RMSE | N3ARX grid s | N3ARX fixed s | "
                    "FROLS s | NARXNN s | speed-up vs NARXNN | RMSE ratio vs NARXNN | "
                    "notes |",
                    "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
                    *in_rows,
                    "",
                    "Time to quality, Adam (columns as in the Adam table above):",
                    "",
                    "| plant | exc. | E | N3ARX fixed RMSE | N3ARX fixed s | best NARXNN "
                    "RMSE (rung) | cheapest NARXNN rung <= ours | its s | time-to-quality "
                    f"speed-up | goal (>= {GOAL:g}x at <= RMSE) |",
                    "|---|---|---|---|---|---|---|---|---|---|",
                    *(ttq_row(r) for r in in_recs),
                    "",
                    "Time to quality, LM (columns as in the LM table above):",
                    "",
                    "| plant | exc. | training input's excitation order | LM steps (kept) | "
                    "N3ARX LM RMSE | N3ARX LM s | N3ARX Adam RMSE | Adam s / LM s | "
                    "cheapest NARXNN rung <= LM | its s | time-to-quality speed-up | "
                    f"goal (>= {GOAL:g}x at <= RMSE) |",
                    "|---|---|---|---|---|---|---|---|---|---|---|---|",
                    *(ttq_row_lm(r) for r in in_recs),
                    "",
                    "Time to quality, LM then LM on the free-run error (columns as in "
                    "the LM + fine-tuning table above):",
                    "",
                    "| plant | exc. | training input's excitation order | fine-tuning "
                    "steps (kept) | N3ARX LM+ft RMSE | N3ARX LM+ft s | N3ARX Adam RMSE | "
                    "Adam s / LM+ft s | cheapest NARXNN rung <= LM+ft | its s | "
                    f"time-to-quality speed-up | goal (>= {GOAL:g}x at <= RMSE) |",
                    "|---|---|---|---|---|---|---|---|---|---|---|---|",
                    *(ttq_row_lm(r, "lmft") for r in in_recs),
                    "",
                    *ladder_table(in_recs),
                    "",
                    *in_notes,
                    "",
                    *spread_block(
                        in_spread_rows, in_spread_lines, args.seed, every=True
                    ),
                ]
                if in_recs
                else []
            ),
            f"Scaling (bioreactor PRBS record, lags {LAG}; N3ARX and NARXNN width 16, 10 "
            "epochs, no validation; N3ARX LM the same network, at most 10 LM steps; FROLS "
            "as above; every time the fastest of "
            f"{SCALING_REPEATS} runs, for every method alike): log-log slopes "
            f"{slope_txt}. Figure: `bench/figures/{fig.name}`.",
            "",
            "| samples | N3ARX fit s | N3ARX sim s | N3ARX LM fit s | N3ARX LM sim s | "
            "ARX fit s | ARX sim s | NARXNN fit s | NARXNN sim s | FROLS fit s | "
            "FROLS sim s | notes |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
            *srows,
        ]
    )
    write_section(
        "peers_narx",
        "NARX peers: SysIdentPy FROLS and NARXNN vs N3ARX and ARX",
        body,
        "python bench/peers_narx.py",
    )


if __name__ == "__main__":
    main()
