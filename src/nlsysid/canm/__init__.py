"""CANM: the nonlinearity measure Δ0 and its classes (paper §2, Eqs. 2-8, Table 1).

Δ0 compares the true (nonlinear) response with the response of the Jacobian linearisation
at an operating point P under the same excitation (Eq. 2)::

    Δ0 = |∫ y_true dt - ∫ y_lin dt| / |∫ y_true dt|

over a window that depends on the stability of P (Table 1): the settling time t_f of the
nonlinear response when P is stable (Eq. 4), one oscillation period t_cycle when it is
marginally stable (Eq. 5), and, when it is unstable, the mean over regions R_1 ... R_n of
the record, the linearisation being re-taken at the start of each region at the current
true state (Eqs. 6-7). Several operating points are averaged (Eq. 3) and Δ0 is classed as
mild (≤ 0.3), medium (≤ 0.7) or high (Eq. 8).

Every reading the paper leaves open is a field of :class:`CANMOptions`
(``shared/reference/plants.md`` §6):

``point`` - the linearisation point P
    ``"final"``: the steady state reached under the nominal input ``u_nom`` (the step's
    final level); ``"initial"``: the steady state before the step, under ``u_init`` (the
    step's first level); ``"start"``: the initial state ``x0`` itself under the first input
    sample, with the affine term ``f(x0, u0)`` kept because ``x0`` need not be a steady
    state (the paper: "the initial condition by itself is an operating point"). For PRBS
    (no final level) ``"final"`` is the steady state under ``u_nom`` - the nominal point
    the PRBS is spread around, the operating point Table 6 lists - and ``"initial"`` the
    one under the plant's ``u_init``.
``lin_x0`` - the initial state of the linear response
    ``"plant"``: the true plant's initial state ``x0`` (the two models run the same
    experiment); ``"point"``: the linearisation point (the linear model starts at rest).
``normalisation``
    ``"minmax"``: both responses are mapped by the min-max of ``y_true`` over the window,
    ``(y - min y_true) / (max y_true - min y_true)`` (§4.2: "t, u and y_True ... are
    normalized between 0 and 1"; normalising time to [0, 1] scales both integrals by the
    same factor and cancels in the ratio); ``"none"``: physical units.
``band`` - the settling band defining t_f
    A fraction of the total output change ``|y_inf - y(0)|`` (of the largest excursion
    when the output starts at its final value); the paper names none; 0.02 and 0.05 are
    the two common ones.
``window`` - the integration window
    ``"settling"`` (Table 1 as printed): t_f for a stable point, t_cycle for a marginal
    one; a PRBS record never settles, so its window is the whole record. ``"horizon"``:
    the whole record for every case. For an unstable point the regions always cover the
    whole record (the paper's t_n "applied by the user" is the plant's horizon).

Default reading (one, chosen on physical grounds)
-------------------------------------------------
``point="final"``, ``lin_x0="plant"``, ``normalisation="minmax"``, ``band=0.02``,
``window="settling"``:

* P is the stable steady state the process is *operated* at, under its nominal input -
  the point a linear model or controller of the plant would be built around, and the
  point Case (i) refers to ("the settling time of the nonlinear system around the
  vicinity of the stable steady state operating point P"). The state before the step is
  no operating point for a start-up (the three-tank starts empty, where the square-root
  outflow has an infinite slope).
* Both models start from the same physical state: Δ0 should measure how differently the
  two models respond to one experiment, not an initial-condition mismatch.
* A nonlinearity measure must not change with the output's unit or offset (K vs °C, a
  level datum): min-max scaling by the true response makes Δ0 invariant under
  ``y -> a y + b``; with ``"none"`` the CSTR's Δ0 is dominated by its 440 K offset.
* 2 % is the standard settling band of process control; the window is Eq. 4's t_f.

Numerical choices (documented, not readings)
--------------------------------------------
* The stability case is decided from the eigenvalues of ``df/dx`` at P: unstable if
  ``max Re λ > eig_tol * ρ``, marginal if ``|max Re λ| ≤ eig_tol * ρ``, else stable, with
  ``ρ`` the spectral radius (``eig_tol = 1e-6``: a relative test, so it does not depend on
  the plant's time unit; ``ρ = 0`` is marginal).
* A step response still outside the band at the end of the record has no t_f: the
  window is then the whole record, ``CANMResult.settled`` is False and :func:`delta0`
  warns (:class:`UnsettledWarning`; the value is not Eq. 4's, lengthen the horizon).
* t_f and t_cycle fall between samples; the integrals are trapezoid sums on the grid with
  the last partial interval interpolated linearly, so Δ0 is continuous in t_f and does not
  depend materially on the sample time (tested at ``dt`` and ``dt/2``).
* t_cycle is measured from the true response: the time between its first two upward
  crossings of the mid-range level; without two crossings, ``2π / max|Im λ|`` of the
  linearisation, else the horizon.
* A steady state is found by Newton's method from ``x0`` when the plant is already at
  rest there (it would move by under 0.1 % of its scale over the horizon at its initial
  rate - this keeps an unstable equilibrium the run starts at), otherwise from the state
  the plant reaches from ``x0`` after five horizons (the branch it actually settles on).
* The true plant is integrated with ``rtol = 1e-10``: Δ0 is a difference of two nearly
  equal integrals, and a linear plant must give Δ0 = 0 to 1e-9. A true response whose
  range is below 1e-8 of its magnitude counts as constant: under min-max scaling Δ0 is
  then undefined (:class:`CANMError`), not solver noise blown up.
* Unstable case: the regions are ``n_regions`` equal pieces of the grid; each region's
  linear model is the affine Taylor expansion at the true state and input at its start,
  and its response starts at that true state (``lin_x0`` does not apply). The min-max
  scaling is that of the whole record.
* Several operating points (Eq. 3, ``operating_inputs``): for each input level ``u_j`` the
  plant starts at its steady state under ``u_j`` and the excitation is translated so that
  its reference level (the step's first level, the plant's ``u_init`` for PRBS) becomes
  ``u_j``; the PRBS realisation is the same at every point.

MIMO plants (beyond the paper, which restricts CANM to SISO systems)
--------------------------------------------------------------------
A plant with several inputs or outputs gets a :class:`CANMMatrix`: Eqs. 2-8 applied to each
input-output pair, the excitation on one input at a time with the others held at their
initial levels; a pair without a path from its input to its output is ``"no response"``
(NaN); the aggregate Δ0 is the maximum over the responding pairs
(:mod:`nlsysid.canm.matrix`). :func:`result_metrics` gives a run's metrics and tags of
either result.

Nothing here is tuned toward the paper's printed values; the interpretation search
(:mod:`nlsysid.replication.search`) only *compares* every reading with them.
"""

from nlsysid.canm.matrix import NO_RESPONSE, UNDEFINED, CANMMatrix
from nlsysid.canm.measure import delta0, delta0_readings
from nlsysid.canm.options import (
    CASES,
    LEVELS,
    LIN_X0,
    MEDIUM_MAX,
    MILD_MAX,
    NORMALISATIONS,
    POINTS,
    READING_FIELDS,
    VALUE_RTOL,
    WINDOWS,
    CANMError,
    CANMOptions,
    CANMResult,
    NoResponseError,
    UnsettledWarning,
)
from nlsysid.canm.tracking import result_metrics
from nlsysid.canm.window import (
    classify,
    cycle_time,
    integral_to,
    settling_time,
    stability_case,
)

__all__ = [
    "CASES",
    "LEVELS",
    "LIN_X0",
    "MEDIUM_MAX",
    "MILD_MAX",
    "NORMALISATIONS",
    "NO_RESPONSE",
    "POINTS",
    "READING_FIELDS",
    "UNDEFINED",
    "VALUE_RTOL",
    "WINDOWS",
    "CANMError",
    "CANMMatrix",
    "CANMOptions",
    "CANMResult",
    "NoResponseError",
    "UnsettledWarning",
    "classify",
    "cycle_time",
    "delta0",
    "delta0_readings",
    "integral_to",
    "result_metrics",
    "settling_time",
    "stability_case",
]
