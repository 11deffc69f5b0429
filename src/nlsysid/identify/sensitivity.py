"""Forward parameter sensitivities of a plant's free run (the Jacobian of NL2SQ, Eq. 23).

For ``dx/dt = f(x, u; theta)`` the sensitivities ``S = dx/dq`` (``n_x x n_q``) with respect to
the free parameters ``q`` of a fit obey the variational equation

.. math::

    \\dot S = A(x, u)\\, S + \\frac{\\partial f}{\\partial q}, \\qquad
    S(0) = \\frac{\\partial x_0}{\\partial q},

with ``A = df/dx`` the plant's *analytic* Jacobian and ``df/dq`` the derivative of the
right-hand side with respect to the physical parameters (in closed form for the parameters
a plant lists in ``analytic_params``; otherwise forward or central differences of ``rhs`` at
fixed ``x`` and ``u``: the plants use ``math.exp``/``math.sqrt``, so a complex step is not
available), chained with ``d theta / d q`` of the fit's parameterisation. The state and all
sensitivities are integrated together as ONE stacked ODE of ``n_x (1 + n_q)`` components
under the same zero-order hold (:func:`nlsysid.simulate.integrate_zoh`), so a Jacobian of the
output ``dy/dq = C S`` costs one integration however many parameters there are, instead of
the ``n_q`` (forward) or ``2 n_q`` (central) extra integrations of a finite-difference
Jacobian.

The stiff solvers get the block-diagonal approximation ``blockdiag(A, ..., A)`` of the
stacked Jacobian (the coupling ``d(A S + df/dq)/dx`` needs second derivatives; leaving it out
only slows the Newton corrector, not the accuracy, as in the staggered/simultaneous
correctors of CVODES).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from nlsysid.plants.base import Plant, PlantConfigError
from nlsysid.simulate import integrate_zoh

#: default relative step of each difference scheme (about eps^(1/2) and eps^(1/3))
REL_STEP = {"forward": 1e-7, "central": 1e-5}
#: the schemes: closed form where the plant has one (``Plant.analytic_params``, forward
#: differences for the rest), or differences of ``rhs`` for every parameter
SCHEMES = ("analytic", "forward", "central")


@dataclass
class ParameterDerivative:
    """``df/dtheta`` of a plant's right-hand side at fixed ``(x, u)``.

    ``analytic`` (default) takes the plant's closed form
    (:meth:`nlsysid.plants.base.Plant.rhs_param_derivative`) for the parameters in its
    ``analytic_params`` and forward differences for any other. The difference schemes
    perturb one parameter at a time; the perturbed plants are built once
    (``Plant.replace`` validates, so it is kept out of the ODE right-hand side). The step
    of parameter ``j`` is ``rel_step * max(|theta_j|, 1e-12)``. ``forward`` differences cost
    one ``rhs`` per parameter, reusing ``f(x, u)``; their error, of the order of the
    step, stays below that of the sensitivities themselves when these are left out of
    the error test. ``central`` costs two. A perturbation that leaves the parameter's
    admissible range is taken on the other side.

    Parameters
    ----------
    plant : Plant
        The plant at the parameter values of interest.
    names : sequence of str
        The parameters (fields declared with :func:`nlsysid.plants.param`).
    scheme : {"analytic", "forward", "central"}
        How ``df/dtheta`` is formed.
    rel_step : float or None
        Relative step of the differences; None takes ``REL_STEP`` of the scheme
        (``forward``'s for the differenced parameters of ``analytic``).
    """

    plant: Plant
    names: Sequence[str]
    scheme: str = "analytic"
    rel_step: float | None = None
    _plus: list = field(init=False, repr=False)
    _minus: list = field(init=False, repr=False)
    _den: NDArray = field(init=False, repr=False)
    _closed: list = field(init=False, repr=False)
    _closed_idx: list = field(init=False, repr=False)
    _diff_idx: list = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {SCHEMES}, got {self.scheme!r}")
        diff = "forward" if self.scheme == "analytic" else self.scheme
        rel = REL_STEP[diff] if self.rel_step is None else float(self.rel_step)
        values = self.plant.params
        closed = set(self.plant.analytic_params) if self.scheme == "analytic" else set()
        self._closed = [n for n in self.names if n in closed]
        self._closed_idx = [j for j, n in enumerate(self.names) if n in closed]
        self._diff_idx = [j for j, n in enumerate(self.names) if n not in closed]

        def moved(name: str, v: float) -> Plant | None:
            try:
                return self.plant.replace(**{name: v})
            except PlantConfigError:
                return None

        self._plus, self._minus, den = [], [], []
        for j in self._diff_idx:
            name = self.names[j]
            v = float(values[name])
            h = rel * max(abs(v), 1e-12)
            hi = moved(name, v + h)
            lo = moved(name, v - h) if (diff == "central" or hi is None) else None
            # None stands for the plant itself (f(x, u) is reused, not recomputed)
            if hi is None and lo is None:
                raise ValueError(f"{name} = {v:g}: no admissible difference step")
            self._plus.append(hi)
            self._minus.append(lo)
            den.append((h if hi is not None else 0.0) + (h if lo is not None else 0.0))
        self._den = np.asarray(den, dtype=float)

    def __call__(
        self, t: float, x: NDArray, u: NDArray, f0: NDArray | None = None
    ) -> NDArray:
        """``df/dtheta`` at ``(x, u)``, shape ``(n_x, p)``; ``f0 = f(x, u)`` if known."""
        if f0 is None:
            f0 = self.plant.rhs(t, x, u)
        if not self._diff_idx:  # all in closed form, in order (or no parameter at all)
            if not self._closed:
                return np.zeros((np.size(x), 0))
            return self.plant.rhs_param_derivative(x, u, f0, self._closed)
        out = np.empty((np.size(x), len(self.names)))
        if self._closed:
            out[:, self._closed_idx] = self.plant.rhs_param_derivative(
                x, u, f0, self._closed
            )
        for j, hi, lo, d in zip(
            self._diff_idx, self._plus, self._minus, self._den, strict=True
        ):
            fp = f0 if hi is None else hi.rhs(t, x, u)
            fm = f0 if lo is None else lo.rhs(t, x, u)
            out[:, j] = (fp - fm) / d
        return out


@dataclass
class SensitivityResult:
    """States and sensitivities on the sample grid of one stacked integration.

    Attributes
    ----------
    x : ndarray (N, n_x)
        States (NaN after a failure).
    S : ndarray (N, n_x, n_q)
        ``dx/dq`` (NaN after a failure).
    status : {"ok", "diverged", "failed"}
        As :func:`nlsysid.simulate.integrate_zoh`.
    message : str
        Where and why it stopped (empty when ok).
    """

    x: NDArray
    S: NDArray
    status: str
    message: str


def integrate_sensitivities(
    plant: Plant,
    names: Sequence[str],
    t: NDArray,
    u: NDArray,
    x0: NDArray,
    *,
    dtheta_dq: NDArray | None = None,
    s0: NDArray | None = None,
    scheme: str = "analytic",
    rel_step: float | None = None,
    method: str = "LSODA",
    rtol: float = 1e-8,
    atol: float | NDArray = 1e-10,
    sens_atol: float | NDArray | None = None,
    bound: float | NDArray | None = None,
    max_seconds: float | None = None,
    charge: Callable[[], None] | None = None,
) -> SensitivityResult:
    """Integrate the state and its forward sensitivities as one stacked ODE.

    Parameters
    ----------
    plant : Plant
        The plant at the current parameter values.
    names : sequence of str
        Physical parameters ``theta`` among the free parameters (the first ``p`` columns).
    t, u, x0 :
        Sample grid ``(N,)``, zero-order-held input ``(N, n_u)`` and initial state.
    dtheta_dq : ndarray (p,), optional
        Chain factor ``d theta_j / d q_j`` of the fit's parameterisation (default 1).
    s0 : ndarray (n_x, k), optional
        Extra free parameters that enter only the initial state: ``dx0/dq`` for them
        (their columns follow the ``p`` parameter columns; ``df/dq = 0``).
    scheme, rel_step :
        How ``df/dtheta`` is formed, and the relative step of its differences
        (:class:`ParameterDerivative`).
    method, rtol, atol, bound, max_seconds :
        Passed to :func:`nlsysid.simulate.integrate_zoh`; ``atol`` (scalar or ``(n_x,)``)
        is applied to the state and, unless ``sens_atol`` is given, unchanged to every
        sensitivity column (the columns have the units of the state when ``q`` is
        dimensionless).
    sens_atol : float or ndarray (n_x,), optional
        Absolute tolerance of the sensitivity columns; ``numpy.inf`` leaves them out of
        the error test (CVODES' default ``errconS = false``: the state's steps carry them).
    charge : callable, optional
        Called once per evaluation of the stacked right-hand side, before it; an
        ``ArithmeticError`` it raises stops the integration as ``"diverged"`` (NL2SQ's
        evaluation budget, :class:`~nlsysid.identify.nl2sq.budget.IntegrationBudget`).

    Returns
    -------
    SensitivityResult
    """
    x0 = np.asarray(x0, dtype=float)
    n = x0.size
    p = len(names)
    g = np.ones(p) if dtheta_dq is None else np.asarray(dtheta_dq, dtype=float)
    s0 = np.zeros((n, 0)) if s0 is None else np.asarray(s0, dtype=float).reshape(n, -1)
    k = s0.shape[1]
    nq = p + k
    dfdth = ParameterDerivative(plant, names, scheme, rel_step)
    rhs, jac_x = plant.rhs, plant.jacobian_x
    forcing = np.zeros((n, nq))

    # stacked layout z = [x, s_1, ..., s_nq] (column j of S after the state)
    def f(tt: float, z: NDArray, uk: NDArray) -> NDArray:
        if charge is not None:
            charge()
        x = z[:n]
        s = z[n:].reshape(nq, n).T
        dz = np.empty_like(z)
        f0 = rhs(tt, x, uk)
        dz[:n] = f0
        ds = jac_x(x, uk) @ s
        if p:
            forcing[:, :p] = dfdth(tt, x, uk, f0) * g
            ds += forcing
        dz[n:] = ds.T.ravel()
        return dz

    eye = np.eye(nq + 1)

    def jac(z: NDArray, uk: NDArray) -> NDArray:
        return np.kron(eye, jac_x(z[:n], uk))

    # the parameter columns start at zero (x0 does not depend on theta)
    z0 = np.concatenate([x0, np.zeros(n * p), s0.T.ravel()])
    atol_x = np.broadcast_to(np.asarray(atol, dtype=float), (n,))
    atol_s = (
        atol_x
        if sens_atol is None
        else np.broadcast_to(np.asarray(sens_atol, dtype=float), (n,))
    )
    atol_z = np.concatenate([atol_x, np.tile(atol_s, nq)])
    bound_z = None
    if bound is not None:
        # only the states are bounded: sensitivities may legitimately be large
        bound_z = np.concatenate(
            [
                np.broadcast_to(np.asarray(bound, dtype=float), (n,)),
                np.full(n * nq, np.inf),
            ]
        )
    z, status, msg = integrate_zoh(
        f,
        t,
        u,
        z0,
        jac=jac,
        method=method,
        rtol=rtol,
        atol=atol_z,
        bound=bound_z,
        max_seconds=max_seconds,
    )
    x = z[:, :n]
    S = z[:, n:].reshape(-1, nq, n).transpose(0, 2, 1)
    return SensitivityResult(x=x, S=S, status=status, message=msg)
