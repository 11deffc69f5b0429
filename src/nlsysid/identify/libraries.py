"""Feature libraries Θ(X, U) for kSINDYc and SINDYc (paper Eqs. 9 and 16, Table 3).

Every candidate term is a *monomial in an augmented base* ``b = [x, u, k(x, u)]``: the
states, the inputs and the key nonlinear terms ``k_nl`` of the plant (evaluated on the
physical, unscaled states, ``KeyTerm(x, u, plant) -> (N, m)``). A term is a tuple of base
indices (``()`` is the bias, ``(0, 0)`` is ``x_1^2``, ``(0, n_x + n_u)`` is ``x_1 k_1``), so
one small evaluator (:class:`Monomials`) serves both the key-term library of kSINDYc and
the plain polynomial library of SINDYc, and the identified right-hand side is evaluated
vectorised without pysindy's per-call overhead.

The vocabulary of ``Plant.library_terms`` (paper Table 3, garbled entries decoded)
-----------------------------------------------------------------------------------

======== ===========================================  =================================
code     columns                                      count (n_x states, n_u inputs,
                                                      n_k key-term columns)
======== ===========================================  =================================
``1``    bias                                          1
``x``    ``x_i``                                       n_x
``u``    ``u_j``                                       n_u
``xx``   ``x_i x_l``, ``i <= l`` (squares and cross)   n_x (n_x + 1) / 2
``xx_cross`` ``x_i x_l``, ``i < l``                    n_x (n_x - 1) / 2
``x2``   ``x_i^2``                                     n_x
``xu``   ``x_i u_j``                                   n_x n_u
``uu``   ``u_j u_l``, ``j <= l``                       n_u (n_u + 1) / 2
``k``    ``k_m``                                       n_k
``xk``   ``x_i k_m``                                   n_x n_k
``uk``   ``u_j k_m``                                   n_u n_k
======== ===========================================  =================================

The columns always come in this canonical order, duplicates removed (``xx`` with ``x2``
gives each square once), whatever order the plant lists its codes in.

How each row of Table 3 maps to the vocabulary (what the plants declare)
------------------------------------------------------------------------

* **Three tank** — Table 3: ``[k_nl u h1 h2 h3 h1h2 h2h3 h3h1 h1u h2u h3u]`` with
  ``k_nl = sqrt(h1-h2), sqrt(h2-h3), sqrt(h3)`` → ``("k", "u", "x", "xx_cross", "xu")``:
  the cross products only (Table 3 has no squares and no bias). The true right-hand side
  (Eqs. 32-34) is *in* the library: ``dh1/dt = q1/A1 - c12 sqrt(h1-h2)`` etc.
* **CSTR** — Table 3: ``[k_nl u Ca T Ca^2 T^2 Ca T Ca u T u]`` with ``k_nl`` printed
  ``e^(u/RT)``, decoded as the Arrhenius factor ``exp(-E/RT)`` →
  ``("1", "x", "u", "xx", "xu", "k", "xk")``. Beyond the printed row the library adds
  ``Ca exp(-E/RT)`` (the reaction rate ``k0 Ca exp(-E/RT)`` of Eqs. 36-37 is this
  product, not ``k_nl`` alone) and a bias (the feed terms ``q/V Caf``, ``q/V Tf``).
  The cooling term ``qc [1 - exp(-hA/(qc rho_c Cp_c))] (Tcf - T)`` is only
  *approximately* in the library: with the paper's values ``hA/(qc rho_c Cp_c) ≈ 7``,
  so ``exp(-7) ≈ 9e-4`` and the term is ``≈ qc (Tcf - T)`` = ``Tcf qc - T qc`` to about
  0.1-0.2 % (``qc exp(-hA/(qc rho_c Cp_c))`` is 0.04-0.19 l/min over the PRBS range); the
  remainder is absorbed by the other columns and shifts the identified energy-balance
  coefficients slightly (``tests/test_ksindyc.py`` allows 1 %; the A balance is exact).
* **Heat exchanger** — Table 3: ``[k_nl u Tco Tpo Tco^2 Tpo^2 Tco Tpo Tco u Tpo u]``
  with ``k_nl = log((Tpo-Tci)/(Tpi-Tco))`` → ``("1", "k", "u", "x", "xx", "xu", "xk")``
  with ``k = 1/log(...)``: the log divides the end-difference gap in
  ``UA dTlm = UA ((Tpo - Tci) - (Tpi - Tco)) / log(...)``, so ``1/log``, ``Tco/log`` and
  ``Tpo/log`` span ``dTlm`` exactly; the bias carries ``Fp Tpi`` (Eqs. 39-42). Caveat:
  ``1/log`` is infinite on the line ``Tpo - Tci = Tpi - Tco``, which every run from
  (115, 150) °F crosses in its first transient; the product ``(Tpo + Tco - Tci - Tpi)/log``
  stays finite only if the identified coefficients cancel exactly there, so a candidate
  whose coefficients do not stalls at the line and is stopped as diverged (the sweep
  discards it).
  The LMTD itself as the key term (finite everywhere) would avoid this.
* **Bioreactor** — Table 3: ``[k_nl u X S X^2 S^2 SX Su Xu]`` with ``k_nl`` printed
  ``mu_max/(K1 S)``, decoded as the Haldane fraction ``mu(S) = S/(Km + S + K1 S^2)`` →
  ``("k", "u", "x", "xx", "xu", "xk")``: the growth term ``mu_max X mu(S)`` is the
  product ``X mu(S)`` (Eqs. 43-46), so ``dX/dt = mu_max X mu(S) - X D`` and
  ``dS/dt = -mu_max/Yxs X mu(S) + Sin D - S D`` lie in the library exactly.
* **Distillation column** — Table 3: ``[k_nl u x_i x_i^2 x_i u]`` with ``k_nl`` printed
  ``xx/(1+(x-1)^x)``, decoded as the stage equilibrium ``y_i = alpha x_i/(1 + (alpha-1)
  x_i)``, one key-term column per stage → ``("1", "k", "u", "x", "x2", "xu")``: squares
  only, plus a bias for the feed ``F zF`` (Eqs. 47-52 are linear in ``x_i``, ``y_i`` and
  ``L x_i``, so the column is in the library exactly).

A user plant declares its own ``key_terms`` and ``library_terms`` and works unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from pysindy import PolynomialLibrary
from pysindy.feature_library.base import BaseFeatureLibrary, x_sequence_or_item
from pysindy.utils import AxesArray
from sklearn.utils.validation import check_is_fitted

from nlsysid.plants.base import KeyTerm

if TYPE_CHECKING:
    from nlsysid.plants.base import Plant

#: the codes of ``Plant.library_terms``, in the canonical column order
VOCABULARY: tuple[str, ...] = (
    "1",
    "x",
    "u",
    "xx",
    "xx_cross",
    "x2",
    "xu",
    "uu",
    "k",
    "xk",
    "uk",
)


class LibraryError(ValueError):
    """A library specification is invalid (the message names the code or term)."""


class CollinearColumnsWarning(UserWarning):
    """Library columns are linearly dependent on the training data, so the regression
    cannot tell their coefficients apart (e.g. a binary input: ``u^2 = (a + b) u - a b``)."""


#: a direction of the column-normalised library counts as exactly dependent when its
#: singular value is below this fraction of the largest: rounding error, not a relation
#: that holds only to the integrator's tolerance (an invariant of the dynamics, such as
#: the bioreactor's line) or a near-collinearity (the CSTR's ``1, T, T^2``)
COLLINEAR_RTOL = 1e-12


def dependent_columns(theta: NDArray, rtol: float = COLLINEAR_RTOL) -> list[int]:
    """Columns of ``theta (N, p)`` that take part in an exact linear dependence.

    Each column is scaled to unit norm (so the test does not depend on units); a right
    singular vector whose singular value is at most ``rtol`` times the largest spans a
    dependence, and the columns with a non-negligible weight in it are returned (sorted).
    An all-zero column is dependent on its own. ``theta`` may be any matrix with the same
    column space relations, e.g. the R factor of a QR of the rows.
    """
    a = np.asarray(theta, dtype=float)
    norms = np.linalg.norm(a, axis=0)
    zero = norms == 0
    keep = np.flatnonzero(~zero)
    out = set(np.flatnonzero(zero).tolist())
    if keep.size > 1:
        s, vt = np.linalg.svd(a[:, keep] / norms[keep])[1:]
        # fewer rows than columns: the missing singular values are zeros
        s = np.concatenate([s, np.zeros(keep.size - s.size)])
        null = vt[s <= rtol * s[0]]
        if null.size:
            weight = np.max(np.abs(null), axis=0)
            out |= set(keep[weight > 1e-6].tolist())
    return sorted(out)


# ---------------------------------------------------------------------- monomials


class Monomials:
    """Products of columns of a base matrix, evaluated vectorised.

    Parameters
    ----------
    combos : sequence of tuple of int
        One tuple of base-column indices per feature (``()`` = bias, repeats = powers).
    n_base : int
        Number of base columns.

    Notes
    -----
    Features are grouped by degree, so an evaluation is one ``take``/``prod`` per degree
    (a handful of numpy calls, also for a single sample inside an ODE right-hand side).
    Picklable (plain arrays only).
    """

    def __init__(self, combos: Sequence[tuple[int, ...]], n_base: int) -> None:
        self.combos = [tuple(int(i) for i in c) for c in combos]
        self.n_base = int(n_base)
        for c in self.combos:
            if any(not 0 <= i < self.n_base for i in c):
                raise LibraryError(f"monomial {c} indexes outside a base of {n_base}")
        self._groups: list[tuple[NDArray, NDArray]] = []
        degrees = np.array([len(c) for c in self.combos], dtype=int)
        for d in np.unique(degrees):
            pos = np.flatnonzero(degrees == d)
            idx = np.array([self.combos[p] for p in pos], dtype=int).reshape(
                pos.size, d
            )
            self._groups.append((pos, idx))

    @property
    def n_features(self) -> int:
        return len(self.combos)

    def __call__(self, base: NDArray) -> NDArray:
        """Features ``(N, n_features)`` of ``base (N, n_base)``."""
        base = np.asarray(base, dtype=float)
        out = np.empty((base.shape[0], len(self.combos)))
        for pos, idx in self._groups:
            if idx.shape[1] == 0:
                out[:, pos] = 1.0
            elif idx.shape[1] == 1:
                out[:, pos] = base[:, idx[:, 0]]
            else:
                out[:, pos] = np.prod(base[:, idx], axis=2)
        return out

    def one(self, base: NDArray) -> NDArray:
        """Features ``(n_features,)`` of one base vector ``(n_base,)`` (the ODE hot path)."""
        out = np.empty(len(self.combos))
        for pos, idx in self._groups:
            if idx.shape[1] == 0:
                out[pos] = 1.0
            elif idx.shape[1] == 1:
                out[pos] = base[idx[:, 0]]
            else:
                out[pos] = np.prod(base[idx], axis=1)
        return out

    def subset(self, columns: Sequence[int] | NDArray) -> Monomials:
        """The monomials of the given feature columns only."""
        return Monomials([self.combos[int(c)] for c in columns], self.n_base)

    def names(self, base_names: Sequence[str]) -> list[str]:
        """Readable names: ``"1"``, ``"Ca"``, ``"Ca^2"``, ``"T qc"``, ``"Ca exp(-E/RT)"``."""
        out = []
        for c in self.combos:
            if not c:
                out.append("1")
                continue
            parts = []
            for i in dict.fromkeys(c):  # first-appearance order, counted
                p = c.count(i)
                parts.append(base_names[i] if p == 1 else f"{base_names[i]}^{p}")
            out.append(" ".join(parts))
        return out

    def __getstate__(self) -> dict[str, Any]:
        return {"combos": self.combos, "n_base": self.n_base}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["combos"], state["n_base"])  # type: ignore[misc]


def vocabulary_combos(
    terms: Sequence[str], n_x: int, n_u: int, n_k: int
) -> list[tuple[int, ...]]:
    """Monomials (over ``[x, u, k]``) of a ``library_terms`` vocabulary, canonical order.

    Raises
    ------
    LibraryError
        For an unknown code, or a key-term code (``k``, ``xk``, ``uk``) without key terms.
    """
    terms = tuple(terms)
    unknown = [c for c in terms if c not in VOCABULARY]
    if unknown:
        raise LibraryError(
            f"unknown library term code(s) {unknown}; the vocabulary is {list(VOCABULARY)}"
        )
    if not terms:
        raise LibraryError("library_terms is empty")
    needs_k = [c for c in terms if c in ("k", "xk", "uk")]
    if needs_k and n_k == 0:
        raise LibraryError(
            f"library term code(s) {needs_k} need key terms; the plant has none"
        )
    xs = range(n_x)
    us = range(n_x, n_x + n_u)
    ks = range(n_x + n_u, n_x + n_u + n_k)
    blocks: dict[str, list[tuple[int, ...]]] = {
        "1": [()],
        "x": [(i,) for i in xs],
        "u": [(j,) for j in us],
        "xx": [(i, k) for i in xs for k in xs if i <= k],
        "xx_cross": [(i, k) for i in xs for k in xs if i < k],
        "x2": [(i, i) for i in xs],
        "xu": [(i, j) for i in xs for j in us],
        "uu": [(j, k) for j in us for k in us if j <= k],
        "k": [(m,) for m in ks],
        "xk": [(i, m) for i in xs for m in ks],
        "uk": [(j, m) for j in us for m in ks],
    }
    combos: dict[tuple[int, ...], None] = {}
    for code in VOCABULARY:
        if code in terms:
            for c in blocks[code]:
                combos.setdefault(c, None)
    return list(combos)


def polynomial_combos(library: PolynomialLibrary) -> list[tuple[int, ...]]:
    """The monomials of a fitted pysindy ``PolynomialLibrary``, in its column order."""
    return [
        tuple(int(i) for i in np.repeat(np.arange(row.size), row))
        for row in library.powers_
    ]


# ---------------------------------------------------------------------- key terms


def key_term_values(
    plant: Plant, x: NDArray, u: NDArray, key_terms: Sequence[Any] | None = None
) -> NDArray:
    """All key-term columns ``(N, n_k)`` on physical states ``x (N, n_x)``, ``u (N, n_u)``."""
    kts = plant.key_terms if key_terms is None else key_terms
    if not kts:
        return np.empty((np.shape(x)[0], 0))
    with np.errstate(
        all="ignore"
    ):  # a model wandering off the domain: NaN, not a crash
        cols = [kt(x, u, plant) for kt in kts]
    return np.hstack(cols)


def key_term_sizes(
    key_terms: Sequence[Any], x: NDArray, u: NDArray, plant: Plant
) -> list[int]:
    """Columns per key term, each checked to be a :class:`~nlsysid.plants.KeyTerm` that
    returns one value (or one row of ``m``) per sample.

    Raises
    ------
    LibraryError
        Naming the term: a plain function (not wrapped in ``KeyTerm``), or a result that
        is a scalar or does not have one row per sample.
    """
    n = min(2, x.shape[0])  # two rows tell a per-sample array from a scalar or a row
    sizes = []
    for i, kt in enumerate(key_terms):
        if not isinstance(kt, KeyTerm):
            what = getattr(kt, "__name__", repr(kt))
            raise LibraryError(
                f"key term {i} ({what}) must be a KeyTerm(name, func), e.g. "
                f"KeyTerm('{what}', {what}), got {type(kt).__name__}"
            )
        with np.errstate(all="ignore"):
            v = np.asarray(kt.func(x[:n], u[:n], plant), dtype=float)
        if v.ndim not in (1, 2) or v.shape[0] != n:
            raise LibraryError(
                f"key term {kt.name!r} must return an array (N,) or (N, m), one row per "
                f"sample of x (N, n_x); on {n} samples it returned shape {v.shape}"
            )
        sizes.append(1 if v.ndim == 1 else int(v.shape[1]))
    return sizes


def key_term_labels(plant: Plant, sizes: Sequence[int], key_terms=None) -> list[str]:
    kts = plant.key_terms if key_terms is None else key_terms
    out: list[str] = []
    for kt, m in zip(kts, sizes, strict=True):
        out.extend(kt.labels(int(m)))
    return out


# ---------------------------------------------------------------------- the library


class KeyTermLibrary(BaseFeatureLibrary):
    """The kSINDYc candidate library Θ(X, U) of paper Eq. 16 / Table 3, a pysindy library.

    Parameters
    ----------
    plant : Plant
        Supplies the key terms (``plant.key_terms``, evaluated on physical states with the
        plant's parameters), the state/input split of pysindy's ``[x, u]`` input and the
        default vocabulary (``plant.library_terms``).
    terms : sequence of str, optional
        Vocabulary override (see the module docstring); default ``plant.library_terms``.
    key_terms : sequence of KeyTerm, optional
        Key-term override; default ``plant.key_terms``.

    Attributes
    ----------
    combos_ : list of tuple of int
        The monomial of each column over the base ``[x, u, k]``.
    key_sizes_ : list of int
        Columns per key term (a family such as the column's ``y{i}`` has several).
    n_features_in_, n_output_features_ : int
        pysindy's sizes (``n_x + n_u`` in, columns out).

    Notes
    -----
    pysindy hands the library states and controls concatenated (states first), so
    ``SINDy(feature_library=KeyTermLibrary(plant)).fit(x, t=t, u=u)`` works as with any
    pysindy library. Pickles with plain :mod:`pickle` (the key terms are module-level
    functions) and clones with :func:`sklearn.base.clone`.
    """

    def __init__(
        self,
        plant: Plant,
        terms: Sequence[str] | None = None,
        key_terms: Sequence[Any] | None = None,
    ) -> None:
        self.plant = plant
        self.terms = terms
        self.key_terms = key_terms

    # -------------------------------------------------------------- helpers

    def _n_x(self) -> int:
        if self.plant is None:
            raise LibraryError(
                "KeyTermLibrary needs a plant (for its key terms and sizes)"
            )
        return self.plant.n_states

    def _terms(self) -> tuple[str, ...]:
        return tuple(self.plant.library_terms if self.terms is None else self.terms)

    def _kts(self) -> tuple[Any, ...]:
        return tuple(self.plant.key_terms if self.key_terms is None else self.key_terms)

    def fit_xu(self, x: NDArray, u: NDArray) -> KeyTermLibrary:
        """Fit on states and inputs given separately (what :meth:`fit` does on ``[x, u]``)."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        u = np.atleast_2d(np.asarray(u, dtype=float))
        n_x = self._n_x()
        if x.shape[1] != n_x:
            raise LibraryError(
                f"{self.plant.name}: the library expects {n_x} states, got {x.shape[1]}"
            )
        n_u = u.shape[1]
        kts = self._kts()
        sizes = key_term_sizes(kts, x, u, self.plant)
        self.key_sizes_ = sizes
        self.n_states_, self.n_inputs_ = n_x, n_u
        self.combos_ = vocabulary_combos(self._terms(), n_x, n_u, int(sum(sizes)))
        self.monomials_ = Monomials(self.combos_, n_x + n_u + int(sum(sizes)))
        self.n_features_in_ = n_x + n_u
        self.n_output_features_ = len(self.combos_)
        return self

    def base(self, x: NDArray, u: NDArray) -> NDArray:
        """The augmented base ``[x, u, k(x, u)]`` (N, n_x + n_u + n_k)."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        u = np.atleast_2d(np.asarray(u, dtype=float))
        return np.hstack([x, u, key_term_values(self.plant, x, u, self._kts())])

    def evaluate(self, x: NDArray, u: NDArray) -> NDArray:
        """Θ ``(N, n_output_features_)`` from states and inputs (plain numpy, fast)."""
        check_is_fitted(self, "combos_")
        with np.errstate(all="ignore"):
            return self.monomials_(self.base(x, u))

    def base_names(self, input_features: Sequence[str] | None = None) -> list[str]:
        """Names of ``[x, u, k]``: the given state and input names, then the key terms."""
        check_is_fitted(self, "combos_")
        n_x, n_u = self.n_states_, self.n_inputs_
        if input_features is None:
            input_features = [*self.plant.state_names, *self.plant.input_names]
            if len(input_features) != n_x + n_u:
                input_features = [f"x{i}" for i in range(n_x)] + [
                    f"u{j}" for j in range(n_u)
                ]
        return [
            *input_features,
            *key_term_labels(self.plant, self.key_sizes_, self._kts()),
        ]

    # -------------------------------------------------------------- pysindy API

    @x_sequence_or_item
    def fit(self, x_full: list[AxesArray], y: Any = None) -> KeyTermLibrary:
        """Fit on pysindy's ``[x, u]`` input (states first)."""
        x = np.asarray(x_full[0])
        n_x = self._n_x()
        if x.shape[-1] < n_x:
            raise LibraryError(
                f"{self.plant.name}: the library expects at least {n_x} input columns "
                f"(states first), got {x.shape[-1]}"
            )
        x2 = x.reshape(-1, x.shape[-1])
        return self.fit_xu(x2[:, :n_x], x2[:, n_x:])

    @x_sequence_or_item
    def transform(self, x_full: list[AxesArray]) -> list[AxesArray]:
        """Θ of pysindy's ``[x, u]`` input."""
        check_is_fitted(self, "combos_")
        out = []
        for x in x_full:
            arr = np.asarray(x)
            if arr.shape[-1] != self.n_features_in_:
                raise ValueError("x shape does not match training shape")
            flat = arr.reshape(-1, arr.shape[-1])
            theta = self.evaluate(flat[:, : self.n_states_], flat[:, self.n_states_ :])
            theta = theta.reshape(*arr.shape[:-1], theta.shape[-1])
            axes = getattr(x, "axes", None) or {"ax_time": 0, "ax_coord": 1}
            out.append(AxesArray(theta, axes))
        return out

    def get_feature_names(
        self, input_features: Sequence[str] | None = None
    ) -> list[str]:
        """Readable column names, e.g. ``["1", "Ca", "T", "qc", ..., "Ca exp(-E/RT)"]``."""
        return self.monomials_.names(self.base_names(input_features))


def polynomial_library(degree: int) -> PolynomialLibrary:
    """The plain SINDYc library: all monomials of ``[x, u]`` up to ``degree``, with bias."""
    if not isinstance(degree, int | np.integer) or degree < 1:
        raise LibraryError(
            f"polynomial degree must be a positive integer, got {degree!r}"
        )
    return PolynomialLibrary(degree=int(degree), include_bias=True)
