"""The plant contract: a frozen dataclass with typed, documented parameters.

Every plant is a continuous-time model ``dx/dt = f(x, u)``, ``y = C x`` (the five plants of
the paper measure one state), with

* parameters declared with :func:`param` (unit, bounds, provenance: ``sourced`` /
  ``recalled`` / ``derived`` / ``chosen``, see ``shared/reference/plants.md``);
* an analytic Jacobian, checked against central differences in the tests;
* operating data: ``x0`` (initial state), ``u_init`` (input before the step), ``u_nom``
  (nominal input, the step target), ``prbs_range`` (PRBS low/high), the admissible input
  range ``u_bounds``;
* a sample time ``dt``, a horizon and a PRBS clock period in the plant's native time unit;
* its key terms (paper Table 3) as named module-level functions, and the names of the
  parameters NL2SQ estimates.

Subclasses register themselves by ``name`` (see :mod:`nlsysid.plants`).
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import root

import nlsysid.plants.inputs as inputs
from nlsysid.plants.errors import InputRangeError as InputRangeError
from nlsysid.plants.errors import InputRangeWarning as InputRangeWarning
from nlsysid.plants.errors import PlantConfigError
from nlsysid.simulate import simulate

PROVENANCES = ("sourced", "recalled", "derived", "chosen")

#: registry ``name -> Plant subclass``; filled by ``Plant.__init_subclass__``
REGISTRY: dict[str, type[Plant]] = {}


def param(
    default: float,
    *,
    unit: str,
    provenance: str,
    bounds: tuple[float, float] = (-math.inf, math.inf),
    doc: str = "",
) -> Any:
    """Declare a physical parameter of a plant.

    Parameters
    ----------
    default : float
        Default value.
    unit : str
        Physical unit (``"l/min"``, ``"K"``, ``"-"`` for dimensionless).
    provenance : {"sourced", "recalled", "derived", "chosen"}
        Where the value comes from (``plants.md`` vocabulary).
    bounds : tuple of float
        Admissible open interval; NL2SQ reads it for its bounded fits.
    doc : str
        One line of meaning and source.
    """
    if provenance not in PROVENANCES:
        raise ValueError(f"provenance must be one of {PROVENANCES}, got {provenance!r}")
    return field(
        default=default,
        metadata={"unit": unit, "provenance": provenance, "bounds": bounds, "doc": doc},
    )


@dataclass(frozen=True)
class KeyTerm:
    """A named key nonlinear term ``k_nl`` of paper Table 3.

    ``func(x, u, plant)`` takes time-first arrays ``x (N, n_x)``, ``u (N, n_u)`` and returns
    ``(N,)``, or ``(N, m)`` for a family of terms (then ``name`` holds ``{i}``, e.g. the
    column's ``y{i}``). It must be a module-level function (picklable).

    ``point(x, u, plant)``, optional, is the same scalar term at one point (``x (n_x,)``,
    ``u (n_u,)`` -> float) for the ODE solver's single-point calls, where numpy's
    per-call overhead on a one-row array dominates. Give it only where it returns
    ``func``'s values bit for bit (e.g. ``math.sqrt``, correctly rounded like
    ``np.sqrt``; not ``math.exp``, which may differ from ``np.exp`` in the last bit), so
    that a fit does not depend on which one ran.
    """

    name: str
    func: Callable[[NDArray, NDArray, Any], NDArray]
    doc: str = ""
    point: Callable[[NDArray, NDArray, Any], float] | None = None

    def __post_init__(self) -> None:
        # KeyTerm(func, "name") (arguments swapped) would otherwise fail at the first fit
        if not isinstance(self.name, str) or not self.name:
            raise PlantConfigError(
                f"KeyTerm: name must be a non-empty str (the column label), got "
                f"{self.name!r}"
            )
        for what in ("func", "point"):
            f = getattr(self, what)
            if not callable(f) and not (what == "point" and f is None):
                raise PlantConfigError(
                    f"KeyTerm {self.name!r}: {what} must be a function f(x, u, plant), "
                    f"got {f!r}"
                )

    def __call__(self, x: NDArray, u: NDArray, plant: Any) -> NDArray:
        """Evaluate on time-first arrays; returns ``(N, m)`` (``m = 1`` for a scalar term)."""
        v = np.asarray(
            self.func(np.atleast_2d(x), np.atleast_2d(u), plant), dtype=float
        )
        return v[:, None] if v.ndim == 1 else v

    def labels(self, m: int) -> list[str]:
        """Column names: ``name`` itself, or ``name.format(i=1..m)`` for a family."""
        if m == 1 and "{i}" not in self.name:
            return [self.name]
        return [self.name.format(i=i + 1) for i in range(m)]


@dataclass(frozen=True, kw_only=True)
class Plant(ABC):
    """Continuous-time plant ``dx/dt = f(x, u)``, ``y = x[output_states]``.

    Class attributes (set by each subclass)
    ---------------------------------------
    name, state_names, state_units, input_names, input_units, output_states, time_unit,
    citation, key_terms, greybox_params, analytic_params, state_scale.

    Fields common to all plants (operating data and sampling; overridable by config)
    -------------------------------------------------------------------------------
    x0, u_init, u_nom, prbs_range, u_bounds, dt, horizon, prbs_period.

    Per-input operating data
    ------------------------
    ``prbs_range`` and ``u_bounds`` are one pair ``(low, high)`` shared by every input
    (every SISO plant) or a tuple of pairs, one per input; ``prbs_period`` likewise one
    period or one per input. Hydra's lists (of lists) become tuples; a one-input plant's
    single pair in a tuple is stored as the pair itself, so SISO readers of
    ``prbs_range`` keep their pair. Read input ``j``'s value with :meth:`prbs_range_of`,
    :meth:`prbs_period_of` and :meth:`input_bounds_of`.
    """

    name: ClassVar[str]
    state_names: ClassVar[tuple[str, ...]]
    state_units: ClassVar[tuple[str, ...]]
    input_names: ClassVar[tuple[str, ...]]
    input_units: ClassVar[tuple[str, ...]]
    output_states: ClassVar[tuple[int, ...]]
    time_unit: ClassVar[str]
    citation: ClassVar[str] = ""
    #: key nonlinear terms k_nl of paper Table 3 (decoded)
    key_terms: ClassVar[tuple[KeyTerm, ...]] = ()
    #: library terms of paper Table 3 beyond the key terms, in the feature vocabulary of
    #: :mod:`nlsysid.identify.libraries` (``"1"``, ``"u"``, ``"x"``, ``"xx"``, ``"xu"``)
    library_terms: ClassVar[tuple[str, ...]] = ("1", "x", "u", "xx", "xu")
    #: physical parameters NL2SQ estimates (paper §3.2)
    greybox_params: ClassVar[tuple[str, ...]] = ()
    #: parameters whose ``df/dtheta`` :meth:`rhs_param_derivative` gives in closed form
    #: (NL2SQ's sensitivities difference ``rhs`` for any other)
    analytic_params: ClassVar[tuple[str, ...]] = ()
    #: typical magnitude of each state (for tolerances and regression scaling)
    state_scale: ClassVar[tuple[float, ...]] = ()

    x0: tuple[float, ...] = ()
    u_init: tuple[float, ...] = ()
    u_nom: tuple[float, ...] = ()
    #: PRBS low/high: one pair shared by every input, or one pair per input
    prbs_range: tuple[float, float] | tuple[tuple[float, float], ...] = (0.0, 1.0)
    #: physically admissible input range (shared, or one pair per input): outside it
    #: is an error
    u_bounds: tuple[float, float] | tuple[tuple[float, float], ...] = (
        -math.inf,
        math.inf,
    )
    dt: float = 1.0
    horizon: float = 100.0
    #: PRBS clock: one period shared by every input, or one per input
    prbs_period: float | tuple[float, ...] = 10.0

    # ------------------------------------------------------------------ registry

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "name" in vars(cls):
            REGISTRY[cls.name] = cls
        # a subclass with its own rhs but not its own df/dtheta: the inherited closed
        # forms belong to the parent's equations, so they are dropped (differences)
        own = vars(cls)
        if (
            "rhs" in own
            and "rhs_param_derivative" not in own
            and "analytic_params" not in own
        ):
            cls.analytic_params = ()

    # ------------------------------------------------------------------ validation

    def __post_init__(self) -> None:
        _check_declarations(type(self))
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, list):  # Hydra/YAML hand (nested) lists: tuples
                value = inputs.tuples(value)
                object.__setattr__(self, f.name, value)
            if "unit" in f.metadata:
                if not isinstance(value, int | float) or not math.isfinite(value):
                    raise PlantConfigError(
                        f"{self.name}: parameter {f.name!r} must be a finite number, "
                        f"got {value!r}"
                    )
                lo, hi = f.metadata["bounds"]
                if not lo < value < hi:
                    raise PlantConfigError(
                        f"{self.name}: parameter {f.name!r} = {value} outside its "
                        f"admissible range ({lo}, {hi}) [{f.metadata['unit']}]"
                    )
        n_x, n_u = self.n_states, self.n_inputs
        for fname, n in (("x0", n_x), ("u_init", n_u), ("u_nom", n_u)):
            v = getattr(self, fname)
            if len(v) != n or not all(math.isfinite(float(a)) for a in v):
                raise PlantConfigError(
                    f"{self.name}: {fname} must hold {n} finite numbers, got {v!r}"
                )
        for fname in ("prbs_range", "u_bounds"):
            object.__setattr__(self, fname, inputs.pairs(self, fname))
        object.__setattr__(self, "prbs_period", inputs.periods(self))
        for fname in ("dt", "horizon"):
            v = getattr(self, fname)
            if not math.isfinite(v) or v <= 0:
                raise PlantConfigError(
                    f"{self.name}: {fname} must be positive, got {v}"
                )
        if self.horizon < self.dt:
            raise PlantConfigError(
                f"{self.name}: horizon ({self.horizon}) is shorter than one sample "
                f"(dt = {self.dt})"
            )
        if type(self).check_joint_input is not Plant.check_joint_input:
            self._check_operating_data_jointly()

    def _check_operating_data_jointly(self) -> None:
        """The joint input limit on every corner of the PRBS range, ``u_init`` and
        ``u_nom`` (a PRBS reaches every corner)."""
        corners = itertools.product(*map(self.prbs_range_of, range(self.n_inputs)))
        for where, rows in (
            ("prbs_range corner", list(corners)),
            ("u_init", [self.u_init]),
            ("u_nom", [self.u_nom]),
        ):
            try:
                self.check_joint_input(np.array(rows, dtype=float), where=where)
            except InputRangeError as exc:
                raise PlantConfigError(str(exc)) from exc

    def prbs_range_of(self, j: int) -> tuple[float, float]:
        """Input ``j``'s PRBS levels ``(low, high)`` (the shared pair, or its own)."""
        j = inputs.index(self, j)
        r = self.prbs_range
        return r if inputs.is_pair(r) else r[j]  # type: ignore[return-value]

    def prbs_period_of(self, j: int) -> float:
        """Input ``j``'s PRBS clock period (the shared one, or its own)."""
        j = inputs.index(self, j)
        p = self.prbs_period
        return float(p[j] if isinstance(p, tuple) else p)

    # ------------------------------------------------------------------ sizes, names

    @property
    def n_states(self) -> int:
        return len(self.state_names)

    @property
    def n_inputs(self) -> int:
        return len(self.input_names)

    @property
    def n_outputs(self) -> int:
        return len(self.output_states)

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(self.state_names[i] for i in self.output_states)

    @property
    def output_units(self) -> tuple[str, ...]:
        return tuple(self.state_units[i] for i in self.output_states)

    @property
    def params(self) -> dict[str, float]:
        """Physical parameters ``{name: value}`` (fields declared with :func:`param`)."""
        return {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if "unit" in f.metadata
        }

    @classmethod
    def param_info(cls) -> dict[str, dict[str, Any]]:
        """Unit, provenance, bounds and doc of every physical parameter."""
        return {
            f.name: {"default": f.default, **f.metadata}
            for f in dataclasses.fields(cls)
            if "unit" in f.metadata
        }

    def replace(self, **changes: Any) -> Self:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    @property
    def scale(self) -> NDArray:
        """Typical magnitude of each state (``state_scale``, else ``|x0|`` or 1)."""
        if self.state_scale:
            return np.asarray(self.state_scale, dtype=float)
        return np.maximum(np.abs(np.asarray(self.x0, dtype=float)), 1.0)

    # ------------------------------------------------------------------ model

    @abstractmethod
    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        """Right-hand side ``f(x, u)`` with ``x (n_x,)``, ``u (n_u,)``."""

    @abstractmethod
    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        """Analytic ``(df/dx (n_x, n_x), df/du (n_x, n_u))``."""

    def rhs_param_derivative(
        self, x: NDArray, u: NDArray, f0: NDArray, names: Sequence[str]
    ) -> NDArray:
        """Analytic ``df/dtheta`` at ``(x, u)``, shape ``(n_x, len(names))``.

        The forcing term of the sensitivity equations (paper Eq. 23's Jacobian; see
        :mod:`nlsysid.identify.sensitivity`). ``f0 = rhs(t, x, u)`` (a capacity or mass
        ``M`` dividing a balance has ``d f_i / d M = -f_i / M``). ``names`` must be among
        :attr:`analytic_params`; plants with none do not override this.
        """
        raise NotImplementedError(
            f"{self.name}: no analytic df/dtheta for {list(names)} "
            f"(analytic_params = {list(self.analytic_params)})"
        )

    def jacobian_x(self, x: NDArray, u: NDArray) -> NDArray:
        """``df/dx`` only (the form the stiff solvers take)."""
        return self.jacobian(x, u)[0]

    def jacobian_fd(
        self, x: ArrayLike, u: ArrayLike, *, rel_step: float = 1e-6
    ) -> tuple[NDArray, NDArray]:
        """Central-difference Jacobian (the reference the analytic one is tested on)."""
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        z = np.concatenate([x, u])
        n_x = x.size
        # typical size of each variable: the state scale; for inputs the PRBS span (a fixed
        # tiny floor would make the step round-off bound at u = 0)
        u_typ = [abs(hi - lo) for lo, hi in map(self.prbs_range_of, range(u.size))]
        typ = np.concatenate([self.scale, np.asarray(u_typ, dtype=float)])
        cols = []
        for i in range(z.size):
            h = rel_step * max(abs(z[i]), float(typ[i]))
            zp, zm = z.copy(), z.copy()
            zp[i] += h
            zm[i] -= h
            fp = self.rhs(0.0, zp[:n_x], zp[n_x:])
            fm = self.rhs(0.0, zm[:n_x], zm[n_x:])
            cols.append((fp - fm) / (2 * h))
        full = np.column_stack(cols)
        return full[:, :n_x], full[:, n_x:]

    def output(self, x: ArrayLike) -> NDArray:
        """Measured output ``y = x[..., output_states]`` (works on ``(n_x,)`` or ``(N, n_x)``)."""
        return np.asarray(x, dtype=float)[..., list(self.output_states)]

    def output_matrix(self) -> NDArray:
        """``C`` with ``y = C x`` (the five plants measure states directly)."""
        c = np.zeros((self.n_outputs, self.n_states))
        for row, i in enumerate(self.output_states):
            c[row, i] = 1.0
        return c

    def check_state(self, x: NDArray) -> None:  # noqa: B027 - optional hook
        """Raise ``ValueError`` if ``x`` is outside the model's domain (e.g. a temperature
        cross in an LMTD). Called by the simulator on the initial state."""

    def input_bounds(self) -> tuple[float, float]:
        """The physically admissible input range (closed) of a plant whose inputs share
        one (every SISO plant); default ``u_bounds``.

        A subclass may override it (the SISO column: ``D >= 0`` and ``B >= 0``); then
        :meth:`input_bounds_of` bounds every input by it as well as by ``u_bounds``. A
        plant with per-input ``u_bounds`` has no single range: use
        :meth:`input_bounds_of`.
        """
        if not inputs.is_pair(self.u_bounds):
            raise ValueError(
                f"{self.name}: u_bounds is per input ({', '.join(self.input_names)}): "
                "use input_bounds_of(j)"
            )
        return self.u_bounds  # type: ignore[return-value]

    def input_bounds_of(self, j: int) -> tuple[float, float]:
        """Input ``j``'s admissible range (closed): its ``u_bounds`` pair, intersected
        with :meth:`input_bounds` where a subclass overrides that (the SISO hook).

        A plant whose limits are joint (the LV column's ``D = V - L >= 0``) overrides
        :meth:`check_joint_input` as well: a box per input cannot say it.
        """
        j = inputs.index(self, j)
        b = self.u_bounds
        lo, hi = b if inputs.is_pair(b) else b[j]  # type: ignore[misc]
        if type(self).input_bounds is not Plant.input_bounds:
            olo, ohi = self.input_bounds()
            lo, hi = max(lo, olo), min(hi, ohi)
        return lo, hi

    def check_input(self, u: ArrayLike, *, where: str = "u") -> None:
        """Error outside the admissible range (:meth:`input_bounds_of`: physically
        impossible); warning outside the paper's operating range (input ``j``'s
        :meth:`prbs_range_of` widened to include ``u_init[j]`` and ``u_nom[j]``).
        Checked column by column; the message names the input and its unit."""
        u = inputs.columns(self, u)
        # the warning points at the code that called this method's caller
        inputs.check_columns(self, u, where, stacklevel=3)
        self.check_joint_input(u, where=where)

    def check_joint_input(self, u: NDArray, *, where: str = "u") -> None:  # noqa: B027
        """Raise :class:`InputRangeError` where the inputs together leave the admissible
        range (``u (N, n_u)``, after the per-input checks); a plant whose limits are
        joint overrides it (the LV column: ``D >= 0`` and ``B >= 0``)."""

    # ------------------------------------------------------------------ steady state

    def steady_state(
        self, u: ArrayLike, x_guess: ArrayLike | None = None, *, tol: float = 1e-12
    ) -> NDArray:
        """Steady state under the constant input ``u``, on the plant's operating branch.

        Without ``x_guess`` the plant is first integrated from ``x0`` under ``u`` for
        several horizons (so the branch is the one the plant reaches from its initial state),
        then refined by Newton's method with the analytic Jacobian.
        """
        u = np.atleast_1d(np.asarray(u, dtype=float))
        if x_guess is None:
            t = np.array([0.0, 5.0 * self.horizon])
            traj = simulate(self, t, np.vstack([u, u]), check_input=False)
            x_guess = traj.x[-1]
        x_guess = np.asarray(x_guess, dtype=float)
        s = self.scale

        def fun(z: NDArray) -> NDArray:
            return self.rhs(0.0, z * s, u) * 1.0

        def jac(z: NDArray) -> NDArray:
            return self.jacobian(z * s, u)[0] * s[None, :]

        sol = root(fun, x_guess / s, jac=jac, method="hybr", tol=tol)
        x = sol.x * s
        # hybr reports "not making good progress" when the guess is already converged:
        # accept any point whose scaled residual is at rounding level
        res = np.abs(fun(sol.x)) * (self.horizon / s)
        if not sol.success and np.all(np.isfinite(res)) and res.max() < 1e-9:
            return x
        if not sol.success or not np.all(np.isfinite(x)):
            raise RuntimeError(
                f"{self.name}: steady state at u={u} not found ({sol.message})"
            )
        return x

    def eigenvalues(self, x: ArrayLike, u: ArrayLike) -> NDArray:
        """Eigenvalues of ``df/dx`` at ``(x, u)``."""
        return np.linalg.eigvals(self.jacobian(x, u)[0])


# ---------------------------------------------------------------------- declarations

#: the class attributes every plant declares: (name, what is allowed)
_DECLARED = (
    ("state_names", "a tuple of str, one per state"),
    ("state_units", "a tuple of str, one per state (e.g. ('m', 'K'); '-' if none)"),
    ("input_names", "a tuple of str, one per input"),
    ("input_units", "a tuple of str, one per input (e.g. ('m^3/s',); '-' if none)"),
    ("output_states", "a tuple of state indices (int), one per output"),
    ("time_unit", "a non-empty str (e.g. 's', 'min', 'h')"),
)


def _is_classvar(annotation: Any) -> bool:
    text = annotation if isinstance(annotation, str) else repr(annotation)
    return text.startswith(("ClassVar", "typing.ClassVar"))


def _undecorated_fields(cls: type) -> tuple[str, list[str]]:
    """The first class below :class:`Plant` in ``cls``'s MRO that declares fields without
    ``@dataclass`` (so they would be ignored), and those fields; ``("", [])`` if none."""
    fields = {f.name for f in dataclasses.fields(cls)}
    for klass in cls.__mro__:
        if klass is Plant:
            break
        if "__dataclass_fields__" in vars(klass):
            continue
        own = vars(klass)
        names = [
            n
            for n, v in own.items()
            if isinstance(v, dataclasses.Field) or (n in fields and not callable(v))
        ]
        annotations = own.get("__annotations__", {})
        names += [n for n, a in annotations.items() if not _is_classvar(a)]
        if names:
            return klass.__name__, list(dict.fromkeys(names))
    return "", []


@functools.cache
def _check_declarations(cls: type[Plant]) -> None:
    """The class-level contract of a plant, checked once per class at its first
    construction (``@dataclass`` runs after ``__init_subclass__``, so not earlier)."""
    who, names = _undecorated_fields(cls)
    if names:
        raise PlantConfigError(
            f"{who} is not a dataclass: decorate it with "
            f"@dataclass(frozen=True, kw_only=True) (without it its fields {names} are "
            "ignored and the defaults of Plant apply)"
        )
    label = getattr(cls, "name", cls.__name__)
    for attr, allowed in _DECLARED:
        if not hasattr(cls, attr):
            raise PlantConfigError(
                f"{label}: class attribute {attr!r} is missing; declare it as {allowed}"
            )
    for attr, n_attr in (
        ("state_units", "state_names"),
        ("input_units", "input_names"),
    ):
        value, names_ = getattr(cls, attr), getattr(cls, n_attr)
        if (
            isinstance(value, str)
            or len(value) != len(names_)
            or not all(isinstance(v, str) for v in value)
        ):
            raise PlantConfigError(
                f"{label}: {attr} must be a tuple of {len(names_)} str, one per entry of "
                f"{n_attr} {tuple(names_)}, got {value!r}"
            )
    if not isinstance(cls.time_unit, str) or not cls.time_unit:
        raise PlantConfigError(
            f"{label}: time_unit must be a non-empty str (e.g. 's', 'min', 'h'), got "
            f"{cls.time_unit!r}"
        )
    n_x = len(cls.state_names)
    if not cls.output_states or not all(
        isinstance(i, int) and 0 <= i < n_x for i in cls.output_states
    ):
        raise PlantConfigError(
            f"{label}: output_states must be a non-empty tuple of state indices in "
            f"0..{n_x - 1}, got {cls.output_states!r}"
        )
    for i, kt in enumerate(cls.key_terms):
        if not isinstance(kt, KeyTerm):
            what = getattr(kt, "__name__", repr(kt))
            raise PlantConfigError(
                f"{label}: key_terms[{i}] ({what}) must be a KeyTerm(name, func), e.g. "
                f"KeyTerm('sqrt(h)', {what}), got {type(kt).__name__}"
            )
