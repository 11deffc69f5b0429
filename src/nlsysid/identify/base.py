"""The identifier contract shared by kSINDYc, SINDYc, NL2SQ and N3ARX (design.md §5).

scikit-learn conventions: ``__init__`` stores hyperparameters unchanged; ``fit`` validates,
calls the private hook ``_fit`` and returns ``self``; learned state ends in ``_``;
``simulate`` runs the fitted model *freely* under a trajectory's input from its initial
condition and returns a ``Trajectory`` whose ``meta["status"]`` is ``"ok"`` or
``"diverged"`` (a diverged free run is a result: non-finite samples, never an exception).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar, Self

import numpy as np
from numpy.typing import NDArray
from sklearn.base import BaseEstimator
from sklearn.exceptions import NotFittedError

from nlsysid.data import Trajectory
from nlsysid.excitation_order import excitation_order, warn_if_unexciting
from nlsysid.identify.constraints import validate_params


class IdentificationError(ValueError):
    """Training data or settings cannot give a model (the message names the cause)."""


class Identifier(BaseEstimator, ABC):
    """Base class of every identification method.

    Attributes
    ----------
    n_warmup_ : int
        Leading samples of a trajectory the free run takes from the measurements
        (1 for state-space models: the initial state; the largest lag for NARX). Metrics
        exclude them.
    n_train_ : int
        Training samples used.
    excitation_order_ : ndarray of int (n_u,)
        Order of persistent excitation of each input of the training record, about its
        mean (:func:`nlsysid.excitation_order.excitation_order`; 0: constant).
    """

    #: registry name (``nlsysid.methods.get(name)``)
    name: ClassVar[str]
    #: the method regresses on measured states (kSINDYc/SINDYc): error if absent
    requires_states: ClassVar[bool] = False
    #: the method learns the output's dependence on the input from the data (black box),
    #: so ``fit`` warns (:class:`~nlsysid.excitation_order.ExcitationWarning`) when an
    #: input is constant in the training record; a grey-box model carries it in its
    #: equations
    learns_input_map: ClassVar[bool] = True
    #: per ``__init__`` argument, the constraints its value must satisfy (any of the
    #: list; :data:`~nlsysid.identify.constraints.NO_VALIDATION` for none), checked
    #: by :meth:`check_params` (scikit-learn's ``_parameter_constraints``)
    _parameter_constraints: ClassVar[dict[str, Any]] = {}

    # ------------------------------------------------------------------ public API

    def fit(self, trajectory: Trajectory, mask: NDArray | None = None) -> Self:
        """Fit on ``trajectory`` restricted to the training samples ``mask``.

        Parameters
        ----------
        trajectory : Trajectory
            Training record (inputs, outputs, and states for state-regression methods).
        mask : ndarray of bool (N,), optional
            Training samples (paper protocol: a random 70 %); default all samples.
        """
        self.check_params()
        trajectory, mask = self._validate(trajectory, mask)
        # the whole record's input: lagged regressors reach outside the mask
        orders = excitation_order(trajectory.u)
        if self.learns_input_map:
            warn_if_unexciting(orders, type(self).__name__)
        self._fit(trajectory, mask)
        self.excitation_order_ = orders
        self.n_train_ = int(mask.sum())
        return self

    def simulate(self, trajectory: Trajectory) -> Trajectory:
        """Free-run simulation under ``trajectory.u`` from its initial condition.

        Returns a ``Trajectory`` on the same grid with ``y`` (and ``x`` for state
        models) and ``meta["status"]`` in ``{"ok", "diverged"}``.
        """
        self._check_fitted()
        if not isinstance(trajectory, Trajectory):
            raise TypeError(
                f"simulate expects a Trajectory, got {type(trajectory).__name__}"
            )
        return self._simulate(trajectory)

    def check_params(self) -> None:
        """Raise :class:`IdentificationError`, naming the hyperparameter, if one is invalid.

        Needs no data, so the experiment engine calls it (with :meth:`check_plant`) before
        any simulation, and a bad value in a sweep fails before any job starts; ``fit``
        calls it first. Each value is checked against ``_parameter_constraints``, then
        the rules that tie several together (``_check_hyperparameters``).
        """
        validate_params(
            self.name,
            self.get_params(deep=False),
            self._parameter_constraints,
            error=IdentificationError,
        )
        self._check_hyperparameters()

    def check_plant(self, plant: Any) -> None:
        """Raise :class:`IdentificationError` if this method cannot run on ``plant``.

        Called by the experiment engine before any simulation, so a config that pairs a
        method with a plant it cannot identify fails first. Default: any plant.
        """

    @abstractmethod
    def summary(self) -> dict[str, Any]:
        """Equations, fitted parameters or network shape (JSON-serialisable)."""

    @abstractmethod
    def complexity(self) -> int:
        """Active terms, free parameters or weights."""

    # ------------------------------------------------------------------ hooks

    def _check_hyperparameters(self) -> None:
        """Data-independent checks that tie several hyperparameters together (default:
        none); single values are declared in ``_parameter_constraints``."""

    @abstractmethod
    def _fit(self, trajectory: Trajectory, mask: NDArray) -> None: ...

    @abstractmethod
    def _simulate(self, trajectory: Trajectory) -> Trajectory: ...

    # ------------------------------------------------------------------ helpers

    def _check_fitted(self) -> None:
        if not hasattr(self, "n_train_"):
            raise NotFittedError(f"{type(self).__name__} is not fitted; call fit first")

    def _validate(
        self, trajectory: Trajectory, mask: NDArray | None
    ) -> tuple[Trajectory, NDArray]:
        if not isinstance(trajectory, Trajectory):
            raise TypeError(
                f"fit expects a Trajectory, got {type(trajectory).__name__}"
            )
        n = trajectory.n_samples
        for key in ("u", "y", "x"):
            arr = getattr(trajectory, key)
            if arr is not None and not np.all(np.isfinite(arr)):
                raise IdentificationError(f"training data: {key} contains NaN or inf")
        if self.requires_states and trajectory.x is None:
            raise IdentificationError(
                f"{self.name} regresses on states: the training trajectory has none "
                "(give x, or use a method that needs only u and y)"
            )
        if mask is None:
            mask = np.ones(n, dtype=bool)
        raw = np.asarray(mask)
        if raw.dtype != bool and raw.size and not np.isin(raw, (0, 1)).all():
            raise IdentificationError(
                f"training mask must be boolean, one entry per sample (got values of "
                f"dtype {raw.dtype}; an index array? use a boolean array of length {n})"
            )
        mask = raw.astype(bool)
        if mask.ndim != 1:
            raise IdentificationError(
                f"training mask has shape {mask.shape}; it must be one-dimensional, "
                f"shape ({n},)"
            )
        if mask.shape != (n,):
            raise IdentificationError(
                f"training mask has {mask.shape[0]} entries but the trajectory has {n} "
                "samples (mismatched lengths)"
            )
        if mask.sum() < 2:
            raise IdentificationError("fewer than 2 training samples")
        return trajectory, mask

    def _check_enough(self, n_samples: int, n_params: int) -> None:
        """Raise if there are fewer training samples than parameters."""
        if n_samples < n_params:
            raise IdentificationError(
                f"{self.name}: {n_samples} training samples for {n_params} parameters "
                "(fewer training samples than parameters)"
            )


def diverged_like(trajectory: Trajectory, n_outputs: int, message: str) -> Trajectory:
    """A free run that failed: all-NaN outputs (infinite error), ``status="diverged"``."""
    y = np.full((trajectory.n_samples, n_outputs), np.nan)
    return Trajectory(
        t=trajectory.t,
        u=trajectory.u,
        y=y,
        allow_nonfinite=True,
        name="diverged",
        meta={"status": "diverged", "message": message},
    )
