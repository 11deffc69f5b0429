"""kSINDYc: SINDy with control on the plant's key-term library (paper §3.1, Algorithm 1).

The candidate library is Θ(X, U) of Eq. 16 / Table 3 (:class:`KeyTermLibrary`: the
plant's ``library_terms`` vocabulary plus its key nonlinear terms ``k_nl``); the sparse
regression is STLSQ (Eq. 17) with λ chosen by the coarse-then-fine sweep of Algorithm 1 on
the free-run simulation error of the training data. The shared pipeline (derivatives per
input segment from training samples only, column scaling, the sweep, the zero-order-hold
free run, divergence handling) is documented in :mod:`nlsysid.identify.sindy`.

Algorithm 1, step by step: 3-5 (Θ from X, U and the key terms) is
:class:`nlsysid.identify.libraries.KeyTermLibrary`; 6 (X-dot) is
:func:`nlsysid.identify.sindy.derivatives.zoh_derivatives`; 7-8 (STLS, Eq. 17) is
pysindy's ``STLSQ`` with ``unbias=True``; the "coarse sweep of λ" and the RMSE of step 11
are the sweep scored by free-run RMSE (``sweep_``; ``summary()["sweep_table"]``).

Example
-------
Off the invariant line ``X + Yxs S = Yxs Sin`` (on it, ``Sin D - S D = X D / Yxs`` and a
4-term model fits the data equally well), the true equations come back:

>>> import numpy as np, nlsysid
>>> from nlsysid.signals import PRBS
>>> from nlsysid.simulate import simulate_excitation
>>> plant = nlsysid.plants.get("bioreactor")
>>> rng = np.random.default_rng(0)
>>> data = simulate_excitation(plant, PRBS(), rng=rng, x0=(1.0, 0.5))
>>> model = nlsysid.methods.get("ksindyc", plant=plant).fit(data)
>>> print("\\n".join(model.equations(4)))  # doctest: +SKIP
dX/dt = -1 X D + 0.53 X mu(S)
dS/dt = 4 D - 1 S D - 1.325 X mu(S)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, ClassVar

from numpy.typing import NDArray

from nlsysid.identify.base import IdentificationError
from nlsysid.identify.constraints import InstanceOf, Options
from nlsysid.identify.constraints import Sequence as SequenceOf
from nlsysid.identify.libraries import VOCABULARY, KeyTermLibrary, LibraryError
from nlsysid.identify.sindy.base import SINDyBase

# imported at run time (not under TYPE_CHECKING) so that typing.get_type_hints, which
# the config checker uses, resolves the hyperparameters' hints
from nlsysid.plants.base import KeyTerm, Plant


class KSINDYc(SINDyBase):
    """Key-term SINDYc (paper Algorithm 1).

    Parameters
    ----------
    plant : Plant
        Required: its key terms (evaluated with its parameters on physical states), its
        ``library_terms`` and its names.
    library_terms : sequence of str, optional
        Vocabulary override (``"1", "x", "u", "xx", "xx_cross", "x2", "xu", "uu", "k",
        "xk", "uk"``; :mod:`nlsysid.identify.libraries`); None = ``plant.library_terms``.
    key_terms : sequence of KeyTerm, optional
        Key-term override (``KeyTerm(name, f)`` around module-level functions
        ``f(x, u, plant) -> (N,)`` or ``(N, m)``, evaluated with the plant's parameters;
        anything else is an error naming the term); None = ``plant.key_terms``.
    threshold : float, optional
        Fixed λ (skips the sweep). None = sweep.
    n_coarse, n_fine : int
        Points of the coarse log grid on [lambda_min, lambda_max] and of the fine grid
        between the neighbours of the best coarse λ.
    lambda_min, lambda_max : float
        The sweep's range (paper: 0 < λ <= 10).
    differentiation : {"auto", "fd", "smoothed_fd", "weak"}
        How the regression sees ``dx/dt``: pysindy ``FiniteDifference`` or
        ``SmoothedFiniteDifference`` per input segment (window chosen from the data), or
        the derivative-free weak form (:mod:`nlsysid.identify.sindy.weak`). ``"auto"``
        (default): smoothed finite differences when the record is noisy, plain ones when
        it is not, by the noise level estimated from the record
        (:mod:`nlsysid.identify.sindy.noise_level`).
    fd_order : int
        Stencil accuracy order.
    weak_width : int or None
        Samples per test function of the weak form; None: a tenth of the training
        samples (pysindy's default support).
    refine : {"auto", True, False}
        Output-error refinement of the chosen support's coefficients and the training
        initial state (:mod:`nlsysid.identify.sindy.refine`); ``"auto"``: on a noisy
        record only.
    n_refine : int
        How many refinements the pool gets (``refine_pool``); the choice is then made
        again among the refined models by their free-run error.
    refine_pool : {"best", "sparsity"}
        Which of the sweep's supports are refined: ``"best"``, the choice and the next
        best by their free-run error before refinement; ``"sparsity"``, the choice, then
        a bisection over the sweep's sparser support sizes for the sparsest one whose
        refined error is within the parsimony slack
        (:func:`nlsysid.identify.sindy.refine.refine_candidates`).
    n_prune : int
        Refinements spent on backward elimination after the refinement (0: none): the
        terms the refined model's Gauss-Newton approximation predicts to be removable
        within the parsimony slack are removed and the rest refined again; a reduced
        model is kept only if its free-run error stays within the slack
        (:mod:`nlsysid.identify.sindy.elimination`).
    stability_starts : int
        Initial states from which the refined choice's free run must stay bounded (0: no
        check): half the measured states at input switches of the training record, half
        drawn in its box. A model that fails is passed over for the next refined one
        (:mod:`nlsysid.identify.sindy.stability`); only read where the refinement runs.
    refine_nfev : int
        Residual evaluations of each refinement's least-squares search.
    n_ensemble : int
        Bags of the ensemble at the chosen λ (0: none): inclusion probability and interval
        of every library term (``ensemble_``, ``summary()["ensemble"]``, and the
        ``ensemble/...`` metrics of :meth:`extra_metrics`).
    support : {"sweep", "ensemble"}
        The sweep's choice, or the terms in at least half the bags (least squares on
        them; needs ``n_ensemble >= 1``).
    random_state : int, Generator or None
        Seed of the bags.
    drop_endpoints : {"auto", True, False}
        Drop the one-sided-stencil rows at each input segment's ends (True), keep them
        (False), or fit both and keep whichever free-runs better on the training data
        ("auto"; :mod:`nlsysid.identify.sindy`, step 1).
    scaling : bool
        RMS column and derivative scaling of the regression (λ then in scaled units).
    max_iter : int
        STLSQ iterations (``unbias=True`` always).
    alpha : float or "auto"
        Ridge weight relative to unit-RMS columns. ``"auto"`` (default): 1e-12 on a clean
        record (damps only numerically degenerate directions), 0.05 (pysindy's STLSQ
        default) on a noisy one, by the estimated noise level.
    parsimony : float
        Relative error slack within which the sparsest candidate is preferred.
    select_on : {"states", "output"}
        Which free-run errors choose λ.
    select_samples : int or None
        The λ sweep's free runs cover at most this many samples from the first
        training sample (default 100 000; None: all). Keeps the fit's cost linear in
        the record length (:mod:`nlsysid.identify.sindy.selection`).
    rtol : float
        Integrator tolerance of the free runs (LSODA).
    bound_factor : float
        A free run is "diverged" once a state leaves ``max|x_train| + bound_factor *
        range(x_train)``.
    max_seconds : float or None
        Optional wall-clock cap per free run. Default None: the deterministic stop, a
        budget of right-hand-side evaluations, bounds every run, and a wall-clock cap
        makes results depend on the machine and its load (a slow healthy run is stopped
        as "diverged").

    Attributes
    ----------
    coef_, coef_scaled_, lambda_, sweep_, feature_names_, library_, segment_ends_,
    train_error_, n_warmup_
        See :class:`nlsysid.identify.sindy.base.SINDyBase`.
    """

    name: ClassVar[str] = "ksindyc"
    requires_states: ClassVar[bool] = True
    _parameter_constraints: ClassVar[dict[str, Any]] = {
        **SINDyBase._parameter_constraints,
        "library_terms": [None, SequenceOf(Options(*VOCABULARY))],
        "key_terms": [
            None,
            SequenceOf(
                InstanceOf(
                    (Callable,), "a key term (a callable f(x, u, plant) -> array)"
                ),
                allow_empty=True,
            ),
        ],
    }

    def __init__(
        self,
        plant: Plant | None = None,
        *,
        library_terms: Sequence[str] | None = None,
        key_terms: Sequence[KeyTerm] | None = None,
        threshold: float | None = None,
        n_coarse: int = 11,
        n_fine: int = 8,
        lambda_min: float = 1e-4,
        lambda_max: float = 10.0,
        differentiation: str = "auto",
        fd_order: int = 6,
        weak_width: int | None = None,
        refine: bool | str = "auto",
        n_refine: int = 1,
        refine_pool: str = "best",
        n_prune: int = 0,
        stability_starts: int = 0,
        refine_nfev: int = 20,
        n_ensemble: int = 0,
        support: str = "sweep",
        random_state: int | None = 0,
        drop_endpoints: bool | str = "auto",
        scaling: bool = True,
        max_iter: int = 20,
        alpha: float | str = "auto",
        parsimony: float = 0.01,
        select_on: str = "states",
        select_samples: int | None = 100_000,
        rtol: float = 1e-8,
        bound_factor: float = 100.0,
        max_seconds: float | None = None,
    ) -> None:
        self.plant = plant
        self.library_terms = library_terms
        self.key_terms = key_terms
        self.threshold = threshold
        self.n_coarse = n_coarse
        self.n_fine = n_fine
        self.lambda_min = lambda_min
        self.lambda_max = lambda_max
        self.differentiation = differentiation
        self.fd_order = fd_order
        self.weak_width = weak_width
        self.refine = refine
        self.n_refine = n_refine
        self.refine_pool = refine_pool
        self.n_prune = n_prune
        self.stability_starts = stability_starts
        self.refine_nfev = refine_nfev
        self.n_ensemble = n_ensemble
        self.support = support
        self.random_state = random_state
        self.drop_endpoints = drop_endpoints
        self.scaling = scaling
        self.max_iter = max_iter
        self.alpha = alpha
        self.parsimony = parsimony
        self.select_on = select_on
        self.select_samples = select_samples
        self.rtol = rtol
        self.bound_factor = bound_factor
        self.max_seconds = max_seconds

    def check_plant(self, plant: Any) -> None:
        """kSINDYc builds its library on key terms: the plant's or ``key_terms``."""
        if self.key_terms is None and not getattr(plant, "key_terms", ()):
            raise IdentificationError(
                f"ksindyc builds its library on the plant's key terms, but plant "
                f"{getattr(plant, 'name', plant)} declares no key_terms "
                "(give method.key_terms, or choose another method)"
            )

    def _make_library(
        self, x: NDArray, u: NDArray
    ) -> tuple[KeyTermLibrary, list[tuple[int, ...]], tuple[Any, ...], list[str]]:
        if self.plant is None:
            raise IdentificationError(
                "ksindyc needs plant= (its key terms and library vocabulary)"
            )
        terms = None if self.library_terms is None else tuple(self.library_terms)
        kts = None if self.key_terms is None else tuple(self.key_terms)
        lib = KeyTermLibrary(self.plant, terms=terms, key_terms=kts)
        try:
            lib.fit_xu(x, u)
        except LibraryError as err:
            raise IdentificationError(f"ksindyc: {err}") from err
        return lib, list(lib.combos_), lib._kts(), lib.base_names()
