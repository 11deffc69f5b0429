"""NL2SQ, the grey-box Levenberg–Marquardt fit of a plant's physical parameters (§3.2).

The estimator (:mod:`.estimator`) is thin; the parts of a fit live beside it:

* :mod:`.parameters`: which parameters are free, their ranges, the start guess and the
  map to the optimiser's unknowns;
* :mod:`.residuals`: residuals and Jacobian of one fit (``_FitContext``);
* :mod:`.solvers`: one start's ``least_squares`` run, one function per ``jacobian=``;
* :mod:`.multistart`: seeded start values and the best of the starts;
* :mod:`.uncertainty`: standard errors and correlations at the solution.
"""

from nlsysid.identify.nl2sq.estimator import NL2SQ
from nlsysid.identify.nl2sq.residuals import PENALTY, _FitContext

__all__ = ["NL2SQ", "PENALTY", "_FitContext"]
