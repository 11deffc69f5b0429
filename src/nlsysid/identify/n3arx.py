"""N3ARX: a NARX model whose map is a one-hidden-layer ReLU network (paper §3.3, Eq. 27).

.. math::

    y(t) = F\\big(y(t-1), \\dots, y(t-n_a),\\; u(t-n_k), \\dots, u(t-n_k-n_b+1)\\big),

    F(\\varphi) = y(t-1) + s\\,\\big[W_2\\,\\mathrm{ReLU}(W_1 \\varphi + b_1) + b_2
    + L\\,\\varphi\\big]

in standardised units: one hidden layer with ReLU, as in the paper, plus a linear term
``L phi`` and the increment form ``y(t-1) + ...`` (``s`` is the fixed scale of the
training increments). Choices the paper leaves open, all hyperparameters with documented
defaults (``replication/deviations.yaml`` lists them):

* **input delay** ``nk = 1``: Eq. 27 includes ``u(t)``, which under zero-order hold carries
  no information about ``y(t)`` of a strictly proper sampled plant (see
  :mod:`nlsysid.identify.narx_data`); ``nk = 0`` gives the printed regressor;
* **increment form** (``increment=True``): the network predicts the standardised step
  ``y(t) - y(t-1)``. The paper's plants are sampled far faster than they settle, so the
  level form spends its capacity on reproducing ``y(t-1)``;
* **linear term** (``linear_term=True``): ``F`` carries a linear map of the regressors
  beside the ReLU layer, as MATLAB's ``nlarx`` output functions do (``LinearFcn``). Training
  starts *exactly* at the least-squares linear model (the ARX of the same regressors): the
  output layer starts at zero. Without it a one-step-trained ReLU network was a much worse
  simulator than ARX on three of the five plants (a free run leaves the narrow tube of
  regressors one PRBS record covers);
* **model size** ("chosen iteratively" in the paper): ``na = nb`` and the hidden width are
  chosen from ``lag_grid x width_grid`` (default {1, 2, 3} x {8, 16, 32}) by the free-run
  RMSE on a validation block, by a coordinate search (every lag at width 16, then widths
  8 and 32 at the chosen lags: 5 trainings instead of 9; ``search="grid"`` trains all): the last ``val_fraction`` (20 %) of the training samples in
  time (``val_split="end"``; ``"random"``, a seeded subset, is the alternative);
* **training**: standardised inputs and outputs (training samples), Adam (or, with
  ``solver="lm"``, Levenberg-Marquardt) on the one-step
  (series-parallel) MSE with an L2 weight decay (1e-3) on the network's weight matrices
  only (so the model shrinks towards its linear term) and a cosine learning-rate decay
  to 1 %, early stopping on the
  *validation free-run RMSE* (checked every ``eval_every`` epochs; epoch 0, the linear
  model, included), then (``refit``, by default with Adam) the chosen recipe (grid
  point, epoch count) is trained again on all training samples; the refit is kept unless
  its free run over the training record diverges;
* **fine-tuning** (optional, ``finetune_steps > 0``): the chosen network is trained further
  on the multi-step simulation error of truncated rollouts (``finetune_horizon`` steps),
  keeping the checkpoint with the lowest validation free-run RMSE (so it never makes it
  worse there); ``summary()`` reports the validation free-run RMSE before and after.
  ``finetune_solver="lm"`` runs Levenberg-Marquardt on the error of the whole free run
  over the training record instead (output-error training) with the exact free-run
  Jacobian of :func:`free_run_sensitivity`: with noisy outputs the one-step
  (equation-error) fit is biased and the output-error fit is not;
* **evaluation**: free-run (parallel) simulation from the first ``n_warmup_ = max lag``
  measured outputs, with the extracted weights in a loop compiled by numba
  (:mod:`nlsysid.identify.narx_loops`; no per-sample torch calls); a free run leaving
  ``divergence_factor`` (100) times the training output range, or becoming non-finite,
  stops with status ``"diverged"``.

Randomness comes only from ``random_state`` through ``torch.Generator`` objects (weight
initialisation, batch order, rollout windows, the random validation subset); torch's global
generator is never touched. During ``fit`` torch runs on one thread with deterministic
algorithms (both restored afterwards), so the same seed gives the same weights bit for bit
on a CPU.
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from nlsysid.blas_threads import one_blas_thread
from nlsysid.data import Trajectory
from nlsysid.identify import mlp_adam
from nlsysid.identify.arx import lag_candidates
from nlsysid.identify.base import IdentificationError, Identifier, is_finite_real
from nlsysid.identify.narx_data import (
    Lags,
    Standardiser,
    check_compatible,
    check_structure,
    check_trajectory,
    divergence_bounds,
    free_run,
    input_regressors,
    output_regressors,
    pair_mask,
    validation_split,
)
from nlsysid.identify.narx_loops import (
    mlp_free_run_kernel,
    sensitivity_recursion_kernel,
)

#: the oldest torch N3ARX runs on: its Adam step calls the fused Adam kernel, which has a
#: CPU implementation from torch 2.4 on (pytorch#123074)
TORCH_MIN = (2, 4)


def _torch() -> Any:
    try:
        import torch
    except ImportError as err:  # pragma: no cover - torch is a dependency here
        raise ImportError("N3ARX needs torch: pip install 'torch>=2.4,<2.14'") from err
    check_torch_version(torch.__version__)
    return torch


def check_torch_version(version: str) -> None:
    """Raise ImportError, naming the requirement, if ``version`` is older than
    :data:`TORCH_MIN` (checked before any fit starts: the failure would otherwise be a
    missing-kernel error in the first Adam step)."""
    match = re.match(r"(\d+)\.(\d+)", version)
    if match is None or (int(match[1]), int(match[2])) < TORCH_MIN:
        raise ImportError(
            f"N3ARX needs torch >= {TORCH_MIN[0]}.{TORCH_MIN[1]} (fused Adam on the CPU), "
            f"found {version}: pip install 'torch>=2.4,<2.14'"
        )


@contextmanager
def _torch_fit_context() -> Iterator[Any]:
    """One thread and deterministic algorithms for the duration of a fit (restored after)."""
    torch = _torch()
    n_threads = torch.get_num_threads()
    det = torch.are_deterministic_algorithms_enabled()
    warn_only = torch.is_deterministic_algorithms_warn_only_enabled()
    # torch.use_deterministic_algorithms also sets torch._inductor's flag, and importing
    # torch._inductor (and torch._dynamo) took 1.1 s (scratch timing, 2-core machine),
    # once per process. Nothing here is compiled, so set the eager flag alone where
    # torch exposes it.
    set_det = getattr(torch._C, "_set_deterministic_algorithms", None)
    if set_det is None:  # pragma: no cover - every torch in the pinned range has it
        set_det = torch.use_deterministic_algorithms
    torch.set_num_threads(1)
    set_det(True, warn_only=False)
    try:
        yield torch
    finally:
        set_det(det, warn_only=warn_only)
        torch.set_num_threads(n_threads)


def _seed_sequence(random_state: Any) -> np.random.SeedSequence:
    if isinstance(random_state, np.random.SeedSequence):
        return random_state
    if isinstance(random_state, np.random.Generator):
        return np.random.SeedSequence(int(random_state.integers(2**63)))
    if random_state is None:
        return np.random.SeedSequence()
    return np.random.SeedSequence(int(random_state))


def _torch_seed(ss: np.random.SeedSequence) -> int:
    return int(ss.generate_state(1, np.uint64)[0] & np.uint64(2**63 - 1))


#: validation score of a free run that diverged (standardised RMSEs are far below it)
_DIVERGED = 1e9


@dataclass(frozen=True)
class _FitData:
    """Standardised training record and its sample sets (fitting / validation)."""

    ys: NDArray
    us: NDArray
    mask: NDArray
    fit: NDArray
    val: NDArray
    end: int  # one past the last training sample: the validation free run stops there


#: pairs per block of the LM normal equations: J'J is summed over blocks this long, so
#: that memory stays O(block x weights) and each block's J stays in the CPU's cache
#: (bench/peers_narx.py's scaling runs: the LM fit's log-log slope was 1.08 with J whole,
#: bench/RESULTS.md at 8945fc3, and 0.93 with these blocks)
_GRAM_ROWS = 4096

#: the weight arrays of the network, in the order of its parameter vector
_NAMES = ("W1", "b1", "W2", "b2", "L")


@dataclass(frozen=True)
class _Start:
    """One-step pairs, target scale and initial weights of one training run."""

    phi: NDArray
    target: NDArray
    fit_ok: NDArray
    val_ok: NDArray
    tscale: NDArray
    init: dict[str, Any]  # torch tensors, keys _NAMES
    start_loss: float  # one-step MSE of ``init`` on the fitting pairs (target units)
    generator: Any  # the torch generator, after the initial draws


def _mlp(w: dict[str, NDArray], x: NDArray) -> tuple[NDArray, NDArray]:
    """One-step map in standardised units, ``W2 relu(z) + b2 + L x`` with
    ``z = W1 x + b1`` (rows of ``x`` are regressor vectors); returns it and ``z``."""
    z = x @ w["W1"].T + w["b1"]
    return np.maximum(z, 0.0) @ w["W2"].T + w["b2"] + x @ w["L"].T, z


def n_weights(
    lags: Lags, width: int, n_outputs: int, n_inputs: int, linear_term: bool = True
) -> int:
    """Weights and biases of the one-hidden-layer network (and of its linear term)."""
    d = lags.n_regressors(n_outputs, n_inputs)
    return (
        width * (d + 1)
        + n_outputs * (width + 1)
        + (n_outputs * d if linear_term else 0)
    )


def mlp_free_run(
    y0: NDArray,
    hidden_drive: NDArray,
    out_drive: NDArray,
    w1y: NDArray,
    w2: NDArray,
    ly: NDArray,
    na: int,
    increment: bool,
    mid: NDArray,
    half: NDArray,
) -> tuple[NDArray, int | None]:
    """Free run of the network in standardised units.

    The parts that depend only on the input are computed for all samples at once:
    ``hidden_drive`` (N, width) ``= W1u phi_u(t) + b1`` and ``out_drive`` (N, n_y)
    ``= Lu phi_u(t) + b2``; the loop adds the parts in the lagged outputs
    ``h = [y(t-1); ...; y(t-na)]``: ``y(t) = W2 relu(hidden_drive + W1y h) + out_drive
    + Ly h (+ y(t-1) in increment form)``, all already in output units. Returns the
    outputs and the first sample that left ``|y - mid| < half`` or became non-finite
    (None if none did); from that sample on the outputs are not written. The loop is
    :func:`~nlsysid.identify.narx_loops.mlp_free_run_kernel` (compiled).
    """
    n = hidden_drive.shape[0]
    n_warm, ny = y0.shape
    y = np.empty((n, ny))
    y[:n_warm] = y0
    hist = y0[n_warm - na : n_warm][::-1].ravel().copy()
    k = mlp_free_run_kernel(
        y,
        n_warm,
        hist,
        np.ascontiguousarray(hidden_drive, dtype=float),
        np.ascontiguousarray(out_drive, dtype=float),
        np.ascontiguousarray(w1y, dtype=float),
        np.ascontiguousarray(w2, dtype=float),
        np.ascontiguousarray(ly, dtype=float),
        bool(increment),
        np.ascontiguousarray(mid - half, dtype=float).reshape(ny),
        np.ascontiguousarray(mid + half, dtype=float).reshape(ny),
    )
    return y, (None if k < 0 else int(k))


@dataclass(frozen=True)
class _LMRun:
    """Outcome of :func:`lm_minimise`."""

    best_p: NDArray  # the kept iterate (the start unless a step beat its score)
    best_step: int
    best_score: float
    last_p: NDArray
    last_f: float
    steps: int
    stop: str  # "max_iter" | "converged" | "patience"


def lm_minimise(
    p: NDArray,
    f: float,
    payload: Any,
    normal_equations: Any,
    evaluate: Any,
    n_iter: int,
    score: Any,
    start_score: float,
    patience: int,
) -> _LMRun:
    """Levenberg-Marquardt with MATLAB ``trainlm``'s damping and early stopping.

    Each step solves ``(a + mu I) step = -grad`` with ``(a, grad) =
    normal_equations(p, payload)`` and evaluates ``p + step`` (``evaluate(q)`` returns
    ``(value, payload)``); while that does not lower ``f`` (or the system is singular)
    ``mu`` grows 10x, after a step that does it shrinks 10x; ``mu`` starts at 1e-3 and
    the run ends ("converged") once it passes 1e10. After every step ``score(p)``
    (lower is better) is compared with the best so far, ``start_score`` being the
    start's; ``patience`` steps without a better one end the run. With ``score`` None
    every step is kept (the last one is the result).
    """
    mu, it, stop = 1e-3, 0, "max_iter"
    best_p, best_it, best, bad = p, 0, start_score, 0
    eye = np.eye(p.size)
    while it < n_iter:
        a, grad = normal_equations(p, payload)
        found = None
        while mu <= 1e10:
            try:
                step = np.linalg.solve(a + mu * eye, -grad)
            except np.linalg.LinAlgError:
                mu *= 10.0
                continue
            q = p + step
            value, new_payload = evaluate(q)
            if value < f:
                found = q
                break
            mu *= 10.0
        if found is None:
            stop = "converged"
            break
        it += 1
        p, f, payload, mu = found, value, new_payload, max(mu * 0.1, 1e-20)
        if score is None:
            best_p, best_it = p, it
            continue
        v = score(p)
        if v < best:
            best_p, best_it, best, bad = p, it, v, 0
        else:
            bad += 1
            if bad >= patience:
                stop = "patience"
                break
    return _LMRun(best_p, best_it, best, p, f, it, stop)


def free_run_sensitivity(
    weights: dict[str, NDArray],
    names: tuple[str, ...],
    y_run: NDArray,
    phi_u: NDArray,
    na: int,
    n_warm: int,
    increment: bool,
) -> NDArray:
    """Jacobian of a free run with respect to the network's parameters (forward mode).

    ``y_run`` (N, n_y) is the free run at ``weights`` (standardised units, the first
    ``n_warm`` samples measured), ``phi_u`` (N, .) its input regressors. With
    ``phi(t) = [y(t-1); ...; y(t-na); phi_u(t)]`` taken from the run itself, the output
    ``y(t) = s [W2 relu(W1 phi + b1) + b2 + L phi] (+ y(t-1))`` has the sensitivity
    recursion ``S(t) = D(t) + sum_i M_i(t) S(t-i)``: ``D`` the derivative at fixed
    ``phi`` (as in one-step training), ``M_i = s (W2 diag(relu') W1_{y,i} + L_{y,i})``
    (``+ I`` for ``i = 1`` in increment form) the derivative through the lagged outputs,
    ``S = 0`` on the measured warm-up. The parts that do not recur are computed for all
    samples at once; the recursion is the compiled
    :func:`~nlsysid.identify.narx_loops.sensitivity_recursion_kernel`. Memory: the
    returned array holds ``N n_y P`` floats (8 bytes each); building it holds the
    per-output blocks and their stacked copy besides, a few such arrays at once.

    Returns
    -------
    ndarray (N, n_y, P)
        ``d y(t) / d p`` for the parameter vector of ``names`` (row-major blocks).
    """
    n, ny = y_run.shape
    w1, b1, w2, ts = (
        weights["W1"],
        weights["b1"],
        weights["W2"],
        weights["target_scale"],
    )
    lin = weights["L"]
    width, d = w1.shape
    nyr = na * ny
    phi = np.hstack([np.nan_to_num(output_regressors(y_run, na)), phi_u])
    z = phi @ w1.T + b1
    act = (z > 0).astype(float)
    h = z * act
    blocks_of: dict[str, list[NDArray]] = {k: [] for k in names}
    m = np.empty((n, ny, nyr))
    for k in range(ny):
        g = act * (ts[k] * w2[k])  # d y_k / d b1
        blocks_of["W1"].append((g[:, :, None] * phi[:, None, :]).reshape(n, -1))
        blocks_of["b1"].append(g)
        one = np.zeros((n, ny, width))
        one[:, k] = ts[k] * h
        blocks_of["W2"].append(one.reshape(n, -1))
        one = np.zeros((n, ny))
        one[:, k] = ts[k]
        blocks_of["b2"].append(one)
        if "L" in blocks_of:
            one = np.zeros((n, ny, d))
            one[:, k] = ts[k] * phi
            blocks_of["L"].append(one.reshape(n, -1))
        m[:, k] = g @ w1[:, :nyr] + ts[k] * lin[k, :nyr]
    if increment:
        m[:, np.arange(ny), np.arange(ny)] += 1.0
    sens = np.stack(
        [np.hstack([blocks_of[name][k] for name in names]) for k in range(ny)], axis=1
    )
    sens[:n_warm] = 0.0
    sensitivity_recursion_kernel(
        sens, np.ascontiguousarray(m.reshape(n, ny, na, ny)), n_warm
    )
    return sens


class N3ARX(Identifier):
    """Neural NARX with one hidden ReLU layer (paper §3.3, Eq. 27), seeded, CPU torch.

    Parameters
    ----------
    plant : Plant or None
        Unused (a black-box method: only ``u`` and ``y`` are used).
    na, nb : int or None
        Output and input lags; None chooses them on the validation block from
        ``lag_grid`` (``na = nb`` when both are free).
    nk : int
        Input delay in samples (1: ``u(t-1), ...``; 0: Eq. 27's ``u(t), ...``; a plant
        with dead time takes its delay: ``u(t-nk), ...``).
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
        Epochs between free-run validation checks (default 4: one free run of the
        training record costs about as much as twenty Adam steps, so checking every 2
        epochs spent a large share of the fit on checks; ``bench/bench_n3arx.py``
        measures the default).
    refit : bool or None
        Train the chosen recipe (grid point, epoch or iteration count) again on all
        training samples. None (default): True with Adam, False with LM (an LM step is
        large, so a count chosen on 80 % of the samples does not carry over to all of
        them the way an epoch count does).
    solver : {"adam", "lm"}
        The one-step training: Adam over mini-batches (default, the replication's), or
        Levenberg-Marquardt on all fitting pairs at once with the exact Jacobian
        (MATLAB ``trainlm``'s damping rule, the default trainer of its NARX networks;
        see ``_train_one_lm``). Same objective, initial weights and early-stopping
        criterion. With ``"lm"`` the ``"epochs"`` and ``"best_epoch"`` entries of
        ``history_`` and ``grid_`` count LM steps, and ``eval_every`` does not apply
        (the validation score is checked after every step).
    epochs, batch_size, learning_rate, weight_decay, lr_decay, patience :
        Adam on the one-step MSE, with cosine decay of the learning rate to 1 % over
        ``epochs`` if ``lr_decay``; stop after ``patience`` epochs without a better
        validation score. The default rate (3e-4) is small on purpose: training starts
        at the least-squares model, and in increment form any offset the first Adam steps
        put into the network is integrated by the free run (measured on the heat
        exchanger: after one epoch at 3e-3 the free run was off by thousands of °F, and
        early stopping then never found a checkpoint better than epoch 0); with 3e-4 and
        frequent checks the run moves gradually away from the linear start and
        early stopping can keep the first improvements. ``weight_decay`` (an L2 penalty
        in Adam's gradient) applies to the network's weight matrices only, shrinking the
        model towards its linear term (one PRBS record covers a narrow tube of
        regressors). Measured over seeds 0-2 on every paper cell and the step-inside
        cells (``bench/n3arx_decay.py``, RESULTS.md): without it Adam's hold-out RMSE
        is 1.55x the default's in geometric mean on the step records and 1.13x on the
        step-inside records, and 0.91x on PRBS, with single runs up to 52x worse;
        with ``solver="lm"`` a weaker decay helps on PRBS (0.48-0.54x) and
        hurts on the step records (1.5-2.7x). The decay is in standardised units, so
        on clean records (a linear start's one-step residual far below 1) it can
        outweigh the data term.
    max_iter, lm_patience : int
        LM only: at most ``max_iter`` steps (default 100); stop after ``lm_patience``
        steps without a better validation score (default 8; MATLAB's ``max_fail`` is 6).
    finetune_steps, finetune_horizon, finetune_batch, finetune_lr :
        Optional fine-tuning on the simulation error of ``finetune_batch`` rollouts of
        ``finetune_horizon`` steps for ``finetune_steps`` Adam steps (0: none; gradient
        norm clipped at 1).
    finetune_solver : {"adam", "lm"}
        How the fine-tuning runs: Adam on truncated rollouts (default, above), or
        Levenberg-Marquardt on the simulation error of the whole free run over the
        training record (output-error training, as MATLAB's closed-loop NARX training),
        with the exact free-run Jacobian (:func:`free_run_sensitivity`), at most
        ``finetune_steps`` steps, ``lm_patience`` steps without a better validation
        free-run RMSE ending it; ``finetune_horizon``, ``finetune_batch`` and
        ``finetune_lr`` do not apply. Works after either ``solver``.
    divergence_factor : float
        Free-run bound, in multiples of the training output range.
    random_state : int, numpy Generator, SeedSequence or None
        Seed of initialisation, batch order and rollout windows.

    Attributes
    ----------
    na_, nb_, nk_, width_ : int
        The chosen structure.
    n_warmup_ : int
        ``max(na, nk + nb - 1)``.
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

    def __init__(
        self,
        plant: Any = None,
        *,
        na: int | None = None,
        nb: int | None = None,
        nk: int = 1,
        width: int | None = None,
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

    # ------------------------------------------------------------------ checks

    def _check_hyperparameters(self) -> None:
        def pos_int(name: str, v: Any, allow_zero: bool = False) -> None:
            ok = isinstance(v, int | np.integer) and not isinstance(v, bool)
            if not ok or v < (0 if allow_zero else 1):
                lim = ">= 0" if allow_zero else ">= 1"
                raise IdentificationError(
                    f"n3arx: {name} must be an integer {lim}, got {v!r}"
                )

        for name in (
            "epochs",
            "batch_size",
            "patience",
            "max_iter",
            "lm_patience",
            "finetune_horizon",
            "finetune_batch",
        ):
            pos_int(name, getattr(self, name))
        pos_int("finetune_steps", self.finetune_steps, allow_zero=True)
        widths = [self.width] if self.width is not None else list(self.width_grid)
        if not widths:
            raise IdentificationError(
                "n3arx: width_grid is empty and width is not given"
            )
        for w in widths:
            pos_int("width" if self.width is not None else "width_grid entry", w)
        if self.early_stopping not in ("free_run", "one_step", "none"):
            raise IdentificationError(
                "n3arx: early_stopping must be 'free_run', 'one_step' or 'none', got "
                f"{self.early_stopping!r}"
            )
        if self.solver not in ("adam", "lm"):
            raise IdentificationError(
                f"n3arx: solver must be 'adam' or 'lm', got {self.solver!r}"
            )
        if self.finetune_solver not in ("adam", "lm"):
            raise IdentificationError(
                "n3arx: finetune_solver must be 'adam' or 'lm', got "
                f"{self.finetune_solver!r}"
            )
        if self.refit not in (None, True, False):
            raise IdentificationError(
                f"n3arx: refit must be true, false or null (auto), got {self.refit!r}"
            )
        for name in ("learning_rate", "finetune_lr"):
            v = getattr(self, name)
            if not (is_finite_real(v) and v > 0):
                raise IdentificationError(f"n3arx: {name} must be positive, got {v!r}")
        pos_int("eval_every", self.eval_every)
        wd = self.weight_decay
        if not (is_finite_real(wd) and wd >= 0):
            raise IdentificationError(
                f"n3arx: weight_decay must be a finite number >= 0, got {wd!r}"
            )
        if self.search not in ("coordinate", "grid"):
            raise IdentificationError(
                f"n3arx: search must be 'coordinate' or 'grid', got {self.search!r}"
            )
        check_structure(self)

    # ------------------------------------------------------------------ fitting

    def _fit(self, trajectory: Trajectory, mask: NDArray) -> None:
        t_start = time.perf_counter()
        # the structure flags as fitted (simulate must not follow a later set_params)
        self.increment_ = bool(self.increment)
        self.linear_term_ = bool(self.linear_term)
        self.dt_ = check_trajectory(trajectory, self.name)
        y, u = trajectory.y, trajectory.u
        ny, nu = trajectory.n_outputs, trajectory.n_inputs
        self.n_inputs_, self.n_outputs_ = nu, ny
        self.scaler_ = Standardiser.fit(y, u, mask)
        self.mid_, self.half_ = divergence_bounds(
            y, mask, float(self.divergence_factor)
        )

        widths = [self.width] if self.width is not None else list(self.width_grid)
        lag_pairs = lag_candidates(self.na, self.nb, self.lag_grid)
        n_lag = len(lag_pairs)
        cands = [(Lags(a, b, self.nk), int(w)) for a, b in lag_pairs for w in widths]
        if len(cands) > 1 and self.val_fraction <= 0:
            raise IdentificationError(
                "n3arx: choosing lags or width needs a validation split (val_fraction > 0) "
                "or fixed na, nb and width"
            )
        # one child seed per grid point (so a point's result does not depend on the grid),
        # one for the validation subset, one for fine-tuning
        children = _seed_sequence(self.random_state).spawn(len(cands) + 2)
        fit_sel, val_sel = validation_split(
            mask, self.val_fraction, self.val_split, np.random.default_rng(children[-2])
        )
        data = _FitData(
            ys=self.scaler_.y(y),
            us=self.scaler_.u(u),
            mask=mask,
            fit=fit_sel,
            val=val_sel,
            end=int(np.flatnonzero(mask)[-1]) + 1,
        )

        # every grid point must have at least as many one-step pairs as weights
        sizes = []
        for lags, w in cands:
            n_pairs = int((pair_mask(mask, lags) & fit_sel).sum())
            sizes.append((n_pairs, n_weights(lags, w, ny, nu, bool(self.linear_term_))))
        if not any(p >= k for p, k in sizes):
            p, k = max(sizes, key=lambda s: s[0] - s[1])
            self._check_enough(p, k)

        self.grid_: list[dict[str, Any]] = []
        # per candidate index: the trained result (None: skipped) and validation score
        trained: dict[int, dict[str, Any] | None] = {}
        ranks: dict[int, float] = {}
        with _torch_fit_context() as torch:

            def train(indices: list[int]) -> None:
                for i in indices:
                    if i in trained:
                        continue
                    (lags, w), (n_pairs, n_w) = cands[i], sizes[i]
                    row: dict[str, Any] = {
                        "na": lags.na,
                        "nb": lags.nb,
                        "width": w,
                        "n_weights": n_w,
                        "n_pairs": n_pairs,
                    }
                    if n_pairs < n_w:
                        self.grid_.append(row | {"status": "skipped"})
                        trained[i], ranks[i] = None, np.inf
                        continue
                    res = self._train_one(
                        torch, lags, w, data, _torch_seed(children[i])
                    )
                    score = self._val_free_run(res["weights"], lags, data)
                    trained[i], ranks[i] = res | {"lags": lags, "width": w}, score
                    self.grid_.append(
                        row
                        | {
                            "status": "ok" if score < _DIVERGED else "diverged",
                            "epochs": res["epochs"],
                            "best_epoch": res["best_epoch"],
                            "val_rmse": self._to_physical(score),
                            "seconds": res["seconds"],
                        }
                    )

            def best_of() -> int:
                # lowest score; among equals the first candidate (the smaller model)
                return min(ranks, key=lambda i: (ranks[i], i))

            if self.search == "grid" or len(widths) == 1 or n_lag == 1:
                train(list(range(len(cands))))
            else:
                # coordinate search: the lags at the middle width, then the other
                # widths at the chosen lags (lags x 1 + widths - 1 points, not the
                # product); candidates are ordered lag-major, width-minor
                mid = len(widths) // 2
                train([k * len(widths) + mid for k in range(n_lag)])
                k_best = best_of() // len(widths)
                train([k_best * len(widths) + j for j in range(len(widths))])
            best = best_of()
            chosen = trained[best]
            if chosen is None:  # pragma: no cover - the size check leaves one trainable
                raise IdentificationError("n3arx: no grid point could be trained")
            lags, width = chosen["lags"], chosen["width"]
            weights = chosen["weights"]
            score0 = ranks[best]
            ft: dict[str, Any] = {"steps": 0}
            if self.finetune_steps > 0:
                weights, ft = self._finetune(
                    torch, weights, lags, data, score0, _torch_seed(children[-1])
                )
            refit: dict[str, Any] | None = None
            if self._refits() and data.val.any():
                # the validation samples chose the structure, the epoch count and the
                # fine-tuning length; train that recipe again on all training samples
                all_data = replace(data, fit=data.mask, val=np.zeros_like(data.mask))
                seed = _torch_seed(children[best])
                res = self._train_one(
                    torch, lags, width, all_data, seed, epochs=chosen["best_epoch"]
                )
                w_refit = res["weights"]
                ft_steps = 0
                if ft["steps"] and ft.get("best_step"):
                    w_refit, ft_refit = self._finetune(
                        torch,
                        w_refit,
                        lags,
                        all_data,
                        np.inf,
                        _torch_seed(children[-1]),
                        n_steps=ft["best_step"],
                    )
                    ft_steps = int(ft_refit["steps"])  # what the replay really ran
                # the refitted model has no validation of its own: keep it only if its
                # free run over the training record stays finite and inside the bound
                _, k_fail = self._run(
                    w_refit, lags, data.ys[: data.end], data.us[: data.end]
                )
                refit = {
                    "epochs": chosen["best_epoch"],
                    "finetune_steps": ft_steps,
                    "kept": k_fail is None,
                }
                if k_fail is None:
                    weights = w_refit
        self.na_, self.nb_, self.nk_, self.width_ = lags.na, lags.nb, lags.nk, width
        self.n_warmup_ = lags.max_lag
        self.weights_ = {k: v.copy() for k, v in weights.items() if k != "target_scale"}
        self.target_scale_ = weights["target_scale"].copy()
        self.grid_choice_ = best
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

    def _refits(self) -> bool:
        """``refit``, with None (auto) resolved: True for Adam, False for LM."""
        return self.solver == "adam" if self.refit is None else bool(self.refit)

    def _to_physical(self, score: float) -> float | None:
        """A standardised RMSE (mean over channels) in the unit of output channel 0."""
        ok = np.isfinite(score) and score < _DIVERGED
        return float(score * self.scaler_.y_std[0]) if ok else None

    def _pairs(self, lags: Lags, ys: NDArray, us: NDArray) -> tuple[NDArray, NDArray]:
        phi = np.hstack(
            [output_regressors(ys, lags.na), input_regressors(us, lags.nb, lags.nk)]
        )
        target = ys - phi[:, : ys.shape[1]] if self.increment_ else ys
        return phi, target

    def _start(
        self, torch: Any, lags: Lags, width: int, data: _FitData, seed: int
    ) -> _Start:
        """One-step pairs, target scale and initial weights of one training run.

        Both solvers start from the same point: PyTorch's ``nn.Linear`` initialisation
        drawn from a generator seeded with ``seed`` and, with the linear term, the
        least-squares linear model with a zero output layer.
        """
        ok = pair_mask(data.mask, lags)
        fit_ok, val_ok = ok & data.fit, ok & data.val
        phi, target = self._pairs(lags, data.ys, data.us)
        # standardise the target too (increments are small): the solver and the init
        # see O(1)
        tscale = target[fit_ok].std(axis=0)
        tscale = np.where(tscale > 1e-12, tscale, 1.0)
        g = torch.Generator().manual_seed(seed)
        d, ny = phi.shape[1], data.ys.shape[1]
        dt = torch.float64

        def uniform(shape: tuple[int, ...], bound: float) -> Any:
            return (torch.rand(shape, generator=g, dtype=dt) * 2 - 1) * bound

        # PyTorch's nn.Linear initialisation, drawn from our generator
        init = {
            "W1": uniform((width, d), d**-0.5),
            "b1": uniform((width,), d**-0.5),
            "W2": uniform((ny, width), width**-0.5),
            "b2": uniform((ny,), width**-0.5),
        }
        if self.linear_term_:
            # start exactly at the least-squares linear model (the ARX of these
            # regressors): the output layer starts at zero, as in residual networks (any
            # offset of the network would be integrated by the increment form)
            a = np.hstack([phi[fit_ok], np.ones((int(fit_ok.sum()), 1))])
            theta, *_ = np.linalg.lstsq(a, target[fit_ok] / tscale, rcond=None)
            init["L"] = torch.tensor(theta[:-1].T.copy(), dtype=dt)
            init["W2"].zero_()
            init["b2"].copy_(torch.as_tensor(theta[-1], dtype=dt))
        else:
            init["L"] = torch.zeros((ny, d), dtype=dt)
        with np.errstate(all="ignore"):
            pred, _ = _mlp({k: v.numpy() for k, v in init.items()}, phi[fit_ok])
            start_loss = float(np.mean((pred - target[fit_ok] / tscale) ** 2))
        return _Start(phi, target, fit_ok, val_ok, tscale, init, start_loss, g)

    def _train_one(
        self,
        torch: Any,
        lags: Lags,
        width: int,
        data: _FitData,
        seed: int,
        epochs: int | None = None,
    ) -> dict[str, Any]:
        """Series-parallel training of one grid point with early stopping (or, with
        ``epochs`` and no validation samples, exactly ``epochs`` epochs)."""
        if self.solver == "lm":
            return self._train_one_lm(torch, lags, width, data, seed, iterations=epochs)
        n_epochs = int(self.epochs) if epochs is None else int(epochs)
        t0 = time.perf_counter()
        st = self._start(torch, lags, width, data, seed)
        tscale, g, dt = st.tscale, st.generator, torch.float64
        x_fit = torch.as_tensor(st.phi[st.fit_ok], dtype=dt)
        y_fit = torch.as_tensor(st.target[st.fit_ok] / tscale, dtype=dt)
        x_val = torch.as_tensor(st.phi[st.val_ok], dtype=dt)
        y_val = torch.as_tensor(st.target[st.val_ok] / tscale, dtype=dt)
        has_val = x_val.shape[0] > 0
        w = [st.init[k] for k in _NAMES]
        n_trained = 5 if self.linear_term_ else 4
        # weight decay shrinks the network towards zero, i.e. the model towards its
        # linear term: an L2 penalty 0.5 wd |W|^2 on the weight matrices in the loss,
        # which is Adam's (coupled) weight decay on them alone; the linear term and the
        # biases are not decayed. Gradients written out and one fused Adam kernel
        # (mlp_adam): the steps of autograd + torch.optim.Adam(fused=True), bit for
        # bit, at under a quarter of their cost on small batches (140 against 609 us
        # a step at 800 pairs, width 32, batch 128: scratch timing).
        wd = float(self.weight_decay)
        opt = mlp_adam.FusedAdam(torch, w[:n_trained])

        def forward(x: Any) -> Any:
            return mlp_adam.forward(w, x)

        def snapshot() -> list[Any]:
            return [p.clone() for p in w]

        def as_numpy(state: list[Any]) -> dict[str, NDArray]:
            out = {
                k: v.numpy().astype(float).copy()
                for k, v in zip(_NAMES, state, strict=True)
            }
            return out | {"target_scale": tscale}

        keep_last = self.early_stopping == "none" or not has_val
        free_run = self.early_stopping == "free_run" and bool(data.val.any())

        def val_score() -> float:
            """The early-stopping criterion (lower is better)."""
            if free_run:
                return self._val_free_run(as_numpy(snapshot()), lags, data)
            if keep_last:  # no early stopping: every epoch "improves", the last is kept
                return -float(len(train_hist))
            with torch.no_grad():
                v = torch.mean((forward(x_val) - y_val) ** 2).item()
            return v if np.isfinite(v) else np.inf

        n = x_fit.shape[0]
        bs = min(int(self.batch_size), n)
        every = int(self.eval_every) if free_run else 1
        train_hist: list[float] = []
        # epoch 0: the initial model (the linear least-squares fit, with linear_term)
        best_val, best_state, best_epoch, bad = val_score(), snapshot(), 0, 0
        epoch = 0
        lr = float(self.learning_rate)
        for epoch in range(1, n_epochs + 1):
            if self.lr_decay:
                # cosine annealing to 1 % over ``epochs`` (the refit follows the same
                # schedule): late epochs move little, so the free-run quality of
                # successive checkpoints stops jumping about
                frac = (epoch - 1) / max(int(self.epochs), 1)
                lr = float(
                    self.learning_rate
                    * (0.01 + 0.99 * 0.5 * (1 + np.cos(np.pi * frac)))
                )
            perm = torch.randperm(n, generator=g)
            # one gather per epoch; the batches are then contiguous slices of it
            x_ep, y_ep = x_fit[perm], y_fit[perm]
            total = 0.0
            # no autograd anywhere in the loop: inference mode skips its dispatch
            with torch.inference_mode():
                for i in range(0, n, bs):
                    x_b, y_b = x_ep[i : i + bs], y_ep[i : i + bs]
                    mse, grads = mlp_adam.loss_and_grads(
                        torch, w, x_b, y_b, wd, n_trained
                    )
                    opt.step(grads, lr)
                    total += mse.item() * x_b.shape[0]
            train_hist.append(total / n)
            if not np.isfinite(train_hist[-1]):
                break
            if epoch % every and epoch != n_epochs:
                continue
            vl = val_score()
            if vl < best_val:
                best_val, best_epoch, bad = vl, epoch, 0
                best_state = snapshot()
            else:
                bad += every
                if bad >= self.patience:
                    break
        with torch.no_grad():
            one_step = (
                torch.mean((forward(x_val) - y_val) ** 2).item() if has_val else None
            )
        return {
            "weights": as_numpy(best_state),
            "epochs": epoch,
            "best_epoch": best_epoch,
            "train_loss": train_hist[best_epoch - 1] if best_epoch else None,
            "start_loss": st.start_loss,
            "val_loss": best_val,
            "val_one_step_last": one_step,
            "seconds": time.perf_counter() - t0,
        }

    def _train_one_lm(
        self,
        torch: Any,
        lags: Lags,
        width: int,
        data: _FitData,
        seed: int,
        iterations: int | None = None,
    ) -> dict[str, Any]:
        """Levenberg-Marquardt on the one-step objective (``solver="lm"``).

        Minimises Adam's objective, ``mean((F(phi) - y)^2) + 0.5 wd (|W1|^2 + |W2|^2)``
        in standardised units, from the same initial weights, with the exact Jacobian of
        the network (piecewise linear in ``W1``, ``b1`` through the ReLU) and MATLAB
        ``trainlm``'s damping rule: ``mu`` starts at 1e-3, shrinks 10x after a step that
        lowers the objective and grows 10x until one does; the run ends when ``mu``
        passes 1e10 (no step helps: converged), after ``max_iter`` steps or after
        ``lm_patience`` steps without a better validation score (checked after every
        step, the start included). With ``iterations`` (the refit) exactly that many
        steps are taken and the last is kept.
        """
        t0 = time.perf_counter()
        st = self._start(torch, lags, width, data, seed)
        x_fit, y_fit = st.phi[st.fit_ok], st.target[st.fit_ok] / st.tscale
        x_val, y_val = st.phi[st.val_ok], st.target[st.val_ok] / st.tscale
        n, d = x_fit.shape
        ny = y_fit.shape[1]
        names = _NAMES if self.linear_term_ else _NAMES[:4]
        init = {k: v.numpy().astype(float) for k, v in st.init.items()}
        shapes = [init[k].shape for k in names]
        cuts = np.cumsum([0] + [int(np.prod(sh)) for sh in shapes])
        n_p = int(cuts[-1])
        decay = np.zeros(n_p, dtype=bool)  # the weight matrices: L2-penalised
        for k in ("W1", "W2"):
            j = names.index(k)
            decay[cuts[j] : cuts[j + 1]] = True
        wd = float(self.weight_decay)
        pen = 0.5 * wd * decay.astype(float)
        scale = 1.0 / np.sqrt(n * ny)

        def unpack(p: NDArray) -> dict[str, NDArray]:
            parts = zip(names, cuts[:-1], cuts[1:], shapes, strict=True)
            w = {k: p[a:b].reshape(sh) for k, a, b, sh in parts}
            if not self.linear_term_:
                w["L"] = init["L"]
            return w

        def residual(p: NDArray, x: NDArray, y: NDArray) -> NDArray:
            with np.errstate(all="ignore"):
                return _mlp(unpack(p), x)[0] - y

        def objective(p: NDArray) -> float:
            r = residual(p, x_fit, y_fit)
            with np.errstate(all="ignore"):
                f = float(np.sum(r * r)) * scale**2 + float(pen @ (p * p))
            return f if np.isfinite(f) else np.inf

        def normal_equations(p: NDArray, _: Any = None) -> tuple[NDArray, NDArray]:
            """Gauss-Newton matrix J'J (+ penalty) and gradient J'r (+ penalty), summed
            over blocks of ``_GRAM_ROWS`` pairs so that J is never held whole."""
            w = unpack(p)
            jtj = np.diag(pen)
            grad = pen * p
            for a in range(0, n, _GRAM_ROWS):
                xb, yb = x_fit[a : a + _GRAM_ROWS], y_fit[a : a + _GRAM_ROWS]
                nb = xb.shape[0]
                pred, z = _mlp(w, xb)
                r = (pred - yb) * scale
                h, act = np.maximum(z, 0.0), (z > 0).astype(float)
                for k in range(ny):
                    # d pred_k / d (W1, b1, W2, b2[, L]); W2, b2, L act on output k only
                    gk = act * w["W2"][k]  # d pred_k / d b1
                    j_w2, j_b2 = np.zeros((nb, ny, width)), np.zeros((nb, ny))
                    j_w2[:, k], j_b2[:, k] = h, 1.0
                    blocks = [
                        (gk[:, :, None] * xb[:, None, :]).reshape(nb, -1),
                        gk,
                        j_w2.reshape(nb, -1),
                        j_b2,
                    ]
                    if self.linear_term_:
                        j_l = np.zeros((nb, ny, d))
                        j_l[:, k] = xb
                        blocks.append(j_l.reshape(nb, -1))
                    jk = np.hstack(blocks) * scale
                    jtj = jtj + jk.T @ jk
                    grad = grad + jk.T @ r[:, k]
            return jtj, grad

        def weights_of(p: NDArray) -> dict[str, NDArray]:
            w = unpack(p)
            return {k: np.array(w[k], dtype=float) for k in _NAMES} | {
                "target_scale": st.tscale
            }

        def mse(p: NDArray, x: NDArray, y: NDArray) -> float:
            with np.errstate(all="ignore"):
                v = float(np.mean(residual(p, x, y) ** 2))
            return v if np.isfinite(v) else np.inf

        def one_step(p: NDArray) -> float:
            return mse(p, x_val, y_val)

        select = iterations is None and x_val.shape[0] > 0
        select &= self.early_stopping != "none"
        free_run = self.early_stopping == "free_run" and bool(data.val.any())

        def val_score(p: NDArray) -> float:
            if free_run:
                return self._val_free_run(weights_of(p), lags, data)
            return one_step(p)

        n_iter = int(self.max_iter) if iterations is None else int(iterations)
        p = np.concatenate([init[k].ravel() for k in names])
        with one_blas_thread():
            run = lm_minimise(
                p,
                objective(p),
                None,
                normal_equations,
                lambda q: (objective(q), None),
                n_iter,
                val_score if select else None,
                val_score(p) if select else np.nan,
                int(self.lm_patience),
            )
        return {
            "weights": weights_of(run.best_p),
            "epochs": run.steps,
            "best_epoch": run.best_step,
            "train_loss": mse(run.best_p, x_fit, y_fit),
            "start_loss": st.start_loss,
            "val_loss": run.best_score if select else None,
            "val_one_step_last": one_step(run.last_p) if x_val.shape[0] else None,
            "stop": run.stop,
            "seconds": time.perf_counter() - t0,
        }

    def _run(
        self, weights: dict[str, NDArray], lags: Lags, ys: NDArray, us: NDArray
    ) -> tuple[NDArray, int | None]:
        """Free run in standardised units from the first ``max_lag`` samples of ``ys``."""
        n_y_reg = lags.na * ys.shape[1]
        w1, b1 = weights["W1"], weights["b1"]
        ts = weights["target_scale"]
        w2 = weights["W2"] * ts[:, None]
        lin = weights["L"] * ts[:, None]
        phi_u = np.nan_to_num(input_regressors(us, lags.nb, lags.nk))
        hidden_drive = phi_u @ w1[:, n_y_reg:].T + b1
        out_drive = phi_u @ lin[:, n_y_reg:].T + weights["b2"] * ts
        mid_s = (self.mid_ - self.scaler_.y_mean) / self.scaler_.y_std
        half_s = self.half_ / self.scaler_.y_std
        return mlp_free_run(
            ys[: lags.max_lag],
            hidden_drive,
            out_drive,
            np.ascontiguousarray(w1[:, :n_y_reg]),
            w2,
            np.ascontiguousarray(lin[:, :n_y_reg]),
            lags.na,
            bool(self.increment_),
            mid_s,
            half_s,
        )

    def _val_free_run(
        self, weights: dict[str, NDArray], lags: Lags, data: _FitData
    ) -> float:
        """Standardised free-run RMSE (mean over channels) at the validation samples.

        The run starts at the record's first sample, as the test free run does, and runs
        to the last training sample. A run that diverges scores ``_DIVERGED`` plus the
        share of the record it did not reach.
        """
        end = data.end
        score = data.val[:end].copy()
        score[: lags.max_lag] = False
        if not score.any():
            return np.inf
        yf, k_fail = self._run(weights, lags, data.ys[:end], data.us[:end])
        if k_fail is not None:
            # ranked after every run that survives; among diverged runs, later is better
            # (so that early stopping and fine-tuning can climb out of an unstable start)
            return _DIVERGED + (end - k_fail) / end
        e = yf[score] - data.ys[:end][score]
        return float(np.sqrt(np.mean(e**2, axis=0)).mean())

    def _finetune(
        self,
        torch: Any,
        weights: dict[str, NDArray],
        lags: Lags,
        data: _FitData,
        score0: float,
        seed: int,
        n_steps: int | None = None,
    ) -> tuple[dict[str, NDArray], dict[str, Any]]:
        """Multi-step (simulation-error) fine-tuning over truncated rollouts.

        A rollout starts at ``s`` from measured lags ``y(s-1..s-na)`` that are fitting
        samples and runs ``finetune_horizon`` steps; the loss is the mean squared
        standardised error at the fitting samples it passes (validation and test samples
        carry no weight). Every ``finetune_steps // 10`` steps the validation free-run
        RMSE is measured and the best checkpoint (the one-step-trained weights included)
        is kept. With ``finetune_solver="lm"``: :meth:`_finetune_lm`.
        """
        if self.finetune_solver == "lm":
            return self._finetune_lm(weights, lags, data, score0, n_steps)
        t0 = time.perf_counter()
        ys, ny, na = data.ys, data.ys.shape[1], lags.na
        horizon = max(1, min(int(self.finetune_horizon), data.end - lags.max_lag))
        lag_ok = np.ones(ys.shape[0], dtype=bool)
        for i in range(1, na + 1):
            lag_ok[i:] &= data.fit[:-i]
        lag_ok[: lags.max_lag] = False
        lag_ok[data.end - horizon + 1 :] = False
        starts = np.flatnonzero(lag_ok)
        record: dict[str, Any] = {"steps": 0, "horizon": horizon, "best_score": score0}
        if starts.size == 0:
            record["note"] = "no rollout window has fitting samples as its initial lags"
            return weights, record
        dt = torch.float64
        u_reg = torch.as_tensor(
            np.nan_to_num(input_regressors(data.us, lags.nb, lags.nk)), dtype=dt
        )
        y_t = torch.as_tensor(ys, dtype=dt)
        w_t = torch.as_tensor(data.fit, dtype=dt)
        ts = torch.as_tensor(weights["target_scale"], dtype=dt)
        names = ("W1", "b1", "W2", "b2", "L")
        params = [torch.tensor(weights[k], dtype=dt, requires_grad=True) for k in names]
        w1, b1, w2, b2, lin = params
        if not self.linear_term_:
            lin.requires_grad_(False)
        trainable = [p for p in params if p.requires_grad]
        opt = torch.optim.Adam(trainable, lr=self.finetune_lr, fused=True)
        g = torch.Generator().manual_seed(seed)
        starts_t = torch.as_tensor(starts)
        steps_ar = torch.arange(horizon)
        lag_ar = torch.arange(1, na + 1)
        best_w, best_score = weights, score0
        # without validation samples (the refit) run exactly n_steps and keep the end
        select = bool(data.val.any())
        n_steps = int(self.finetune_steps) if n_steps is None else int(n_steps)
        every = max(1, int(self.finetune_steps) // 10)
        best_step = 0
        losses: list[float] = []
        for step in range(1, n_steps + 1):
            pick = starts_t[
                torch.randint(starts.size, (int(self.finetune_batch),), generator=g)
            ]
            idx = pick[:, None] + steps_ar[None, :]  # (B, H) target times
            hist = y_t[pick[:, None] - lag_ar[None, :]].reshape(pick.shape[0], na * ny)
            outs = []
            for k in range(horizon):
                phi = torch.cat([hist, u_reg[idx[:, k]]], dim=1)
                v = (torch.relu(phi @ w1.T + b1) @ w2.T + b2 + phi @ lin.T) * ts
                if self.increment_:
                    v = v + hist[:, :ny]
                outs.append(v)
                hist = torch.cat([v, hist[:, : (na - 1) * ny]], dim=1)
            pred = torch.stack(outs, dim=1)  # (B, H, n_y)
            wgt = w_t[idx][..., None]
            loss = torch.sum(wgt * (pred - y_t[idx]) ** 2) / torch.clamp(
                wgt.sum() * ny, min=1
            )
            opt.zero_grad()
            loss.backward()
            # recurrent rollouts can have exploding gradients: clip the step's norm
            torch.nn.utils.clip_grad_norm_(trainable, 1.0)
            opt.step()
            losses.append(loss.item())
            if not np.isfinite(losses[-1]):
                break
            if step % every == 0 or step == n_steps:
                cand = {
                    k: p.detach().numpy().astype(float).copy()
                    for k, p in zip(names, params, strict=True)
                }
                cand["target_scale"] = weights["target_scale"]
                s = self._val_free_run(cand, lags, data)
                if s < best_score or not select:
                    best_w, best_score, best_step = cand, s, step
        record |= {
            "steps": len(losses),
            "final_loss": losses[-1] if losses else None,
            "best_score": best_score,
            "improved": best_w is not weights,
            "best_step": best_step,
            "seconds": time.perf_counter() - t0,
        }
        return best_w, record

    def _finetune_lm(
        self,
        weights: dict[str, NDArray],
        lags: Lags,
        data: _FitData,
        score0: float,
        n_steps: int | None = None,
    ) -> tuple[dict[str, NDArray], dict[str, Any]]:
        """Levenberg-Marquardt on the free-run (simulation) error of the training record.

        The objective is the mean squared standardised error of the free run from the
        record's first sample at the fitting samples it passes (in output units, not in
        the one-step objective's target units: in increment form the target scale is
        small, so the same penalty ``0.5 wd (|W1|^2 + |W2|^2)`` weighs more here than in
        one-step training; the Adam fine-tuning has none); its Jacobian comes from
        :func:`free_run_sensitivity`. A step whose free run leaves the divergence bound
        counts as no improvement (the damping grows). ``mu``'s rule, the stop past 1e10
        and ``lm_patience`` on the validation free-run RMSE (checked after every step;
        the starting weights, with score ``score0``, are kept unless a step beats them)
        are ``_train_one_lm``'s. Without validation samples (the refit) exactly
        ``n_steps`` steps run and the last is kept.
        """
        t0 = time.perf_counter()
        end, m0 = data.end, lags.max_lag
        ys, us = data.ys[:end], data.us[:end]
        ny = ys.shape[1]
        names = _NAMES if self.linear_term_ else _NAMES[:4]
        shapes = [weights[k].shape for k in names]
        cuts = np.cumsum([0] + [int(np.prod(sh)) for sh in shapes])
        n_p = int(cuts[-1])
        pen = np.zeros(n_p)
        for k in ("W1", "W2"):
            j = names.index(k)
            pen[cuts[j] : cuts[j + 1]] = 0.5 * float(self.weight_decay)
        phi_u = np.nan_to_num(input_regressors(us, lags.nb, lags.nk))
        scored = data.fit[:end].copy()
        scored[:m0] = False
        idx = np.flatnonzero(scored)
        record: dict[str, Any] = {"steps": 0, "solver": "lm", "best_score": score0}
        if idx.size == 0:
            record["note"] = "no fitting sample after the warm-up"
            return weights, record
        scale = 1.0 / np.sqrt(idx.size * ny)

        def weights_of(p: NDArray) -> dict[str, NDArray]:
            parts = zip(names, cuts[:-1], cuts[1:], shapes, strict=True)
            w = {k: p[a:b].reshape(sh).copy() for k, a, b, sh in parts}
            if not self.linear_term_:
                w["L"] = weights["L"]
            return w | {"target_scale": weights["target_scale"]}

        def run(p: NDArray) -> tuple[float, NDArray | None]:
            """Objective and free run (inf and None if the run leaves the bound)."""
            with np.errstate(all="ignore"):
                y_run, k_fail = self._run(weights_of(p), lags, ys, us)
                if k_fail is not None:
                    return np.inf, None
                r = (y_run[idx] - ys[idx]) * scale
                f = float(np.sum(r * r) + pen @ (p * p))
            return (f, y_run) if np.isfinite(f) else (np.inf, None)

        def normal_equations(p: NDArray, y_run: NDArray) -> tuple[NDArray, NDArray]:
            sens = free_run_sensitivity(
                weights_of(p), names, y_run, phi_u, lags.na, m0, bool(self.increment_)
            )
            jac = sens[idx].reshape(-1, n_p) * scale
            r = ((y_run[idx] - ys[idx]) * scale).ravel()
            return jac.T @ jac + np.diag(pen), jac.T @ r + pen * p

        select = bool(data.val.any())
        n_iter = int(self.finetune_steps) if n_steps is None else int(n_steps)
        p = np.concatenate([np.asarray(weights[k], dtype=float).ravel() for k in names])
        f, y_run = run(p)
        if y_run is None:  # the start itself leaves the bound: nothing to linearise
            record |= {
                "final_loss": None,
                "improved": False,
                "best_step": 0,
                "stop": "start diverged",
            }
            return weights, record | {"seconds": time.perf_counter() - t0}

        def val_score(q: NDArray) -> float:
            return self._val_free_run(weights_of(q), lags, data)

        with one_blas_thread():
            res = lm_minimise(
                p,
                f,
                y_run,
                normal_equations,
                run,
                n_iter,
                val_score if select else None,
                score0,
                int(self.lm_patience),
            )
        kept = res.best_step > 0
        best_w = weights_of(res.best_p) if kept else weights
        record |= {
            "steps": res.steps,
            "final_loss": res.last_f if res.steps else None,
            "best_score": res.best_score,
            "improved": kept,
            "best_step": res.best_step,
            "stop": res.stop,
            "seconds": time.perf_counter() - t0,
        }
        return best_w, record

    # ------------------------------------------------------------------ simulation

    def _full_weights(self) -> dict[str, NDArray]:
        return self.weights_ | {"target_scale": self.target_scale_}

    def _simulate(self, trajectory: Trajectory) -> Trajectory:
        return free_run(self, trajectory, self._full_weights())

    def predict_one_step(self, trajectory: Trajectory) -> NDArray:
        """One-step-ahead predictions (series-parallel; label them so in reports).

        The first ``n_warmup_`` rows are the measurements.
        """
        self._check_fitted()
        check_compatible(
            trajectory, self.name, self.n_inputs_, self.n_outputs_, self.dt_
        )
        lags = Lags(self.na_, self.nb_, self.nk_)
        ys, us = self.scaler_.y(trajectory.y), self.scaler_.u(trajectory.u)
        phi, _ = self._pairs(lags, ys, us)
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
                    f" + b2{' + L phi' if self.linear_term_ else ''}], phi = "
                    f"[y(t-1..t-{self.na_}), u(t-{self.nk_}..t-{self.nk_ + self.nb_ - 1})]"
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
