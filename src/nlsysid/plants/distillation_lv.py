"""The column in its LV configuration as a 2x2 plant: reflux ``L`` and boil-up ``V`` in,
distillate ``xD`` and bottoms ``xB`` compositions out (issue 24)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nlsysid.plants.base import InputRangeError
from nlsysid.plants.distillation import NS, BequetteColumn
from nlsysid.plants.inputs import is_pair

#: the SISO column's steady state at L = 2.704, V = 3.204 (plants.md §5: xD = 0.7775)
X_NOMINAL = (
    0.7775035339303912,
    0.6996668348412481,
    0.6221640392925475,
    0.549292193410722,
    0.48437503920141095,
    0.42447995661704174,
    0.35849100766646796,
    0.28982605135082334,
    0.2224964660696097,
)


@dataclass(frozen=True, kw_only=True)
class DistillationLV(BequetteColumn):
    """Binary column with two inputs, reflux ``L`` and boil-up ``V``, and two outputs,
    ``xD = x1`` (condenser) and ``xB = x9`` (reboiler).

    Notes
    -----
    The equations and parameters are :class:`~nlsysid.plants.distillation.BequetteColumn`'s
    (the paper's column, plants.md §5), with ``V`` an input instead of a parameter. The
    operating data are chosen, not the paper's (it has no MIMO case):

    * the column starts at rest at the nominal point ``L = 2.704``, ``V = 3.204``
      (``D = B = 0.5``, ``xD = 0.7775``, ``xB = 0.2225``), and the step goes to
      ``L = 2.829``, ``V = 3.329`` (both PRBS highs; one input at a time moves ``D`` and
      ``B`` by 0.125);
    * the PRBS spans ``L`` and ``V`` by +-0.125 around the nominal point, so that the
      distillate ``D = V + (1 - qF) F - L`` and the bottoms ``B = L + qF F - V`` stay at
      or above 0.25 (half their nominal value) at every corner of the range;
    * each input has the column's clock, 2.5 min, and its own random stream.

    The admissible range is joint: ``D >= 0`` and ``B >= 0`` (:meth:`check_joint_input`,
    part of :meth:`check_input`); each input on its own only needs a non-negative flow
    (:meth:`input_bounds_of`).
    """

    name: ClassVar[str] = "distillation_lv"
    state_names: ClassVar[tuple[str, ...]] = (
        "xD",
        *(f"x{i}" for i in range(2, NS)),
        "xB",
    )
    input_names: ClassVar[tuple[str, ...]] = ("L", "V")
    input_units: ClassVar[tuple[str, ...]] = ("kmol/min", "kmol/min")
    output_states: ClassVar[tuple[int, ...]] = (0, NS - 1)

    x0: tuple[float, ...] = X_NOMINAL
    u_init: tuple[float, ...] = (2.704, 3.204)
    u_nom: tuple[float, ...] = (2.829, 3.329)
    prbs_range: tuple[float, float] | tuple[tuple[float, float], ...] = (
        (2.579, 2.829),
        (3.079, 3.329),
    )
    prbs_period: float | tuple[float, ...] = (2.5, 2.5)

    def reflux_boilup(self, u: NDArray) -> tuple[float, float]:
        return float(u[0]), float(u[1])

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        jx, ju = super().jacobian(x, u)
        return jx, np.column_stack([ju[:, 0], self.boilup_derivative(x)])

    def input_bounds(self) -> tuple[float, float]:
        """Refused: ``L`` and ``V`` have no shared range, their limit is joint."""
        raise ValueError(
            f"{self.name}: L and V are limited jointly (D = V + (1 - qF) F - L >= 0, "
            "B = L + qF F - V >= 0): use input_bounds_of(j) and check_input"
        )

    def input_bounds_of(self, j: int) -> tuple[float, float]:
        """Input ``j``'s own range: its ``u_bounds`` and a non-negative flow (the joint
        ``D >= 0``, ``B >= 0`` is :meth:`check_joint_input`'s)."""
        self.prbs_range_of(j)  # the index checked
        b = self.u_bounds
        lo, hi = b if is_pair(b) else b[j]  # type: ignore[misc]
        return max(float(lo), 0.0), float(hi)

    def product_flows(self, u: ArrayLike) -> tuple[NDArray, NDArray]:
        """``(D, B)`` for each row of ``u (N, 2)``: distillate and bottoms flows."""
        u = np.atleast_2d(np.asarray(u, dtype=float))
        lr, v = u[:, 0], u[:, 1]
        return v + (1.0 - self.qF) * self.F - lr, lr + self.qF * self.F - v

    def check_joint_input(self, u: NDArray, *, where: str = "u") -> None:
        """An error where a row of ``u (N, 2)`` gives ``D < 0`` or ``B < 0`` (a product
        flow out of the column that would be negative)."""
        d, b = self.product_flows(u)
        for flow, what, rule in (
            (d, "D = V + (1 - qF) F - L", "L at most V + (1 - qF) F"),
            (b, "B = L + qF F - V", "V at most L + qF F"),
        ):
            if flow.size and flow.min() < 0.0:
                k = int(np.argmin(flow))
                row = f" at row {k}" if len(flow) > 1 else ""
                raise InputRangeError(
                    f"{self.name}: {where} (L, V) = ({u[k, 0]:g}, {u[k, 1]:g}){row} "
                    f"gives {what} = {flow[k]:g} < 0 kmol/min: keep {rule}"
                )
