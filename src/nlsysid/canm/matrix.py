"""Δ0 of a MIMO plant: one value per input-output pair (paper Eqs. 2-8 applied pairwise).

The paper restricts CANM to SISO systems (§2: "The simulations for the computation of
nonlinearity CANM are restricted only to SISO systems"). Our extension:

* Pair ``(j, i)``, input j to output i: the excitation acts on input j alone, every other
  input held at its initial level (a step's ``u_init``, the plant's ``u_init`` for PRBS),
  and Eqs. 2-8 are applied to output i under the reading of :class:`CANMOptions`, exactly
  as for a SISO plant. One true and one linearised simulation per input give every
  output's pair.
* The operating points of experiment j are input vectors: ``"initial"`` the initial
  levels, ``"final"`` the same with input j at its step's final level (for PRBS at its
  ``u_nom``), ``"start"`` the plant's ``x0`` under the first input sample.
* A pair responds when the linearisation at P has a path from input j to output i: some
  Markov parameter ``D_ij`` or ``(C A^k B)_ij``, ``k < n_x``, is non-zero (relative to
  ``‖C‖ ‖B_j‖`` with ``A`` scaled to unit norm). Otherwise, or when output i is constant
  over the window (nothing excited), the pair has Δ0 = NaN and case and class
  ``"no response"``: Eq. 2 measures how a response departs from its linearisation and there
  is no response to measure (an output that starts away from rest would still move, but
  not because of input j). A pair whose Δ0 is otherwise undefined (``∫ y_true = 0`` without
  normalisation) is NaN with case and class ``"undefined"``.
* The aggregate Δ0 is the maximum over the responding pairs (the plant is as nonlinear as
  its most nonlinear channel; a mean would let decoupled linear channels dilute one
  strongly nonlinear one), classed by Eq. 8; its case is the pairs' common Table 1 case,
  or ``"mixed"``, and its ``t_f`` that of the maximising pair.
* PRBS: input j's sequence is drawn from the j-th child of the generator
  (``Generator.spawn``), so it does not depend on the other inputs' clocks.

``operating_inputs`` (Eq. 3) is scalar per operating point and is refused for a MIMO plant.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from nlsysid.canm.options import CASES, CANMError, CANMOptions, CANMResult
from nlsysid.canm.window import classify
from nlsysid.plants.base import Plant
from nlsysid.signals import PRBS, Excitation, Step

#: case and class of a pair whose output does not respond to its input
NO_RESPONSE = "no response"
#: case and class of a pair whose Δ0 is undefined for another reason
UNDEFINED = "undefined"
# a Markov parameter counts as zero below this fraction of ||C|| ||B_j||
_PATH_RTOL = 1e-12


def is_mimo(plant: Plant) -> bool:
    """True unless the plant has one input and one output (the paper's SISO CANM)."""
    return plant.n_inputs != 1 or plant.n_outputs != 1


# ---------------------------------------------------------------------------- the pair input


def _of_input(value: Any, j: int, n: int, what: str) -> float | None:
    """Input j's value of a field that is None, one number for every input, or one per
    input."""
    if value is None:
        return None
    if isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    seq = tuple(value)
    if len(seq) != n:
        raise ValueError(f"{what}: expected one value per input ({n}), got {value!r}")
    return float(seq[j])


def _prbs_range_of(plant: Plant, j: int) -> tuple[float, float]:
    """Input j's PRBS range: ``plant.prbs_range_of(j)`` where the plant has it, else the
    shared pair (or the j-th of a tuple of pairs)."""
    get = getattr(plant, "prbs_range_of", None)
    if callable(get):
        lo, hi = get(j)
        return float(lo), float(hi)
    r = plant.prbs_range
    if len(r) == 2 and all(isinstance(v, int | float) for v in r):
        return float(r[0]), float(r[1])
    lo, hi = r[j]
    return float(lo), float(hi)


def initial_levels(plant: Plant, excitation: Excitation) -> NDArray:
    """The level every input is held at while another is excited: the step's initial
    level, else the plant's ``u_init``."""
    n = plant.n_inputs
    out = np.asarray(plant.u_init, dtype=float).copy()
    if isinstance(excitation, Step):
        for k in range(n):
            v = _of_input(excitation.u_init, k, n, "step u_init")
            if v is not None:
                out[k] = v
    return out


def _step_column(exc: Step, plant: Plant, t: NDArray, j: int) -> tuple[NDArray, float]:
    n = plant.n_inputs
    lo = _of_input(exc.u_init, j, n, "step u_init")
    hi = _of_input(exc.u_final, j, n, "step u_final")
    lo = float(plant.u_init[j]) if lo is None else lo
    hi = float(plant.u_nom[j]) if hi is None else hi
    # the SISO step with input j's levels (its timing fields kept)
    one = dataclasses.replace(exc, u_init=lo, u_final=hi)
    return np.asarray(one.sample(t, plant=plant), dtype=float)[:, 0], hi


def _prbs_column(
    exc: PRBS, plant: Plant, t: NDArray, j: int, rng: np.random.Generator | None
) -> NDArray:
    n = plant.n_inputs
    lo_hi = _prbs_range_of(plant, j)
    lo = _of_input(exc.low, j, n, "prbs low")
    hi = _of_input(exc.high, j, n, "prbs high")
    period = _of_input(exc.clock_period, j, n, "prbs clock_period")
    if period is None:
        period = _of_input(plant.prbs_period, j, n, "plant prbs_period")
    start = "random" if exc.start == "nominal" else exc.start
    one = dataclasses.replace(
        exc,
        low=lo_hi[0] if lo is None else lo,
        high=lo_hi[1] if hi is None else hi,
        clock_period=period,
        start=start,
    )
    u = np.asarray(one.sample(t, plant=plant, rng=rng), dtype=float)[:, 0].copy()
    if exc.start == "nominal":  # the first clock interval at input j's own u_init
        first = np.floor((t - t[0]) / float(period) + 1e-9) == 0
        u[first] = float(plant.u_init[j])
    return u


def pair_input(
    plant: Plant,
    excitation: Excitation,
    t: NDArray,
    j: int,
    rng: np.random.Generator | None,
) -> tuple[NDArray, NDArray, NDArray]:
    """``(u, u_before, u_after)`` of the experiment exciting input j alone.

    ``u`` is ``(N, n_u)``: input j's column of the excitation, every other input at its
    :func:`initial_levels`; ``u_before`` and ``u_after`` are the input vectors before and
    after the step (for PRBS and other excitations: input j at the plant's ``u_init`` and
    ``u_nom``). An excitation other than Step and PRBS is sampled whole and must give
    ``(N, n_u)``.
    """
    held = initial_levels(plant, excitation)
    u = np.tile(held, (t.size, 1))
    before, after = held.copy(), held.copy()
    if isinstance(excitation, Step):
        u[:, j], after[j] = _step_column(excitation, plant, t, j)
        return u, before, after
    if isinstance(excitation, PRBS):
        u[:, j] = _prbs_column(excitation, plant, t, j, rng)
    else:
        full = np.asarray(excitation.sample(t, plant=plant, rng=rng), dtype=float)
        if full.shape != (t.size, plant.n_inputs):
            raise ValueError(
                f"{type(excitation).__name__} gives u of shape {full.shape} on "
                f"{plant.name}, expected {(t.size, plant.n_inputs)} (one column per input)"
            )
        u[:, j] = full[:, j]
    before[j] = float(plant.u_init[j])
    after[j] = float(plant.u_nom[j])
    return u, before, after


def input_streams(
    rng: np.random.Generator | None, n: int
) -> list[np.random.Generator | None]:
    """One independent generator per input (``rng.spawn``), or ``None`` for each."""
    return [None] * n if rng is None else list(rng.spawn(n))


def reaches(a: NDArray, b: NDArray, c: NDArray, d: NDArray, j: int) -> NDArray:
    """Per output, whether the linear model ``(A, B, C, D)`` has a path from input j:
    a non-zero Markov parameter ``D_ij`` or ``(C A^k B)_ij``, ``k < n_x``."""
    bj = np.asarray(b, dtype=float)[:, j]
    c = np.asarray(c, dtype=float)
    norm_a = float(np.linalg.norm(a, 2))
    a_unit = np.asarray(a, dtype=float) / norm_a if norm_a > 0 else np.asarray(a)
    tol = _PATH_RTOL * float(np.linalg.norm(c, 2)) * float(np.linalg.norm(bj))
    seen = np.abs(np.asarray(d, dtype=float)[:, j]) > 0
    v = bj.copy()
    for _ in range(a_unit.shape[0]):
        seen |= np.abs(c @ v) > tol
        v = a_unit @ v
    return seen


# ---------------------------------------------------------------------------- the result


@dataclass(frozen=True)
class CANMMatrix:
    """Δ0 of a MIMO plant, one value per input-output pair (see the module docstring).

    Attributes
    ----------
    delta0 : float
        The aggregate: the maximum of ``pairs`` over the responding pairs.
    level : {"mild", "medium", "high"}
        Eq. 8 class of the aggregate.
    case : {"stable", "marginal", "unstable", "mixed"}
        The responding pairs' common Table 1 case, else ``"mixed"``.
    t_f : float
        End of the integration window of the maximising pair.
    pairs : ndarray
        ``(n_y, n_u)``: Δ0 of input j to output i at ``[i, j]``; NaN where the pair does
        not respond or its Δ0 is undefined.
    levels, cases : tuple of tuple of str
        ``(n_y, n_u)``: each pair's Eq. 8 class and Table 1 case, or ``"no response"`` /
        ``"undefined"``.
    t_f_pairs : ndarray
        ``(n_y, n_u)``: each pair's window end (NaN without Δ0).
    input_names, output_names : tuple of str
        Names of the columns and rows.
    results : tuple of tuple of CANMResult or None
        ``(n_y, n_u)``: each pair's full result (responses, point, eigenvalues).
    options : CANMOptions
        The reading.
    worst : tuple of str
        ``(input, output)`` of the maximising pair.
    settled : bool
        False when some responding pair's step response had not settled in the horizon.
    notes : tuple of str
        Why each ``"undefined"`` pair is undefined.
    plant, excitation : str
        Names.
    """

    delta0: float
    level: str
    case: str
    t_f: float
    pairs: NDArray
    levels: tuple[tuple[str, ...], ...]
    cases: tuple[tuple[str, ...], ...]
    t_f_pairs: NDArray
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    results: tuple[tuple[CANMResult | None, ...], ...]
    options: CANMOptions
    worst: tuple[str, str]
    settled: bool = True
    notes: tuple[str, ...] = ()
    plant: str = ""
    excitation: str = ""

    @property
    def shape(self) -> tuple[int, int]:
        """``(n_outputs, n_inputs)``."""
        return self.pairs.shape[0], self.pairs.shape[1]

    @property
    def n_responding(self) -> int:
        """Number of pairs with a Δ0."""
        return int(np.sum(np.isfinite(self.pairs)))

    def pair(self, input_name: str, output_name: str) -> CANMResult | None:
        """The full result of one pair (None where it does not respond)."""
        i, j = self._index(input_name, output_name)
        return self.results[i][j]

    def _index(self, input_name: str, output_name: str) -> tuple[int, int]:
        if input_name not in self.input_names or output_name not in self.output_names:
            raise KeyError(
                f"no pair {input_name!r} -> {output_name!r}; inputs "
                f"{list(self.input_names)}, outputs {list(self.output_names)}"
            )
        return self.output_names.index(output_name), self.input_names.index(input_name)

    def to_frame(self) -> pd.DataFrame:
        """One row per pair: ``input, output, delta0, level, case, t_f``."""
        rows = [
            {
                "input": u,
                "output": y,
                "delta0": float(self.pairs[i, j]),
                "level": self.levels[i][j],
                "case": self.cases[i][j],
                "t_f": float(self.t_f_pairs[i, j]),
            }
            for j, u in enumerate(self.input_names)
            for i, y in enumerate(self.output_names)
        ]
        return pd.DataFrame(rows)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (NaN as None; ``pairs`` etc. as ``[output][input]`` lists)."""
        return {
            "plant": self.plant,
            "excitation": self.excitation,
            "reading": self.options.label,
            "delta0": _json(self.delta0),
            "level": self.level,
            "case": self.case,
            "t_f": _json(self.t_f),
            "worst": list(self.worst),
            "settled": self.settled,
            "aggregate": "max over responding pairs",
            "inputs": list(self.input_names),
            "outputs": list(self.output_names),
            "pairs": [[_json(v) for v in row] for row in self.pairs],
            "levels": [list(r) for r in self.levels],
            "cases": [list(r) for r in self.cases],
            "t_f_pairs": [[_json(v) for v in row] for row in self.t_f_pairs],
            "notes": list(self.notes),
        }

    def summary(self) -> str:
        """A few lines: the aggregate, then the matrix (rows outputs, columns inputs)."""
        head = (
            f"{self.plant} under {self.excitation}: Δ0 = {self.delta0:.4g} "
            f"({self.level}, {self.case}), the maximum over {self.n_responding} of "
            f"{self.pairs.size} pairs, at {self.worst[0]} -> {self.worst[1]}"
        )
        return head + "\n" + format_cells(self)


def _json(v: float) -> float | None:
    return None if not math.isfinite(v) else float(v)


def format_cells(m: CANMMatrix) -> str:
    """The matrix as fixed-width text: ``Δ0 class`` per pair, rows outputs."""
    cells = {
        u: [
            f"{m.pairs[i, j]:.4g} {m.levels[i][j]}"
            if math.isfinite(m.pairs[i, j])
            else m.levels[i][j]
            for i in range(len(m.output_names))
        ]
        for j, u in enumerate(m.input_names)
    }
    frame = pd.DataFrame(cells, index=pd.Index(m.output_names, name="output \\ input"))
    return frame.to_string()


def assemble(
    plant: Plant,
    excitation: Excitation,
    opt: CANMOptions,
    cells: Sequence[Sequence[CANMResult | tuple[str, str]]],
) -> CANMMatrix:
    """The matrix from its cells ``[i][j]``: a result, or ``(case, note)`` for a pair
    without Δ0. Raises :class:`CANMError` when no pair responds."""
    n_y, n_u = len(cells), len(cells[0])
    pairs = np.full((n_y, n_u), math.nan)
    t_fs = np.full((n_y, n_u), math.nan)
    levels = [[""] * n_u for _ in range(n_y)]
    cases = [[""] * n_u for _ in range(n_y)]
    results: list[list[CANMResult | None]] = [[None] * n_u for _ in range(n_y)]
    notes = []
    for i in range(n_y):
        for j in range(n_u):
            c = cells[i][j]
            if isinstance(c, CANMResult):
                pairs[i, j], t_fs[i, j] = c.delta0, c.t_f
                levels[i][j], cases[i][j], results[i][j] = c.level, c.case, c
            else:
                levels[i][j] = cases[i][j] = c[0]
                if c[1]:
                    notes.append(
                        f"{plant.input_names[j]} -> {plant.output_names[i]}: {c[1]}"
                    )
    ok = np.isfinite(pairs)
    if not ok.any():
        raise CANMError(
            f"{plant.name}: no input-output pair responds under "
            f"{getattr(excitation, 'name', type(excitation).__name__)}, so Δ0 is "
            "undefined for every pair"
        )
    i, j = np.unravel_index(int(np.nanargmax(pairs)), pairs.shape)
    found = {cases[a][b] for a, b in zip(*np.nonzero(ok), strict=True)}
    d = float(pairs[i, j])
    return CANMMatrix(
        delta0=d,
        level=classify(d),
        case=found.pop() if len(found) == 1 and found <= set(CASES) else "mixed",
        t_f=float(t_fs[i, j]),
        pairs=pairs,
        levels=tuple(tuple(r) for r in levels),
        cases=tuple(tuple(r) for r in cases),
        t_f_pairs=t_fs,
        input_names=tuple(plant.input_names),
        output_names=tuple(plant.output_names),
        results=tuple(tuple(r) for r in results),
        options=opt,
        worst=(plant.input_names[j], plant.output_names[i]),
        settled=all(r.settled for row in results for r in row if r is not None),
        notes=tuple(notes),
        plant=plant.name,
        excitation=getattr(excitation, "name", type(excitation).__name__),
    )
