"""The SysIdentPy peers (FROLS, NARXNN in two recipes), the scaling they share with
our fit, and the epoch ladder that reads one NARXNN training out at several budgets."""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from bench.harness import clock
from bench.peers_narx.cells import score
from nlsysid import protocols
from nlsysid.identify.n3arx import N3ARX

#: ladder multiples of E before the climb goes on by doubling
LADDER = (0.25, 0.5, 1, 2, 4, 8, 16)
#: the climb stops at a rung costing more than CAP_RATIO x our fixed time or CAP_S seconds
CAP_RATIO, CAP_S = 20.0, 30.0
#: SysIdentPy's documented NARXNN recipe: the epochs at which it is read (2000: the how-to)
DOC_EPOCHS = (125, 250, 500, 1000, 2000)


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
            _, t_fit, _ = clock(model.fit, X=u_tr, y=y_tr)
            yh, t_sim, _ = clock(model.predict, X=u_te, y=y_te)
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


def fmt_rung(g: dict, r_ours: float) -> str:
    txt = f"{g['rmse']:.4g} ({g['fit'] + g['sim']:.2f})"
    return f"**{txt}**" if g["rmse"] <= r_ours else txt
