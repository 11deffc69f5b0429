"""What a run logs of Δ0: its metrics and tags (:func:`result_metrics`)."""

from __future__ import annotations

import math

from nlsysid.canm.matrix import CANMMatrix
from nlsysid.canm.options import CANMResult


def result_metrics(
    result: CANMResult | CANMMatrix | BaseException | None,
) -> tuple[dict[str, float], dict[str, str]]:
    """The run's CANM metrics and tags from a :func:`~nlsysid.canm.delta0` result.

    Parameters
    ----------
    result : CANMResult, CANMMatrix, exception or None
        The result; an exception raised by :func:`~nlsysid.canm.delta0` (recorded as an
        error); None when Δ0 was not asked for (recorded as skipped).

    Returns
    -------
    metrics : dict of str to float
        ``canm/delta0`` and ``canm/t_f`` (NaN when skipped or failed); for a
        :class:`CANMMatrix` the aggregate's, plus ``canm/delta0/<input>/<output>`` and
        ``canm/t_f/<input>/<output>`` per pair (NaN where the pair does not respond).
    tags : dict of str to str
        ``canm_level`` and ``canm_case`` (``canm_level`` ``"skipped"`` or ``"error"``, with
        ``canm_error`` the message); for a matrix also ``canm_level/<input>/<output>``,
        ``canm_case/<input>/<output>`` and ``canm_worst`` (``<input>/<output>`` of the
        maximum).
    """
    if result is None:
        return {"canm/delta0": math.nan, "canm/t_f": math.nan}, {
            "canm_level": "skipped"
        }
    if isinstance(result, BaseException):
        return (
            {"canm/delta0": math.nan, "canm/t_f": math.nan},
            {
                "canm_level": "error",
                "canm_error": f"{type(result).__name__}: {result}",
            },
        )
    t_f = getattr(result, "t_f", math.nan)
    metrics = {
        "canm/delta0": float(result.delta0),
        "canm/t_f": math.nan if t_f is None else float(t_f),
    }
    tags = {"canm_level": str(result.level), "canm_case": str(result.case)}
    if isinstance(result, CANMMatrix):
        for j, u in enumerate(result.input_names):
            for i, y in enumerate(result.output_names):
                metrics[f"canm/delta0/{u}/{y}"] = float(result.pairs[i, j])
                metrics[f"canm/t_f/{u}/{y}"] = float(result.t_f_pairs[i, j])
                tags[f"canm_level/{u}/{y}"] = result.levels[i][j]
                tags[f"canm_case/{u}/{y}"] = result.cases[i][j]
        tags["canm_worst"] = "/".join(result.worst)
    return metrics, tags
