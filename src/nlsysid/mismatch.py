"""Model mismatch for the grey box: the *model* plant NL2SQ fits, built from the true one.

The paper's Remark 2 says NL2SQ "requires knowledge of the process parameters". With the
exact equations and the exact values of every parameter it does not estimate, that
knowledge is perfect and NL2SQ's test RMSE sits at the integrator's tolerance. Two kinds
of imperfect knowledge make the remark testable:

* **a wrong parameter** (:func:`mismatched_plant`'s ``param`` and ``factor``): one
  parameter NL2SQ does not estimate is fixed at ``factor`` times its true value
  (e.g. 0.8 or 1.2);
* **a simplified mechanism** (``mechanism``), one or more per plant in
  :data:`MECHANISMS`, each a subclass of the true plant with one term replaced:

  ============== ===================== ============================================
  plant          mechanism             the term replaced
  ============== ===================== ============================================
  cstr           ``linear_arrhenius``  ``exp(-E/(R T))`` by its tangent at the
                                       operating temperature
  distillation   ``linear_vle``        the constant-relative-volatility equilibrium
                                       by the straight line fitted to it over the
                                       nominal tray profile
  three_tank     ``linear_outflow``    the outflow ``c3 sqrt(h3)`` by its tangent at
                                       the operating level
  heat_exchanger ``amtd``              the log-mean temperature difference by the
                                       arithmetic mean
  bioreactor     ``monod``             Haldane's substrate inhibition by Monod
                                       kinetics (``K1`` gone, not estimated)
  ============== ===================== ============================================

The operating point is the true plant's steady state under its nominal input
``u_nom``. A simplified plant keeps the true plant's name and is not registered; it
has its own analytic Jacobian, and its ``df/dtheta`` is differenced (the true plant's
closed forms belong to the true equations).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nlsysid.plants.base import Plant
from nlsysid.plants.bioreactor import Bioreactor
from nlsysid.plants.cstr import CSTR
from nlsysid.plants.distillation import NF, DistillationColumn
from nlsysid.plants.heat_exchanger import HeatExchanger
from nlsysid.plants.three_tank import ThreeTank, droot, sroot1


class MismatchError(ValueError):
    """A mismatch that cannot be built: unknown name, wrong plant, bad factor."""


@dataclass(frozen=True, kw_only=True)
class LinearArrheniusCSTR(CSTR):
    """The CSTR with ``exp(-E/(R T))`` replaced by its tangent at ``T_op``:
    ``e_op (1 + (E/R) (T - T_op) / T_op^2)``, ``e_op = exp(-E/(R T_op))``."""

    T_op: float = 440.0

    def arrhenius_factor(self, temp: float) -> float:
        """The linearised Arrhenius factor at temperature ``temp`` (K)."""
        e_op = math.exp(-self.E_over_R / self.T_op)
        return e_op * (1.0 + self.E_over_R * (temp - self.T_op) / self.T_op**2)

    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        # the true balances with the reaction rate exchanged: it leaves the mass
        # balance and heats the reactor by -dH / (rho Cp) per unit
        ca, temp = float(x[0]), float(x[1])
        dr = (
            self.k0
            * ca
            * (self.arrhenius_factor(temp) - math.exp(-self.E_over_R / temp))
        )
        g = self.minus_dH / (self.rho * self.Cp)
        return super().rhs(t, x, u) + np.array([-dr, g * dr])

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        # the true Jacobian with the rate constant k(T) and its slope exchanged
        jx, ju = super().jacobian(x, u)
        ca, temp = float(x[0]), float(x[1])
        k_true = self.k0 * math.exp(-self.E_over_R / temp)
        dk_true = k_true * self.E_over_R / temp**2
        k_lin = self.k0 * self.arrhenius_factor(temp)
        dk_lin = self.k0 * math.exp(-self.E_over_R / self.T_op) * self.E_over_R
        dk_lin /= self.T_op**2
        g = self.minus_dH / (self.rho * self.Cp)
        dk, ddk = k_lin - k_true, dk_lin - dk_true
        jx = jx + np.array([[-dk, -ca * ddk], [g * dk, g * ca * ddk]])
        return jx, ju


@dataclass(frozen=True, kw_only=True)
class LinearVLEColumn(DistillationColumn):
    """The column with the equilibrium ``y = alpha x / (1 + (alpha - 1) x)`` replaced by
    the least-squares line ``y = c0 + c1 x`` through it at the trays' nominal
    compositions ``x_nom`` (refitted for every ``alpha``, so NL2SQ still estimates it)."""

    x_nom: tuple[float, ...] = ()

    def equilibrium_line(self) -> tuple[float, float]:
        """``(c0, c1)`` of the fitted line at the current ``alpha``."""
        xs = np.asarray(self.x_nom, dtype=float)
        a = self.alpha
        ys = a * xs / (1.0 + (a - 1.0) * xs)
        c1, c0 = np.polyfit(xs, ys, 1)
        return float(c0), float(c1)

    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        lr, ls, vs, vr, b = self._flows(np.asarray(u, dtype=float))
        c0, c1 = self.equilibrium_line()
        y = c0 + c1 * np.asarray(x, dtype=float)
        f = NF - 1
        n = x.size
        # liquid flow into, vapour flow out of each tray: above the feed lr, vr; below ls, vs
        liq = np.where(np.arange(n) < f, lr, ls)
        vap = np.where(np.arange(n) < f, vr, vs)
        dx = np.zeros(n)
        dx[1:-1] = liq[1:-1] * (x[:-2] - x[1:-1]) + vap[1:-1] * (y[2:] - y[1:-1])
        # the feed tray: vapour in from below is vs, out is vr, the feed enters
        dx[f] = lr * x[f - 1] + vs * y[f + 1] + self.F * self.zF - ls * x[f] - vr * y[f]
        dx[1:-1] /= self.MT
        dx[0] = vr * (y[1] - x[0]) / self.MD
        dx[-1] = (ls * x[-2] - b * x[-1] - vs * y[-1]) / self.MB
        return dx

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        x = np.asarray(x, dtype=float)
        lr, ls, vs, vr, b = self._flows(np.asarray(u, dtype=float))
        _, c1 = self.equilibrium_line()
        n, f = x.size, NF - 1
        liq_in = np.where(np.arange(n) <= f, lr, ls)  # the flow from the tray above
        liq_out = np.where(np.arange(n) < f, lr, ls)
        vap_in = np.where(np.arange(n) < f, vr, vs)  # the flow from the tray below
        vap_out = np.where(np.arange(n) <= f, vr, vs)
        jx = np.zeros((n, n))
        ju = np.zeros((n, 1))
        for i in range(1, n - 1):
            jx[i, i - 1] = liq_in[i]
            jx[i, i] = -liq_out[i] - vap_out[i] * c1
            jx[i, i + 1] = vap_in[i] * c1
            ju[i, 0] = x[i - 1] - x[i]  # d lr = d ls = d L
        jx[1:-1] /= self.MT
        ju[1:-1] /= self.MT
        jx[0, 0], jx[0, 1] = -vr / self.MD, vr * c1 / self.MD
        jx[-1, -2], jx[-1, -1] = ls / self.MB, (-b - vs * c1) / self.MB
        ju[-1, 0] = (x[-2] - x[-1]) / self.MB  # d b = d L
        return jx, ju


@dataclass(frozen=True, kw_only=True)
class LinearOutflowThreeTank(ThreeTank):
    """The three-tank system with the outflow ``c3 sqrt(h3)`` replaced by its tangent at
    the operating level ``h3_op``: ``c3 (sqrt(h3_op) + (h3 - h3_op) / (2 sqrt(h3_op)))``."""

    h3_op: float = 1.0

    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        h1, h2, h3 = x[0], x[1], x[2]
        f12 = self.c12 * sroot1(h1 - h2)
        f23 = self.c23 * sroot1(h2 - h3)
        root = math.sqrt(self.h3_op)
        f3 = self.c3 * (root + (h3 - self.h3_op) / (2.0 * root))
        return np.array([u[0] / self.A1 - f12, f12 - f23, f23 - f3])

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        # the true Jacobian with the outflow's slope exchanged for the tangent's
        jx, ju = super().jacobian(x, u)
        g_true = self.c3 * droot(float(x[2]))
        g_lin = self.c3 / (2.0 * math.sqrt(self.h3_op))
        jx = jx.copy()
        jx[2, 2] += g_true - g_lin
        return jx, ju


@dataclass(frozen=True, kw_only=True)
class ArithmeticMeanHeatExchanger(HeatExchanger):
    """The heat exchanger with the log-mean temperature difference replaced by the
    arithmetic mean ``(a + b) / 2`` of the end differences (the initial state is still
    checked for a temperature cross, as the true plant's)."""

    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        tco, tpo = x[0], x[1]
        # defined for end differences of either sign (the LMTD is not): the model may
        # cross temperatures where the true exchanger cannot
        q = self.UA * 0.5 * ((tpo - self.Tci) + (self.Tpi - tco))
        return np.array(
            [
                2.0 / self.Mc * (u[0] * (self.Tci - tco) + q / self.Cpc),
                2.0 / self.Mp * (self.Fp * (self.Tpi - tpo) - q / self.Cpp),
            ]
        )

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        tco = float(x[0])
        dq_dtco, dq_dtpo = -0.5 * self.UA, 0.5 * self.UA
        gc, gp = 2.0 / self.Mc, 2.0 / self.Mp
        jx = np.array(
            [
                [gc * (-float(u[0]) + dq_dtco / self.Cpc), gc * dq_dtpo / self.Cpc],
                [-gp * dq_dtco / self.Cpp, gp * (-self.Fp - dq_dtpo / self.Cpp)],
            ]
        )
        ju = np.array([[gc * (self.Tci - tco)], [0.0]])
        return jx, ju


@dataclass(frozen=True, kw_only=True)
class MonodBioreactor(Bioreactor):
    """The bioreactor with Haldane kinetics replaced by Monod's
    ``mu = mu_max S / (Km + S)``: the inhibition constant ``K1`` has no effect, so it is
    not among the grey-box parameters."""

    greybox_params: ClassVar[tuple[str, ...]] = ("mu_max", "Km")

    def mu(self, s: float) -> float:
        return self.mu_max * s / (self.Km + s)

    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        bx, s = x[0], x[1]
        d = u[0]
        m = self.mu(s)
        return np.array([(m - d) * bx, -m * bx / self.Yxs + d * (self.Sin - s)])

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        bx, s = float(x[0]), float(x[1])
        d = float(u[0])
        m = self.mu(s)
        dm = self.mu_max * self.Km / (self.Km + s) ** 2
        jx = np.array([[m - d, dm * bx], [-m / self.Yxs, -dm * bx / self.Yxs - d]])
        ju = np.array([[-bx], [self.Sin - s]])
        return jx, ju


def operating_point(plant: Plant) -> NDArray:
    """The true plant's steady state under its nominal input ``u_nom``."""
    return plant.steady_state(plant.u_nom)


def _linear_arrhenius(plant: Any) -> Plant:
    t_op = float(operating_point(plant)[1])
    return LinearArrheniusCSTR(**_fields(plant), T_op=t_op)


def _linear_vle(plant: Any) -> Plant:
    x_nom = tuple(float(v) for v in operating_point(plant))
    return LinearVLEColumn(**_fields(plant), x_nom=x_nom)


def _linear_outflow(plant: Any) -> Plant:
    h3 = float(operating_point(plant)[2])
    return LinearOutflowThreeTank(**_fields(plant), h3_op=h3)


def _amtd(plant: Any) -> Plant:
    return ArithmeticMeanHeatExchanger(**_fields(plant))


def _monod(plant: Any) -> Plant:
    return MonodBioreactor(**_fields(plant))


#: plant name -> mechanism name -> (true plant -> simplified plant)
MECHANISMS: dict[str, dict[str, Callable[[Any], Plant]]] = {
    "cstr": {"linear_arrhenius": _linear_arrhenius},
    "distillation": {"linear_vle": _linear_vle},
    "three_tank": {"linear_outflow": _linear_outflow},
    "heat_exchanger": {"amtd": _amtd},
    "bioreactor": {"monod": _monod},
}

#: per plant, the parameter a wrong-parameter mismatch fixes off its value (``"declared"``
#: as ``mismatch_param``): one NL2SQ does not estimate, with a physical meaning a user
#: would take from a data sheet or a lab measurement
WRONG_PARAMS: dict[str, str] = {
    "three_tank": "A1",
    "cstr": "minus_dH",
    "heat_exchanger": "Fp",
    "bioreactor": "Yxs",
    "distillation": "zF",
}
#: the name that stands for a plant's declared parameter or (first) mechanism
DECLARED = "declared"


def resolve(
    plant: Any, param: str | None, mechanism: str | None
) -> tuple[str | None, str | None]:
    """``(param, mechanism)`` with ``"declared"`` replaced by the plant's
    :data:`WRONG_PARAMS` entry and its first :data:`MECHANISMS` entry."""
    name = getattr(plant, "name", repr(plant))
    if param == DECLARED:
        if name not in WRONG_PARAMS:
            raise MismatchError(
                f"mismatch_param: no parameter is declared for plant {name!r}; "
                f"declared for: {', '.join(WRONG_PARAMS)}"
            )
        param = WRONG_PARAMS[name]
    if mechanism == DECLARED:
        declared = mechanisms(plant)
        if not declared:
            raise MismatchError(
                f"mechanism: none is declared for plant {name!r}; "
                f"declared for: {', '.join(MECHANISMS)}"
            )
        mechanism = declared[0]
    return param, mechanism


#: the true plant class each mechanism's plant must be
_TRUE_CLASS = {
    "cstr": CSTR,
    "distillation": DistillationColumn,
    "three_tank": ThreeTank,
    "heat_exchanger": HeatExchanger,
    "bioreactor": Bioreactor,
}


def _fields(plant: Plant) -> dict[str, Any]:
    """Every dataclass field of ``plant`` (its parameters and operating data)."""
    return {f.name: getattr(plant, f.name) for f in dataclasses.fields(plant)}


def mechanisms(plant: Any) -> tuple[str, ...]:
    """The simplified mechanisms declared for ``plant``."""
    return tuple(MECHANISMS.get(getattr(plant, "name", ""), {}))


def check_mismatch(
    plant: Any,
    estimated: tuple[str, ...],
    *,
    param: str | None,
    factor: float,
    mechanism: str | None,
) -> None:
    """Raise :class:`MismatchError` (one line naming the field and what is allowed)
    unless the mismatch can be built for ``plant`` with ``estimated`` free
    (``"declared"`` stands for the plant's own, :func:`resolve`)."""
    name = getattr(plant, "name", repr(plant))
    param, mechanism = resolve(plant, param, mechanism)
    if mechanism is not None:
        allowed = mechanisms(plant)
        if mechanism not in allowed:
            raise MismatchError(
                f"mechanism: {mechanism!r} is not declared for plant {name!r}; "
                f"allowed: {', '.join(allowed) or 'none'}"
            )
        if not isinstance(plant, _TRUE_CLASS[name]):
            raise MismatchError(
                f"mechanism: plant {name!r} is a {type(plant).__name__}, not the "
                f"{_TRUE_CLASS[name].__name__} the mechanism simplifies"
            )
    if param is not None:
        fixed = [p for p in plant.params if p not in estimated]
        if param not in fixed:
            raise MismatchError(
                f"mismatch_param: {param!r} is not a parameter of plant {name!r} that "
                f"NL2SQ keeps fixed; allowed: {', '.join(fixed)}"
            )
    if not (isinstance(factor, int | float) and math.isfinite(factor) and factor > 0):
        raise MismatchError(
            f"mismatch_factor: must be a positive number, got {factor!r}"
        )


def mismatched_plant(
    plant: Any,
    *,
    param: str | None = None,
    factor: float = 1.0,
    mechanism: str | None = None,
) -> Any:
    """The model NL2SQ fits: ``plant`` with ``mechanism`` simplified and ``param`` fixed
    at ``factor`` times its true value (each optional; neither: ``plant`` itself).

    Parameters
    ----------
    plant : Plant
        The true plant.
    param : str or None
        A parameter to fix at a wrong value (``"declared"``: the plant's
        :data:`WRONG_PARAMS` entry).
    factor : float
        Its value relative to the true one (e.g. 0.8 or 1.2).
    mechanism : str or None
        One of ``MECHANISMS[plant.name]`` (``"declared"``: the first).

    Raises
    ------
    MismatchError
        An unknown mechanism or parameter (the check of ``param`` against the
        estimated parameters is :func:`check_mismatch`'s).
    """
    model = plant
    param, mechanism = resolve(plant, param, mechanism)
    if mechanism is not None:
        check_mismatch(plant, (), param=None, factor=1.0, mechanism=mechanism)
        model = MECHANISMS[plant.name][mechanism](plant)
    if param is not None:
        if param not in plant.params:
            raise MismatchError(
                f"mismatch_param: {param!r} is not a parameter of plant {plant.name!r}; "
                f"allowed: {', '.join(plant.params)}"
            )
        model = model.replace(**{param: factor * float(getattr(plant, param))})
    return model
