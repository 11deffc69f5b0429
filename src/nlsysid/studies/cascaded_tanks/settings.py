"""Settings of the Cascaded Tanks study: which methods, seeds and fit budgets."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from nlsysid.identify.base import IdentificationError
from nlsysid.methods import get as get_method
from nlsysid.plants.cascaded_tanks import CascadedTanks

#: methods of the study, in table order
METHODS = ("nl2sq", "hybrid", "ksindyc", "ksindyc_output", "sindyc", "n3arx", "arx")
#: every row the study can have: the methods, the previous grey box (square-root
#: outlets) and ARX with the published orders
KNOWN = (*METHODS, "nl2sq_sqrt", "arx22")


def _check_names(key: str, names: tuple[str, ...], known: Any, what: str) -> None:
    """Raise ``ValueError`` naming ``key`` if ``names`` is empty or holds an unknown
    ``what``."""
    bad = [n for n in names if n not in known]
    if bad:
        raise ValueError(f"{key}: unknown {what}(s) {bad} (known: {list(known)})")
    if not names:
        raise ValueError(f"{key}: empty")


@dataclass(frozen=True)
class StudySettings:
    """Settings of :func:`run_study` (``quick()`` gives the small ones tests use).

    Parameters
    ----------
    methods : tuple of str
        Methods to run (subset of :data:`METHODS`, plus ``"arx22"``: ARX with the
        published orders na = nb = 2).
    seed : int
        Root seed; split with ``SeedSequence`` into the pre-fit starts and one stream per
        N3ARX seed.
    n3arx_seeds : int
        N3ARX fits with different seeds (the table shows their mean; all are kept).
    prefit_starts, prefit_nfev : int
        Multi-start pre-fit of the grey-box model (:func:`prefit_greybox`).
    nl2sq_nfev : int
        Residual evaluations of the NL2SQ polish (each is one LSODA sensitivity solve).
    greybox_params : tuple of str
        Grey-box parameters the pre-fit and NL2SQ estimate: the plant's
        ``greybox_params`` and the outlet-law exponents ``a1``, ``a3`` (chosen on a
        chronological validation tail of the estimation record; the exponents lowered
        its RMSE most of the structures tried, ``replication/deviations.yaml``).
    hybrid_nfev : int
        Residual evaluations per support fit of the hybrid grey box's correction
        (:func:`~nlsysid.studies.cascaded_tanks.hybrid.fit_hybrid`).
    n_sub : int
        Points per sample interval of the refined record kSINDYc/SINDYc regress on
        (>= 13 so every input interval holds a 6th-order stencil with end points dropped).
    ksindyc, sindyc, n3arx : dict
        Hyperparameters passed to the methods.
    ksindyc_output : dict
        Hyperparameters of kSINDYc from the output alone (over its own defaults,
        :func:`~nlsysid.studies.cascaded_tanks.output_only.fit_output_only`).
    """

    methods: tuple[str, ...] = KNOWN
    seed: int = 0
    n3arx_seeds: int = 3
    prefit_starts: int = 4
    prefit_nfev: int = 150
    nl2sq_nfev: int = 20
    hybrid_nfev: int = 40
    greybox_params: tuple[str, ...] = (*CascadedTanks.greybox_params, "a1", "a3")
    n_sub: int = 16
    ksindyc: dict[str, Any] = field(default_factory=dict)
    sindyc: dict[str, Any] = field(default_factory=dict)
    ksindyc_output: dict[str, Any] = field(default_factory=dict)
    # simulation-error fine-tuning: the benchmark scores free runs, and N3ARX keeps the
    # checkpoint with the best validation free run on the estimation record
    n3arx: dict[str, Any] = field(default_factory=lambda: {"finetune_steps": 300})

    def __post_init__(self) -> None:
        """Every setting checked before any work (names the field)."""
        info = CascadedTanks.param_info()
        _check_names("greybox_params", self.greybox_params, info, "parameter")
        _check_names("methods", self.methods, KNOWN, "method")
        seed = self.seed
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
        for key, low in (
            ("n3arx_seeds", 1),
            ("prefit_starts", 1),
            ("prefit_nfev", 1),
            ("nl2sq_nfev", 1),
            ("hybrid_nfev", 1),
            ("n_sub", 13),
        ):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise ValueError(f"{key}: expected an integer >= {low}, got {v!r}")
        # the methods' own hyperparameter checks (no data needed)
        for key in ("ksindyc", "sindyc", "n3arx", "ksindyc_output"):
            name = "ksindyc" if key == "ksindyc_output" else key
            try:
                get_method(name, **getattr(self, key)).check_params()
            except (TypeError, IdentificationError) as err:
                raise ValueError(f"{key}: {err}") from err

    @classmethod
    def quick(cls, **changes: Any) -> StudySettings:
        """Small settings (tests, notebooks): one pre-fit start, short NL2SQ polish, a
        short λ sweep, a small N3ARX."""
        base = cls(
            n3arx_seeds=1,
            prefit_starts=1,
            prefit_nfev=15,
            nl2sq_nfev=2,
            hybrid_nfev=3,
            ksindyc={"n_coarse": 4, "n_fine": 0},
            ksindyc_output={"n_coarse": 4, "n_fine": 0, "refine_nfev": 2},
            sindyc={"n_coarse": 4, "n_fine": 0},
            n3arx={"lag_grid": (2,), "width_grid": (8,), "epochs": 30, "patience": 5},
        )
        return dataclasses.replace(base, **changes)
