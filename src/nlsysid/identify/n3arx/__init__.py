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
  beside the ReLU layer, as MATLAB's ``nlarx`` output functions do (``LinearFcn``).
  Training starts *exactly* at the least-squares linear model (the ARX of the same
  regressors): the output layer starts at zero. Without it a one-step-trained ReLU
  network simulated worse than ARX on some plants (a free run leaves the narrow tube of
  regressors one PRBS record covers);
* **model size** ("chosen iteratively" in the paper): ``na = nb`` and the hidden width are
  chosen from ``lag_grid x width_grid`` (default {1, 2, 3} x {8, 16, 32}) by the free-run
  RMSE on a validation block, by a coordinate search (every lag at width 16, then widths
  8 and 32 at the chosen lags: 5 trainings instead of 9; ``search="grid"`` trains all;
  :mod:`nlsysid.identify.structure`): the last ``val_fraction`` (20 %) of the training
  samples in time (``val_split="end"``; ``"random"``, a seeded subset, is the
  alternative);
* **training**: standardised inputs and outputs (training samples), Adam
  (:mod:`.adam`) or, with ``solver="lm"``, Levenberg-Marquardt (:mod:`.lm`) on the
  one-step (series-parallel) MSE with an L2 weight decay (1e-3) on the network's weight
  matrices only (so the model shrinks towards its linear term) and a cosine learning-rate
  decay to 1 %, early stopping on the *validation free-run RMSE* (checked every
  ``eval_every`` epochs; epoch 0, the linear model, included), then (``refit``, by
  default with Adam) the chosen recipe (grid point, epoch count) is trained again on all
  training samples; the refit is kept unless its free run over the training record
  diverges;
* **fine-tuning** (optional, ``finetune_steps > 0``): the chosen network is trained further
  on the multi-step simulation error of truncated rollouts (``finetune_horizon`` steps,
  :mod:`.finetune_adam`), keeping the checkpoint with the lowest validation free-run RMSE
  (so it never makes it worse there); ``summary()`` reports the validation free-run RMSE
  before and after. ``finetune_solver="lm"`` runs Levenberg-Marquardt on the error of the
  whole free run over the training record instead (output-error training,
  :mod:`.finetune_lm`) with the exact free-run Jacobian of
  :func:`~nlsysid.identify.n3arx.network.free_run_sensitivity`: with noisy outputs the
  one-step (equation-error) fit is biased and the output-error fit is not;
* **evaluation**: free-run (parallel) simulation from the first ``n_warmup_ = max lag``
  measured outputs, with the extracted weights in a loop compiled by numba
  (:mod:`nlsysid.identify.narx_loops`; no per-sample torch calls); a free run leaving
  ``divergence_factor`` (100) times the training output range, or becoming non-finite,
  stops with status ``"diverged"``.

Randomness comes only from ``random_state`` (:mod:`.torch_setup`).

Modules: :mod:`.estimator` (the :class:`N3ARX` class), :mod:`.network` (the network, its
free run and free-run Jacobian), :mod:`.fit_data` (the standardised record and its
validation score), :mod:`.start` (the initial weights every solver starts from),
:mod:`.adam`, :mod:`.lm`, :mod:`.finetune_adam`, :mod:`.finetune_lm` (the solvers),
:mod:`.mlp_adam` (Adam's step without autograd) and :mod:`.torch_setup`.
"""

from nlsysid.identify.n3arx.estimator import N3ARX
from nlsysid.identify.n3arx.network import (
    PARAM_NAMES,
    free_run_sensitivity,
    mlp_free_run,
    n_weights,
)
from nlsysid.identify.n3arx.torch_setup import TORCH_MIN, check_torch_version

__all__ = [
    "N3ARX",
    "PARAM_NAMES",
    "TORCH_MIN",
    "check_torch_version",
    "free_run_sensitivity",
    "mlp_free_run",
    "n_weights",
]
