"""The pipeline kSINDYc and SINDYc share (paper §3.1, Algorithm 1, Eqs. 11-17).

Split as pysindy splits SINDy (differentiation / feature library / optimizer), one module
per step of a fit:

1. **Derivatives** from training samples only, per input segment
   (:mod:`~nlsysid.identify.sindy.derivatives`). The first and last samples of a segment
   only get one-sided stencils, right where the derivative has just jumped and the
   transient is fastest, so their derivatives are the least accurate.
   ``drop_endpoints=True`` drops them (pysindy's ``drop_endpoints`` per segment),
   ``False`` keeps them, and ``"auto"`` (default) fits both and lets the free-run error
   of step 5 choose: dropping recovers the true structure of the three-tank, CSTR and
   heat exchanger, but on the distillation column (tray time constants ≈ the 0.1 min
   sample time) the fast response is *only* in those samples.
2. **Library** Θ(x, u) on those samples, in physical units (:mod:`nlsysid.identify.libraries`;
   the estimator checks that it is finite and that there are at least as many samples as
   columns).
3. **Scaling** and 4. **STLSQ** (Eq. 17; :mod:`~nlsysid.identify.sindy.regression`).
   Coefficients are mapped back to physical units (``coef_``) for printing and
   simulation; ``coef_scaled_`` keeps what λ thresholded.
   On a noisy record (its noise level estimated from the record itself,
   :mod:`~nlsysid.identify.sindy.noise_level`) the default replaces step 1 by the
   derivative-free weak form (:mod:`~nlsysid.identify.sindy.weak`); a library term that
   the noisy states make undefined is evaluated on states smoothed per input segment
   (:mod:`~nlsysid.identify.sindy.smoothing`).
5. **λ sweep** (Algorithm 1) scored by the free-run error on the training samples
   (:mod:`~nlsysid.identify.sindy.selection`); an empty model is not chosen over a
   non-empty one that simulates better. On a noisy record the chosen support's
   coefficients are then refined on the free-run error (output error,
   :mod:`~nlsysid.identify.sindy.refine`). Bagging at the chosen λ gives every term an
   inclusion probability (:mod:`~nlsysid.identify.sindy.ensemble`).
6. **Free run** of ``dx/dt = Ξ θ(x, u)`` under zero-order hold, with divergence handling
   (:mod:`~nlsysid.identify.sindy.rhs`).

:class:`~nlsysid.identify.sindy.base.SINDyBase` is the estimator that strings them together;
:class:`~nlsysid.identify.ksindyc.KSINDYc` and :class:`~nlsysid.identify.sindyc.SINDYc`
give it their library.
"""

from nlsysid.identify.libraries import CollinearColumnsWarning
from nlsysid.identify.sindy.base import SINDyBase
from nlsysid.identify.sindy.derivatives import DIFFERENTIATIONS, zoh_derivatives
from nlsysid.identify.sindy.regression import SVDSTLSQ, compress_rows, stlsq
from nlsysid.identify.sindy.rhs import FeatureRHS, free_run
from nlsysid.identify.sindy.weak import WeakRows, weak_rows

__all__ = [
    "DIFFERENTIATIONS",
    "SVDSTLSQ",
    "CollinearColumnsWarning",
    "FeatureRHS",
    "SINDyBase",
    "WeakRows",
    "compress_rows",
    "free_run",
    "stlsq",
    "weak_rows",
    "zoh_derivatives",
]
