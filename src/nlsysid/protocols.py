"""How data is split for training and testing (design.md, "How data flows").

* ``paper`` — one trajectory; 70 % of the samples drawn at random (seeded) train, the
  other 30 % test (paper Eqs. 29-31). The model is fitted on the training samples only and
  scored on its free run at the test samples.
* ``holdout`` — train on one excitation realisation, test on a fresh one: another PRBS
  seed, or, for a step, another step size inside the PRBS range (the honest protocol).
* ``realistic`` — the holdout split of records measured with white noise at the
  protocol's own ``snr_db`` (30 dB by default): the honest protocol under the conditions
  of a real plant. The engine adds the noise (:func:`nlsysid.experiment.measurement_noise`);
  the test metrics still score the free run against the noise-free output.
* ``chronological`` — first 70 % of the record trains, the last 30 % tests (the free run
  still starts at the record's first sample, so the test part is a pure prediction).

A protocol never simulates; ``fresh`` (the second realisation) comes from the caller, who
draws it with :func:`fresh_excitation`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, ClassVar

import numpy as np
from numpy.typing import NDArray

from nlsysid.data import Trajectory
from nlsysid.signals import PRBS, Excitation, Step

if TYPE_CHECKING:
    from nlsysid.plants.base import Plant


@dataclass(frozen=True)
class Split:
    """Training and test data with the samples each side may use."""

    train: Trajectory
    train_mask: NDArray
    test: Trajectory
    test_mask: NDArray
    protocol: str


@dataclass(frozen=True, kw_only=True)
class Protocol:
    """Base: ``split(data, fresh, rng) -> Split``.

    Parameters
    ----------
    train_fraction : float
        Share of the training record's samples used for training (``paper``,
        ``chronological``), or of the training trajectory (``holdout``: the first
        fraction, for the data-size ablation).
    """

    name: ClassVar[str]
    needs_fresh: ClassVar[bool] = False
    train_fraction: float = 0.7

    def __post_init__(self) -> None:
        if not 0.0 < self.train_fraction <= 1.0:
            raise ValueError(
                f"protocol {self.name}: train_fraction must be in (0, 1], got "
                f"{self.train_fraction}"
            )

    def split(
        self, data: Trajectory, fresh: Trajectory | None, rng: np.random.Generator
    ) -> Split:
        raise NotImplementedError


@dataclass(frozen=True, kw_only=True)
class PaperSplit(Protocol):
    """Random 70/30 split of the samples of one trajectory (paper Eqs. 29-31)."""

    name: ClassVar[str] = "paper"

    def split(
        self, data: Trajectory, fresh: Trajectory | None, rng: np.random.Generator
    ) -> Split:
        n = data.n_samples
        n_train = (
            max(2, round(self.train_fraction * n)) if self.train_fraction < 1 else n
        )
        # the paper's 70/30: a random 70 % of the samples; the remaining 30 % test
        n_train_full = round(0.7 * n) if self.train_fraction < 0.7 else n_train
        perm = rng.permutation(n)
        train = np.zeros(n, dtype=bool)
        train[perm[:n_train]] = True
        test = np.zeros(n, dtype=bool)
        test[perm[max(n_train_full, n_train) :]] = True
        if self.train_fraction >= 1.0:
            test = np.ones(
                n, dtype=bool
            )  # nothing held out: score on the record itself
        return Split(data, train, data, test, self.name)


@dataclass(frozen=True, kw_only=True)
class Holdout(Protocol):
    """Train on one realisation, test on a fresh one (all of it)."""

    name: ClassVar[str] = "holdout"
    needs_fresh: ClassVar[bool] = True
    train_fraction: float = 1.0

    def split(
        self, data: Trajectory, fresh: Trajectory | None, rng: np.random.Generator
    ) -> Split:
        if fresh is None:
            raise ValueError(f"protocol {self.name} needs a fresh test trajectory")
        n = data.n_samples
        train = np.zeros(n, dtype=bool)
        train[: max(2, round(self.train_fraction * n))] = True
        return Split(
            data, train, fresh, np.ones(fresh.n_samples, dtype=bool), self.name
        )


@dataclass(frozen=True, kw_only=True)
class Realistic(Holdout):
    """The holdout split of noisy records: train on one measured realisation, test on a
    fresh one, both measured at ``snr_db``.

    The protocol only carries the SNR: the split is the holdout's, and the engine adds
    the noise to both records (stream ``noise``), as the noise group does. A realistic
    job at 30 dB therefore sees the very data of a holdout job with ``noise=snr30``.

    Parameters
    ----------
    snr_db : float
        Signal-to-noise ratio (dB) of the measured records
        (:func:`nlsysid.noise.add_measurement_noise`).
    """

    name: ClassVar[str] = "realistic"
    snr_db: float = 30.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if isinstance(self.snr_db, bool) or not np.isfinite(self.snr_db):
            raise ValueError(
                f"protocol {self.name}: snr_db must be a finite number, got "
                f"{self.snr_db!r}"
            )


@dataclass(frozen=True, kw_only=True)
class Chronological(Protocol):
    """First ``train_fraction`` of the record trains; the last 30 % tests."""

    name: ClassVar[str] = "chronological"

    def split(
        self, data: Trajectory, fresh: Trajectory | None, rng: np.random.Generator
    ) -> Split:
        n = data.n_samples
        k = max(2, round(self.train_fraction * n))
        train = np.zeros(n, dtype=bool)
        train[:k] = True
        test = np.zeros(n, dtype=bool)
        test[max(k, round(0.7 * n)) :] = True
        if not test.any():
            test[-max(1, n - round(0.7 * n)) :] = True
        return Split(data, train, data, test, self.name)


PROTOCOLS: dict[str, type[Protocol]] = {
    "paper": PaperSplit,
    "holdout": Holdout,
    "realistic": Realistic,
    "chronological": Chronological,
}


def get(name: str, **kwargs: float) -> Protocol:
    """A protocol by name."""
    if name not in PROTOCOLS:
        raise KeyError(f"unknown protocol {name!r}; known: {', '.join(PROTOCOLS)}")
    return PROTOCOLS[name](**kwargs)


def fresh_excitation(
    excitation: Excitation, plant: Plant, rng: np.random.Generator
) -> Excitation:
    """The test excitation of the holdout protocol.

    A PRBS is reused as it is (the caller draws it with a fresh generator, i.e. another
    seed). A step gets, for each input that steps (in input order), another final level
    drawn uniformly inside that input's PRBS range (``prbs_range_of(j)``), at least a
    quarter of the range away from the training step's level; a held input stays held.
    """
    if isinstance(excitation, PRBS):
        return excitation
    if isinstance(excitation, Step):
        stepped = excitation.stepped(plant)
        finals = []
        for j in range(plant.n_inputs):
            _, trained = excitation.levels_of(plant, j)
            if j not in stepped:
                finals.append(trained)
                continue
            lo, hi = plant.prbs_range_of(j)
            for _ in range(100):
                level = float(rng.uniform(lo, hi))
                if abs(level - trained) >= 0.25 * (hi - lo):
                    break
            finals.append(level)
        # the same step time (t_step or t_step_fraction) and initial level
        return replace(
            excitation, u_final=finals[0] if len(finals) == 1 else tuple(finals)
        )
    raise TypeError(f"no fresh realisation rule for {type(excitation).__name__}")
