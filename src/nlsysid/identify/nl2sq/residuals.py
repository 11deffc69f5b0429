"""NL2SQ's residuals (paper Eqs. 20-21) and their Jacobian (Eq. 23) for one fit.

A trial ``q`` becomes the plant ``plant.replace(**theta)`` and an initial state
(:class:`~nlsysid.identify.nl2sq.parameters.Transform`); its free run under the training
input gives the residuals, scaled simulated minus measured outputs at the training samples.
With forward sensitivities one stacked integration gives the residuals and the Jacobian
together (:func:`~nlsysid.identify.sensitivity.integrate_sensitivities`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from nlsysid.identify.nl2sq.budget import IntegrationBudget, StopTally
from nlsysid.identify.nl2sq.parameters import Transform
from nlsysid.identify.sensitivity import integrate_sensitivities
from nlsysid.plants.base import PlantConfigError
from nlsysid.simulate import integrate_zoh

#: value given to every residual of a trial parameter set whose simulation failed or blew
#: up (scaled units: a good fit has residuals of order 1e-3, a 30 % error of order 1-10)
PENALTY = 1e3


def blowup_bound(plant: Any, x0: NDArray) -> NDArray:
    """States beyond this are a blow-up (1e6 times the typical magnitude)."""
    return 1e6 * np.maximum(plant.scale, np.abs(x0))


def integration_budget(est: Any) -> IntegrationBudget:
    """The stop rules of the estimator's integrations: ``max_rhs_evals_per_sample``
    evaluations per sample (plus a fixed allowance) and the ``max_seconds`` valve."""
    return IntegrationBudget(est.max_rhs_evals_per_sample, est.max_seconds)


def free_run(
    plant: Any,
    t: NDArray,
    u: NDArray,
    x0: NDArray,
    est: Any,
    budget: IntegrationBudget | None = None,
) -> tuple[NDArray, str, str]:
    """The plant's free run from ``x0`` under the estimator's ``rtol``, ``atol`` (times
    the state scale) and evaluation budget (``budget``, default the estimator's), with
    the plant's analytic Jacobian and the blow-up bound: ``(x, status, message)`` of
    :func:`~nlsysid.simulate.integrate_zoh`."""
    budget = (budget or integration_budget(est)).arm(np.size(t))
    return integrate_zoh(
        budget.wrap(plant.rhs),
        t,
        u,
        x0,
        jac=plant.jacobian_x,
        rtol=est.rtol,
        atol=est.atol * plant.scale,
        bound=blowup_bound(plant, x0),
    )


class _FitContext:
    """Residuals and Jacobian of one NL2SQ problem; counts the integrations.

    ``est`` is the estimator (its integrator settings), ``plant`` the model it fits
    (default ``est.plant``; another under a model mismatch, :mod:`nlsysid.mismatch`);
    :meth:`start` sets the parameterisation and initial state of each start.
    """

    def __init__(
        self,
        est: Any,
        names: tuple[str, ...],
        t: NDArray,
        u: NDArray,
        mask: NDArray,
        y: NDArray,
        y_scale: NDArray,
        plant: Any = None,
    ) -> None:
        self.est = est
        self.plant = est.plant if plant is None else plant
        self.names = names
        self.t, self.u, self.mask, self.y = t, u, mask, y
        self.y_scale = y_scale
        self.C = self.plant.output_matrix()
        self.n_solves = 0
        self.budget = integration_budget(est)
        #: integrations stopped by the evaluation count and by the wall clock
        self.stops = StopTally()
        self.transform: Transform
        self.x0_fixed: NDArray
        self._cache: tuple[NDArray, NDArray] | None = None

    def start(self, transform: Transform, x0_fixed: NDArray) -> None:
        """Begin a start: its parameterisation and (unless estimated) initial state."""
        self.transform, self.x0_fixed = transform, x0_fixed
        self._cache = None

    # one trial parameter set -> (plant, x0) or None when inadmissible
    def _model(self, q: NDArray) -> tuple[Any, NDArray] | None:
        theta = self.transform.theta(q)
        if not np.all(np.isfinite(theta)):
            return None
        try:
            plant = self.plant.replace(
                **{n: float(v) for n, v in zip(self.names, theta, strict=True)}
            )
        except PlantConfigError:
            return None
        x0 = self.transform.x0(q)
        x0 = self.x0_fixed if x0 is None else x0
        try:
            plant.check_state(x0)
        except ValueError:
            return None
        return plant, x0

    def _residual(self, x: NDArray) -> NDArray:
        y = x @ self.C.T
        r = ((y - self.y) / self.y_scale)[self.mask].ravel()
        return np.where(np.isfinite(r), r, PENALTY)

    def _atol(self, plant: Any) -> NDArray:
        return self.est.atol * plant.scale

    def fun_plain(self, q: NDArray) -> NDArray:
        """Residuals alone (one integration): for the difference Jacobians."""
        m = self._model(q)
        if m is None:
            return np.full(int(self.mask.sum()) * self.C.shape[0], PENALTY)
        plant, x0 = m
        self.n_solves += 1
        x, _, _ = free_run(plant, self.t, self.u, x0, self.est, self.budget)
        self.stops.add(self.budget)
        return self._residual(x)

    def _sens(self, q: NDArray) -> tuple[NDArray, NDArray]:
        nq = q.size
        n_res = int(self.mask.sum()) * self.C.shape[0]
        m = self._model(q)
        if m is None:
            return np.full(n_res, PENALTY), np.zeros((n_res, nq))
        plant, x0 = m
        tr = self.transform
        self.n_solves += 1
        try:
            res = integrate_sensitivities(
                plant,
                self.names,
                self.t,
                self.u,
                x0,
                dtheta_dq=tr.dtheta_dq(q),
                s0=None if tr.x0_scale is None else np.diag(tr.x0_scale),
                scheme=self.est.rhs_difference,
                rel_step=self.est.rel_step,
                rtol=self.est.rtol,
                atol=self._atol(plant),
                sens_atol=None if self.est.sensitivity_error_control else np.inf,
                bound=blowup_bound(plant, x0),
                charge=self.budget.arm(self.t.size).charge,
            )
        except ValueError:  # no admissible difference step at this trial point
            return np.full(n_res, PENALTY), np.zeros((n_res, nq))
        finally:
            self.stops.add(self.budget)
        r = self._residual(res.x)
        dy = np.einsum("ij,njq->niq", self.C, res.S) / self.y_scale[None, :, None]
        jac = dy[self.mask].reshape(n_res, nq)
        jac = np.where(np.isfinite(jac), jac, 0.0)
        return r, jac

    def fun_sens(self, q: NDArray) -> NDArray:
        """Residuals of one stacked integration; its Jacobian is kept for ``jac_sens``."""
        r, jac = self._sens(q)
        self._cache = (q.copy(), jac)
        return r

    def jac_sens(self, q: NDArray) -> NDArray:
        """The Jacobian at ``q``: the cached one when ``fun_sens`` just ran there."""
        if self._cache is not None and np.array_equal(self._cache[0], q):
            return self._cache[1]
        _, jac = self._sens(q)
        self._cache = (q.copy(), jac)
        return jac
