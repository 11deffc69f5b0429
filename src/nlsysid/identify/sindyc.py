"""SINDYc baseline: the same pipeline on a plain polynomial library (Brunton et al. 2016).

Θ(X, U) is pysindy's ``PolynomialLibrary(degree, include_bias=True)`` over ``[x, u]``
(all monomials up to ``degree``, states and inputs alike; paper Eq. 9 without the
non-polynomial columns), no key terms. A binary input (PRBS) makes ``u^2`` a combination
of ``u`` and the bias; the fit then warns
(:class:`~nlsysid.identify.libraries.CollinearColumnsWarning`) and may split a true
``u`` term between them. Everything else (derivatives per input segment on
training samples, scaling, STLSQ, the λ sweep on free-run training error, the ZOH free
run and divergence handling) is :mod:`nlsysid.identify.sindy`, shared with kSINDYc.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from pysindy import PolynomialLibrary

from nlsysid.identify.constraints import Interval
from nlsysid.identify.libraries import polynomial_combos, polynomial_library
from nlsysid.identify.sindy.base import SINDyBase

# imported at run time so that typing.get_type_hints resolves the hints (config checks)
from nlsysid.plants.base import Plant


class SINDYc(SINDyBase):
    """Plain SINDYc with a polynomial library of degree ``degree`` (2 or 3).

    Parameters
    ----------
    plant : Plant, optional
        Only for names and the output map (found from the data when None).
    degree : int
        Polynomial degree of the library over states and inputs.
    threshold, n_coarse, n_fine, lambda_min, lambda_max, differentiation, fd_order,
    weak_width, refine, n_refine, refine_pool, n_prune, stability_starts, refine_nfev,
    n_ensemble, support, random_state, drop_endpoints, scaling, max_iter, alpha, parsimony,
    select_on, select_samples, rtol, bound_factor, max_seconds
        As for :class:`nlsysid.identify.ksindyc.KSINDYc`.
    """

    name: ClassVar[str] = "sindyc"
    requires_states: ClassVar[bool] = True
    _parameter_constraints: ClassVar[dict[str, Any]] = {
        **SINDyBase._parameter_constraints,
        "degree": [Interval("int", 2, 3)],
    }

    def __init__(
        self,
        plant: Plant | None = None,
        *,
        degree: int = 2,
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
        self.degree = degree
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

    def _make_library(
        self, x: NDArray, u: NDArray
    ) -> tuple[PolynomialLibrary, list[tuple[int, ...]], tuple[Any, ...], list[str]]:
        lib = polynomial_library(self.degree)  # degree checked by check_params
        lib.fit(np.hstack([x, u]))
        names = [*self._state_names_for(x.shape[1]), *self._input_names_for(u.shape[1])]
        return lib, polynomial_combos(lib), (), names

    def _state_names_for(self, n_x: int) -> list[str]:
        if self.plant is not None:
            return list(self.plant.state_names)
        return [f"x{i}" for i in range(n_x)]

    def _input_names_for(self, n_u: int) -> list[str]:
        if self.plant is not None:
            return list(self.plant.input_names)
        return [f"u{j}" for j in range(n_u)]
