"""The Cascaded Tanks benchmark study: every method on measured data, under its protocol.

* :mod:`~.protocol` — the published numbers, the sensor clip and the two test RMSEs.
* :mod:`~.settings` — :class:`StudySettings`: methods, seeds and fit budgets.
* :mod:`~.prefit` — the fast multi-start pre-fit NL2SQ starts from.
* :mod:`~.fits` — how each method meets the measured records.
* :mod:`~.initial_state` — the ``nonlinear-benchmarks`` score's state from the first 50
  test samples.
* :mod:`~.hybrid` — the grey box plus a sparse learned correction.
* :mod:`~.output_only` — kSINDYc from the measured output alone (latent upper level).
* :mod:`~.delta0` — Δ0 of the fitted grey-box plant.
* :mod:`~.study` — :func:`run_study`: one guarded call per method, the table's rows.
* :mod:`~.report` — the table (Markdown, frame), the test figure and the grey box's
  residual figure.
"""

from __future__ import annotations

from nlsysid.studies.cascaded_tanks.delta0 import RecordedInput, greybox_delta0
from nlsysid.studies.cascaded_tanks.fits import (
    fit_greybox,
    fit_narx,
    fit_state_method,
    greybox_window_run,
    refine_record,
)
from nlsysid.studies.cascaded_tanks.hybrid import HybridResult, fit_hybrid
from nlsysid.studies.cascaded_tanks.initial_state import fit_window_state
from nlsysid.studies.cascaded_tanks.output_only import fit_output_only
from nlsysid.studies.cascaded_tanks.prefit import PrefitResult, prefit_greybox
from nlsysid.studies.cascaded_tanks.protocol import (
    CLIP_LEVEL,
    N_INIT,
    PNLSS_RMSE,
    PUBLISHED,
    TARGET_RMSE,
    clipped,
    rmse_scores,
)
from nlsysid.studies.cascaded_tanks.report import (
    plot_residuals,
    plot_test_record,
    results_frame,
    results_markdown,
)
from nlsysid.studies.cascaded_tanks.settings import KNOWN, METHODS, StudySettings
from nlsysid.studies.cascaded_tanks.study import (
    GUARDED,
    StudyResult,
    attempt,
    make_row,
    run_study,
)

__all__ = [
    "CLIP_LEVEL",
    "GUARDED",
    "KNOWN",
    "METHODS",
    "N_INIT",
    "PNLSS_RMSE",
    "PUBLISHED",
    "TARGET_RMSE",
    "HybridResult",
    "PrefitResult",
    "RecordedInput",
    "StudyResult",
    "StudySettings",
    "attempt",
    "clipped",
    "fit_greybox",
    "fit_hybrid",
    "fit_narx",
    "fit_output_only",
    "fit_state_method",
    "fit_window_state",
    "greybox_delta0",
    "greybox_window_run",
    "make_row",
    "plot_residuals",
    "plot_test_record",
    "prefit_greybox",
    "refine_record",
    "results_frame",
    "results_markdown",
    "rmse_scores",
    "run_study",
]
