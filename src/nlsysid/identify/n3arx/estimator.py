"""The N3ARX estimator: hyperparameters, the fit's sequence of steps, simulation, reports.

The solvers are module-level functions of their own modules (:mod:`.adam`, :mod:`.lm`,
:mod:`.finetune_adam`, :mod:`.finetune_lm`); the structure search is shared with ARX
(:mod:`nlsysid.identify.structure`).
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from nlsysid.data import Trajectory
from nlsysid.identify import structure
from nlsysid.identify.base import IdentificationError, Identifier
from nlsysid.identify.constraints import (
    NO_VALIDATION,
    RANDOM_STATE,
    Boolean,
    InstanceOf,
    Interval,
    Options,
    Sequence,
)
from nlsysid.identify.n3arx.adam import ADAM_PARAMS, train_adam
from nlsysid.identify.n3arx.finetune_adam import FINETUNE_ADAM_PARAMS, finetune_adam
from nlsysid.identify.n3arx.finetune_lm import FINETUNE_LM_PARAMS, finetune_lm
from nlsysid.identify.n3arx.fit_data import DIVERGED, FitData, val_free_run
from nlsysid.identify.n3arx.lm import LM_PARAMS, train_lm
from nlsysid.identify.n3arx.network import free_run, n_weights, one_step_pairs
from nlsysid.identify.n3arx.start import initial
from nlsysid.identify.n3arx.torch_setup import fit_context, seed_sequence, torch_seed
from nlsysid.identify.narx_data import (
    NARX_CONSTRAINTS,
    Lags,
    fitted_record,
    pair_mask,
    prepare_fit,
    scaled_bound,
    validation_split,
)
from nlsysid.identify.narx_data import free_run as narx_free_run
from nlsysid.identify.narx_orders import (
    OrderSpec,
    channel_lags,
    channel_orders,
    is_scalar,
    order_candidates,
)

_POSITIVE_INT = [Interval("int", 1, None)]
_POSITIVE_REAL = [Interval("real", 0, None, closed="neither")]


class N3ARX(Identifier):
    """Neural NARX with one hidden ReLU layer (paper §3.3, Eq. 27), seeded, CPU torch.

    Parameters
    ----------
    plant : Plant or None
        Unused (a black-box method: only ``u`` and ``y`` are used).
    na, nb : int, list of int or None
        Output and input lags; None chooses them on the validation block from
        ``lag_grid`` (``na = nb`` when both are free). A list gives them per channel:
        ``na[j]`` lags of output ``j`` (one per output, each >= 1: the increment form
        needs ``y_j(t-1)``), ``nb[k]`` lags of input ``k`` (one per input; 0: the input
        does not enter). The network has one output per output channel and its free
        run feeds all of them back.
    nk : int or list of int
        Input delay in samples (1: ``u(t-1), ...``; 0: Eq. 27's ``u(t), ...``; a plant
        with dead time takes its delay: ``u(t-nk), ...``); a list gives one per input.
    width : int or None
        Hidden neurons; None chooses from ``width_grid``.
    lag_grid, width_grid : tuple of int
        The validation grid.
    search : {"coordinate", "grid"}
        How the grid is searched when both the lags and the width are free:
        ``"coordinate"`` (default) trains every lag at the middle entry of
        ``width_grid``, then the other widths at the chosen lags (5 of the 9 points of
        the default grid); ``"grid"`` trains every point.
    val_fraction : float
        Share of the training samples held out for early stopping and for choosing the
        grid point (free-run RMSE at those samples).
    val_split : {"end", "random"}
        Which training samples validate: the last ``val_fraction`` of them in time
        (default: tests extrapolation to inputs the fit has not seen, as the hold-out
        test does), or a seeded random subset over the whole record.
    increment : bool
        Predict ``y(t) - y(t-1)`` (default) instead of ``y(t)``.
    linear_term : bool
        Add a linear map of the regressors, initialised at the least-squares (ARX)
        solution, beside the ReLU layer (default True).
    early_stopping : {"free_run", "one_step", "none"}
        Keep the checkpoint with the best validation free-run RMSE (default), the best
        validation one-step loss, or the last epoch.
    eval_every : int
        Epochs between free-run validation checks (a free run of the training record
        costs many Adam steps, so checking every epoch would spend much of the fit on
        checks).
    refit : bool or None
        Train the chosen recipe (grid point, epoch or iteration count) again on all
        training samples. None (default): True with Adam, False with LM (an LM step is
        large, so a count chosen on 80 % of the samples does not carry over to all of
        them the way an epoch count does).
    solver : {"adam", "lm"}
        The one-step training: Adam over mini-batches (default, the replication's;
        :func:`~nlsysid.identify.n3arx.adam.train_adam`), or Levenberg-Marquardt on all
        fitting pairs at once with the exact Jacobian (MATLAB ``trainlm``'s damping
        rule, the default trainer of its NARX networks;
        :func:`~nlsysid.identify.n3arx.lm.train_lm`). Same objective, initial weights and
        early-stopping criterion. With ``"lm"`` the ``"epochs"`` and ``"best_epoch"``
        entries of ``history_`` and ``grid_`` count LM steps, and ``eval_every`` does
        not apply (the validation score is checked after every step).
    epochs, batch_size, learning_rate, weight_decay, lr_decay, patience :
        Adam on the one-step MSE, with cosine decay of the learning rate to 1 % over
        ``epochs`` if ``lr_decay``; stop after ``patience`` epochs without a better
        validation score. The default rate (3e-4) is small on purpose: training starts
        at the least-squares model, and in increment form any offset the first Adam
        steps put into the network is integrated by the free run; with a small rate and
        frequent checks the run moves gradually away from the linear start and early
        stopping can keep the first improvements. ``weight_decay`` (an L2 penalty in
        Adam's gradient) applies to the network's weight matrices only, shrinking the
        model towards its linear term (one PRBS record covers a narrow tube of
        regressors; ``bench/n3arx_decay.py`` compares weaker decays). The decay is in
        standardised units, so on clean records (a linear start's one-step residual far
        below 1) it can outweigh the data term.
    max_iter, lm_patience : int
        LM only: at most ``max_iter`` steps (default 100); stop after ``lm_patience``
        steps without a better validation score (default 8; MATLAB's ``max_fail`` is 6).
    finetune_steps, finetune_horizon, finetune_batch, finetune_lr :
        Optional fine-tuning on the simulation error of ``finetune_batch`` rollouts of
        ``finetune_horizon`` steps for ``finetune_steps`` Adam steps (0: none; gradient
        norm clipped at 1; :func:`~nlsysid.identify.n3arx.finetune_adam.finetune_adam`).
    finetune_solver : {"adam", "lm"}
        How the fine-tuning runs: Adam on truncated rollouts (default, above), or
        Levenberg-Marquardt on the simulation error of the whole free run over the
        training record (output-error training, as MATLAB's closed-loop NARX training;
        :func:`~nlsysid.identify.n3arx.finetune_lm.finetune_lm`), with the exact free-run
        Jacobian, at most ``finetune_steps`` steps, ``lm_patience`` steps without a
        better validation free-run RMSE ending it; ``finetune_horizon``,
        ``finetune_batch`` and ``finetune_lr`` do not apply. Works after either
        ``solver``.
    divergence_factor : float
        Free-run bound, in multiples of the training output range.
    random_state : int, numpy Generator, SeedSequence or None
        Seed of initialisation, batch order and rollout windows.

    Attributes
    ----------
    na_, nb_, nk_, width_ : int (or list of int with lags per channel)
        The chosen structure.
    lags_ : Lags
        The regressor: with lags per channel, their envelope and the columns kept.
    n_warmup_ : int
        ``max(na, nk + nb - 1)`` over the channels.
    weights_ : dict of ndarray
        ``W1 (width, d)``, ``b1 (width,)``, ``W2 (n_y, width)``, ``b2 (n_y,)`` and the
        linear term ``L (n_y, d)`` (zero without ``linear_term``), in standardised units
        (the output predicts the target divided by ``target_scale_``).
    target_scale_ : ndarray (n_y,)
        Standard deviation of the standardised training targets (increments).
    scaler_ : Standardiser
        Channel means and standard deviations of the training samples.
    grid_ : list of dict
        Validation results per grid point.
    history_ : dict
        Epochs, losses, fine-tuning record and wall times of the chosen model.
        ``start_loss`` is the one-step MSE of its initial weights (with ``linear_term``:
        the least-squares ARX) on the fitting pairs, in standardised target units (1:
        the target's variance): how much the one-step data leave the network to fit.

    References
    ----------
    K. S. Narendra and K. Parthasarathy, "Identification and control of dynamical systems
    using neural networks", IEEE Trans. Neural Networks 1 (1990) 4-27 (series-parallel
    training, parallel simulation). The paper's §3.3 and refs. [38-41] therein.
    """

    name = "n3arx"
    _parameter_constraints: ClassVar[dict[str, Any]] = {
        "plant": NO_VALIDATION,
        **NARX_CONSTRAINTS,
        "na": [*NARX_CONSTRAINTS["na"], OrderSpec(1, 1, "a list, one per output,")],
        "nb": [*NARX_CONSTRAINTS["nb"], OrderSpec(0, 1, "a list, one per input,")],
        "nk": [*NARX_CONSTRAINTS["nk"], OrderSpec(0, 1, "a list, one per input,")],
        "width": [None, *_POSITIVE_INT],
        "width_grid": [Sequence(Interval("int", 1, None), allow_empty=True)],
        "search": [Options("coordinate", "grid")],
        "increment": [Boolean()],
        "linear_term": [Boolean()],
        "early_stopping": [Options("free_run", "one_step", "none")],
        "eval_every": _POSITIVE_INT,
        "refit": [None, Boolean()],
        "solver": [Options("adam", "lm")],
        "epochs": _POSITIVE_INT,
        "batch_size": _POSITIVE_INT,
        "learning_rate": _POSITIVE_REAL,
        "weight_decay": [Interval("real", 0, None)],
        "lr_decay": [Boolean()],
        "patience": _POSITIVE_INT,
        "max_iter": _POSITIVE_INT,
        "lm_patience": _POSITIVE_INT,
        "finetune_steps": [Interval("int", 0, None)],
        "finetune_horizon": _POSITIVE_INT,
        "finetune_batch": _POSITIVE_INT,
        "finetune_lr": _POSITIVE_REAL,
        "finetune_solver": [Options("adam", "lm")],
        "random_state": [
            *RANDOM_STATE,
            InstanceOf((np.random.SeedSequence,), "a numpy SeedSequence"),
        ],
    }

    def __init__(
        self,
        plant: Any = None,
        *,
        width: int | None = None,
        na: Any = None,
        nb: Any = None,
        nk: Any = 1,
        lag_grid: tuple[int, ...] = (1, 2, 3),
        width_grid: tuple[int, ...] = (8, 16, 32),
        search: str = "coordinate",
        val_fraction: float = 0.2,
        val_split: str = "end",
        increment: bool = True,
        linear_term: bool = True,
        early_stopping: str = "free_run",
        eval_every: int = 4,
        refit: bool | None = None,
        solver: str = "adam",
        epochs: int = 300,
        batch_size: int = 128,
        learning_rate: float = 3e-4,
        weight_decay: float = 1e-3,
        lr_decay: bool = True,
        patience: int = 60,
        max_iter: int = 100,
        lm_patience: int = 8,
        finetune_steps: int = 0,
        finetune_horizon: int = 100,
        finetune_batch: int = 16,
        finetune_lr: float = 3e-4,
        finetune_solver: str = "adam",
        divergence_factor: float = 100.0,
        random_state: Any = None,
    ) -> None:
        self.plant = plant
        self.na = na
        self.nb = nb
        self.nk = nk
        self.width = width
        self.lag_grid = lag_grid
        self.width_grid = width_grid
        self.search = search
        self.val_fraction = val_fraction
        self.val_split = val_split
        self.increment = increment
        self.linear_term = linear_term
        self.early_stopping = early_stopping
        self.eval_every = eval_every
        self.refit = refit
        self.solver = solver
        self.epochs = epochs
        self.batch_size = batch_size
        self.learning_rate = learning_rate
        self.weight_decay = weight_decay
        self.lr_decay = lr_decay
        self.patience = patience
        self.max_iter = max_iter
        self.lm_patience = lm_patience
        self.finetune_steps = finetune_steps
        self.finetune_horizon = finetune_horizon
        self.finetune_batch = finetune_batch
        self.finetune_lr = finetune_lr
        self.finetune_solver = finetune_solver
        self.divergence_factor = divergence_factor
        self.random_state = random_state

    # ------------------------------------------------------------------ fitting

    def _check_hyperparameters(self) -> None:
        structure.check_lag_grid(self)
        if self.width is None and not list(self.width_grid):
            raise IdentificationError(
                "n3arx: width_grid is empty and width is not given"
            )

    def check_plant(self, plant: Any) -> None:
        """Lags per channel must have the plant's channel counts (checked before any
        simulation; the fit checks them against the data's channels again)."""
        if hasattr(plant, "n_outputs") and hasattr(plant, "n_inputs"):
            self._lag_candidates(plant.n_outputs, plant.n_inputs)

    def _fit(self, trajectory: Trajectory, mask: NDArray) -> None:
        t_start = time.perf_counter()
        # the structure flags as fitted (simulate must not follow a later set_params)
        self.increment_ = bool(self.increment)
        self.linear_term_ = bool(self.linear_term)
        # lags of the wrong shape fail here, before any work
        lag_cands = self._lag_candidates(trajectory.n_outputs, trajectory.n_inputs)
        ys, us = prepare_fit(self, trajectory, mask)
        widths = [self.width] if self.width is not None else list(self.width_grid)
        cands = [(lags, int(w)) for lags in lag_cands for w in widths]
        structure.check_can_choose(
            self.name,
            len(cands),
            self.val_fraction,
            "lags or width",
            "na, nb and width",
        )
        # one child seed per grid point (so a point's result does not depend on the grid),
        # one for the validation subset, one for fine-tuning
        children = seed_sequence(self.random_state).spawn(len(cands) + 2)
        mid, half = scaled_bound(self)
        fit_sel, val_sel = validation_split(
            mask, self.val_fraction, self.val_split, np.random.default_rng(children[-2])
        )
        data = FitData(
            ys=ys,
            us=us,
            mask=mask,
            fit=fit_sel,
            val=val_sel,
            end=int(np.flatnonzero(mask)[-1]) + 1,
            mid=mid,
            half=half,
            increment=self.increment_,
        )
        # every grid point must have at least as many one-step pairs as weights
        sizes = [
            (
                int((pair_mask(mask, lags) & fit_sel).sum()),
                n_weights(lags, w, ys.shape[1], us.shape[1], self.linear_term_),
            )
            for lags, w in cands
        ]
        if not any(p >= k for p, k in sizes):
            self._check_enough(*max(sizes, key=lambda s: s[0] - s[1]))
        self.grid_: list[dict[str, Any]] = []
        with fit_context():
            i_best, chosen, score0 = self._search(
                cands, sizes, (len(lag_cands), len(widths)), data, children
            )
            lags, width = chosen["lags"], chosen["width"]
            weights, ft = chosen["weights"], {"steps": 0}
            ft_seed = torch_seed(children[-1])
            if self.finetune_steps > 0:
                weights, ft = self._finetune(weights, lags, data, score0, ft_seed)
            weights, refit = self._refit(
                weights, chosen, ft, data, torch_seed(children[i_best]), ft_seed
            )
        self.na_, self.nb_, self.nk_ = channel_orders(lags, ys.shape[1], us.shape[1])
        self.width_, self.lags_ = width, lags
        self.n_warmup_ = lags.max_lag
        self.weights_ = {k: v.copy() for k, v in weights.items() if k != "target_scale"}
        self.target_scale_ = weights["target_scale"].copy()
        self.grid_choice_ = i_best
        self.history_ = {
            "epochs": chosen["epochs"],
            "best_epoch": chosen["best_epoch"],
            "train_loss": chosen["train_loss"],
            "start_loss": chosen["start_loss"],
            "val_loss": chosen["val_loss"],
            "val_rmse_one_step_trained": self._to_physical(score0),
            "finetune": ft,
            "refit": refit,
            "fit_seconds": time.perf_counter() - t_start,
        }
        if ft["steps"]:
            self.history_["val_rmse_finetuned"] = self._to_physical(ft["best_score"])

    def _lag_candidates(self, n_outputs: int, n_inputs: int) -> list[Lags]:
        """The regressors to try: scalar lags shared by every channel, or lags per
        channel (:func:`~nlsysid.identify.narx_orders.channel_lags`)."""
        if all(v is None or is_scalar(v) for v in (self.na, self.nb, self.nk)):
            return [
                Lags(a, b, self.nk)
                for a, b in structure.lag_candidates(self.na, self.nb, self.lag_grid)
            ]
        return [
            channel_lags(a, b, self.nk, n_outputs, n_inputs, self.name)
            for a, b in order_candidates(self.na, self.nb, self.lag_grid)
        ]

    def _search(
        self,
        cands: list[tuple[Lags, int]],
        sizes: list[tuple[int, int]],
        shape: tuple[int, int],
        data: FitData,
        children: list[np.random.SeedSequence],
    ) -> tuple[int, dict[str, Any], float]:
        """Train the grid points :func:`~nlsysid.identify.structure.search` visits
        (appending to ``grid_``); the best one's index, result and validation score."""
        trained: dict[int, dict[str, Any] | None] = {}

        def evaluate(i: int) -> float:
            (lags, w), (n_pairs, n_w) = cands[i], sizes[i]
            na, nb, _ = channel_orders(lags, data.ys.shape[1], data.us.shape[1])
            row = {
                "na": na,
                "nb": nb,
                "width": w,
                "n_weights": n_w,
                "n_pairs": n_pairs,
            }
            if n_pairs < n_w:
                self.grid_.append(row | {"status": "skipped"})
                trained[i] = None
                return np.inf
            res = self._train_one(lags, w, data, torch_seed(children[i]))
            score = val_free_run(res["weights"], lags, data)
            trained[i] = res | {"lags": lags, "width": w}
            self.grid_.append(
                row
                | {
                    "status": "ok" if score < DIVERGED else "diverged",
                    "epochs": res["epochs"],
                    "best_epoch": res["best_epoch"],
                    "val_rmse": self._to_physical(score),
                    "seconds": res["seconds"],
                }
            )
            return score

        ranks = structure.search(*shape, self.search, evaluate)
        i_best = structure.best(ranks)
        chosen = trained[i_best]
        if chosen is None:  # pragma: no cover - the size check leaves one trainable
            raise IdentificationError("n3arx: no grid point could be trained")
        return i_best, chosen, ranks[i_best]

    def _train_one(
        self,
        lags: Lags,
        width: int,
        data: FitData,
        seed: int,
        epochs: int | None = None,
    ) -> dict[str, Any]:
        """Series-parallel training of one grid point with early stopping (or, with
        ``epochs`` and no validation samples, exactly ``epochs`` epochs or LM steps)."""
        t0 = time.perf_counter()
        st = initial(lags, width, data, seed, self.linear_term_)
        if self.solver == "lm":
            res = train_lm(
                st,
                lags,
                data,
                iterations=epochs,
                linear_term=self.linear_term_,
                **self._params(LM_PARAMS),
            )
        else:
            res = train_adam(
                st,
                lags,
                data,
                n_epochs=int(self.epochs) if epochs is None else int(epochs),
                linear_term=self.linear_term_,
                **self._params(ADAM_PARAMS),
            )
        return res | {"seconds": time.perf_counter() - t0}

    def _finetune(
        self,
        weights: dict[str, NDArray],
        lags: Lags,
        data: FitData,
        score0: float,
        seed: int,
        n_steps: int | None = None,
    ) -> tuple[dict[str, NDArray], dict[str, Any]]:
        """Fine-tuning on the simulation error by ``finetune_solver``."""
        if self.finetune_solver == "lm":
            return finetune_lm(
                weights,
                lags,
                data,
                score0,
                n_steps=n_steps,
                linear_term=self.linear_term_,
                **self._params(FINETUNE_LM_PARAMS),
            )
        return finetune_adam(
            weights,
            lags,
            data,
            score0,
            seed,
            n_steps=n_steps,
            linear_term=self.linear_term_,
            **self._params(FINETUNE_ADAM_PARAMS),
        )

    def _params(self, names: tuple[str, ...]) -> dict[str, Any]:
        """The hyperparameters ``names`` (a solver's), as keywords."""
        return {k: getattr(self, k) for k in names}

    def _refit(
        self,
        weights: dict[str, NDArray],
        chosen: dict[str, Any],
        ft: dict[str, Any],
        data: FitData,
        seed: int,
        ft_seed: int,
    ) -> tuple[dict[str, NDArray], dict[str, Any] | None]:
        """The validation samples chose the structure, the epoch count and the
        fine-tuning length; train that recipe again on all training samples. The
        refitted model has no validation of its own: it is kept only if its free run
        over the training record stays finite and inside the bound."""
        if not (self._refits() and data.val.any()):
            return weights, None
        lags, width, epochs = chosen["lags"], chosen["width"], chosen["best_epoch"]
        all_data = replace(data, fit=data.mask, val=np.zeros_like(data.mask))
        w_refit = self._train_one(lags, width, all_data, seed, epochs=epochs)["weights"]
        ft_steps = 0
        if ft["steps"] and ft.get("best_step"):
            w_refit, ft_refit = self._finetune(
                w_refit, lags, all_data, np.inf, ft_seed, n_steps=ft["best_step"]
            )
            ft_steps = int(ft_refit["steps"])  # what the replay really ran
        _, k_fail = data.run(w_refit, lags, data.ys[: data.end], data.us[: data.end])
        refit = {"epochs": epochs, "finetune_steps": ft_steps, "kept": k_fail is None}
        return (w_refit if k_fail is None else weights), refit

    def _refits(self) -> bool:
        """``refit``, with None (auto) resolved: True for Adam, False for LM."""
        return self.solver == "adam" if self.refit is None else bool(self.refit)

    def _to_physical(self, score: float) -> float | None:
        """A standardised RMSE (mean over channels) in the unit of output channel 0."""
        ok = np.isfinite(score) and score < DIVERGED
        return float(score * self.scaler_.y_std[0]) if ok else None

    def _run(
        self, weights: dict[str, NDArray], lags: Lags, ys: NDArray, us: NDArray
    ) -> tuple[NDArray, int | None]:
        """Free run in standardised units from the first ``max_lag`` samples of ``ys``."""
        return free_run(weights, lags, ys, us, *scaled_bound(self), self.increment_)

    # ------------------------------------------------------------------ simulation

    def _full_weights(self) -> dict[str, NDArray]:
        return self.weights_ | {"target_scale": self.target_scale_}

    def _simulate(self, trajectory: Trajectory) -> Trajectory:
        return narx_free_run(self, trajectory, self._full_weights())

    def predict_one_step(self, trajectory: Trajectory) -> NDArray:
        """One-step-ahead predictions (series-parallel; label them so in reports).

        The first ``n_warmup_`` rows are the measurements.
        """
        lags, ys, us = fitted_record(self, trajectory)
        phi, _ = one_step_pairs(lags, ys, us, self.increment_)
        k = lags.max_lag
        w = self.weights_
        hidden = np.maximum(phi[k:] @ w["W1"].T + w["b1"], 0)
        out = (hidden @ w["W2"].T + w["b2"] + phi[k:] @ w["L"].T) * self.target_scale_
        if self.increment_:
            out = out + ys[k - 1 : -1]
        pred = trajectory.y.copy()
        pred[k:] = self.scaler_.y_inverse(out)
        return pred

    # ------------------------------------------------------------------ reports

    def summary(self) -> dict[str, Any]:
        """Lags, width, weight count, the validation grid, epochs and fine-tuning."""
        self._check_fitted()

        def clean(v: Any) -> Any:
            if isinstance(v, float) and not np.isfinite(v):
                return None
            if isinstance(v, dict):
                return {k: clean(x) for k, x in v.items()}
            if isinstance(v, list):
                return [clean(x) for x in v]
            if isinstance(v, np.generic):
                return v.item()
            return v

        hist = self.history_
        lags = self.lags_
        phi = f"[y(t-1..t-{lags.na}), u(t-{lags.nk}..t-{lags.nk + lags.nb - 1})]"
        if lags.keep is not None:
            phi += f" columns {list(lags.keep)}"
        return clean(
            {
                "method": self.name,
                "na": self.na_,
                "nb": self.nb_,
                "nk": self.nk_,
                "width": self.width_,
                "activation": "relu",
                "increment": bool(self.increment_),
                "n_weights": self.complexity(),
                "n_warmup": self.n_warmup_,
                "regressor": (
                    f"y(t) = {'y(t-1) + ' if self.increment_ else ''}s [W2 relu(W1 phi + b1)"
                    f" + b2{' + L phi' if self.linear_term_ else ''}], phi = {phi}"
                ),
                "linear_term": self.linear_term_,
                "val_split": self.val_split,
                "epochs": hist["epochs"],
                "best_epoch": hist["best_epoch"],
                # validation free-run RMSE (output unit) of the chosen model before refit
                "val_rmse_one_step_trained": hist["val_rmse_one_step_trained"],
                "val_rmse_finetuned": hist.get("val_rmse_finetuned"),
                "finetune": hist["finetune"],
                "refit": hist["refit"],
                "fit_seconds": hist["fit_seconds"],
                "validation_grid": self.grid_,
            }
        )

    def complexity(self) -> int:
        """Number of weights and biases (the linear term's included when it is used)."""
        self._check_fitted()
        keys = ("W1", "b1", "W2", "b2") + (("L",) if self.linear_term_ else ())
        return int(sum(self.weights_[k].size for k in keys))
