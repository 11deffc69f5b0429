"""Standard errors and correlations of NL2SQ's estimates from the Jacobian at the
solution: ``cov = s^2 (J^T J)^{-1}``, ``s^2 = SSR / (m - p)``, carried to the physical
parameters by the delta method through the parameterisation."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from nlsysid.identify.nl2sq.parameters import Transform


@dataclass
class Uncertainty:
    """``std_errors`` of the physical parameters (in ``names`` order), ``x0_std_errors``
    (None unless the initial state was estimated), ``covariance_q`` of the free
    variables and the parameters' ``correlation``."""

    std_errors: NDArray
    x0_std_errors: NDArray | None
    covariance_q: NDArray
    correlation: NDArray


def uncertainty(res: Any, tr: Transform) -> Uncertainty:
    """From ``least_squares``' result ``res`` (its ``jac`` and ``cost``) at the solution."""
    jac = np.asarray(res.jac, dtype=float)
    m, nq = jac.shape
    dof = m - nq
    s2 = 2.0 * float(res.cost) / dof if dof > 0 else math.nan
    with np.errstate(all="ignore"):
        cov_q = (
            s2 * np.linalg.pinv(jac.T @ jac)
            if np.all(np.isfinite(jac))
            else (np.full((nq, nq), np.nan))
        )
        sd_q = np.sqrt(np.clip(np.diag(cov_q), 0.0, None))
        corr = cov_q / np.outer(sd_q, sd_q)
    p = tr.p
    g = np.abs(tr.dtheta_dq(res.x))
    return Uncertainty(
        std_errors=g[:p] * sd_q[:p],
        x0_std_errors=None if tr.x0_scale is None else tr.x0_scale * sd_q[p:],
        covariance_q=cov_q,
        correlation=corr[:p, :p],
    )
