"""Independent checks of the plant simulators against records made elsewhere.

DaISy 98-002 (J. Espinosa, KU Leuven; ``shared/data/daisy_cstr``) is a simulation of the
Morningred CSTR (Morningred, Paden, Seborg, Mellichamp 1990), the plant of the paper's
Eqs. 36-38, under a coolant flow ``qc`` that changes every 10 samples (Ts = 0.1 min,
7500 samples, ``x(0) = (0.1, 438.54)``). It was made with another simulator and the
classic parameters, among them ``E/R = 1.0e4 K`` where ours take 9980 K to reproduce the
paper's printed steady states (``replication/deviations.yaml``: ``cstr_E_over_R``).

:func:`check_simulator` integrates a plant from a record's first state under the
record's input (zero-order hold, :func:`nlsysid.simulate.simulate`) and scores every
state with the fit percentage ``100 (1 - |x - x_sim| / |x - mean(x)|)``; the DaISy
record's own note is that a faithful simulator reproduces it to about 98 %, not exactly,
so :data:`FIT_GOAL` is 97 %. :func:`daisy_cstr_checks` runs the check with the classic
``E/R`` and with the project's default.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from nlsysid.data import Trajectory
from nlsysid.metrics import fit_percent, rmse

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from nlsysid.plants.base import Plant

#: the original Morningred activation temperature [K], the one DaISy 98-002 used
CLASSIC_E_OVER_R = 1.0e4
#: a simulator of the same plant counts as reproducing the record above this fit [%]
FIT_GOAL = 97.0


@dataclass(frozen=True)
class SimulatorCheck:
    """One plant simulated under a record's input, scored per state.

    Attributes
    ----------
    label : str
        What was simulated (the plant and the parameters that differ).
    params : dict
        The plant's parameters that the check set.
    fit_percent, rmse : dict
        Per state name: fit [%] and RMSE (state unit) of the free run.
    status : str
        The simulation's status (``ok`` or ``diverged``).
    simulated : Trajectory
        The free run (``x`` the simulated states).
    """

    label: str
    params: dict[str, float]
    fit_percent: dict[str, float]
    rmse: dict[str, float]
    status: str
    simulated: Trajectory = field(repr=False)

    @property
    def reproduces(self) -> bool:
        """Every state's fit is above :data:`FIT_GOAL`."""
        return all(f > FIT_GOAL for f in self.fit_percent.values())

    def numbers(self) -> dict[str, Any]:
        """The check as plain numbers (JSON)."""
        return {
            "label": self.label,
            "params": self.params,
            "fit_percent": self.fit_percent,
            "rmse": self.rmse,
            "status": self.status,
            "reproduces": self.reproduces,
        }


def check_simulator(
    plant: Plant, record: Trajectory, *, label: str = "", params: dict | None = None
) -> SimulatorCheck:
    """Simulate ``plant`` from ``record.x[0]`` under ``record.u`` and score every state.

    Parameters
    ----------
    plant : Plant
        The simulator under test.
    record : Trajectory
        A record with states ``x`` (the plant's state order) and inputs ``u``.
    label : str
        A name for the result (default the plant's name).
    params : dict, optional
        The parameters the caller set on ``plant``, for the record.

    Returns
    -------
    SimulatorCheck
    """
    from nlsysid.simulate import simulate

    if record.x is None or record.x.shape[1] != plant.n_states:
        got = None if record.x is None else record.x.shape[1]
        raise ValueError(
            f"record.x must hold the {plant.n_states} states {plant.state_names}, "
            f"got {got} columns"
        )
    if record.u.shape[1] != plant.n_inputs:
        raise ValueError(
            f"record.u must hold the {plant.n_inputs} inputs {plant.input_names}, "
            f"got {record.u.shape[1]} columns"
        )
    # the record is the reference, whatever range the paper's runs keep to
    sim = simulate(plant, record.t, record.u, record.x[0], check_input=False)
    status = str(sim.meta.get("status", "ok"))
    fits, errors = {}, {}
    for j, name in enumerate(plant.state_names):
        fits[name] = float(fit_percent(record.x[:, j], sim.x[:, j]).item())
        errors[name] = float(rmse(record.x[:, j], sim.x[:, j]).item())
    return SimulatorCheck(
        label=label or plant.name,
        params=dict(params or {}),
        fit_percent=fits,
        rmse=errors,
        status=status,
        simulated=sim,
    )


def daisy_cstr_checks(record: Trajectory) -> list[SimulatorCheck]:
    """Our CSTR against DaISy 98-002: with the classic ``E/R`` (the record's) and with
    the project's default (the paper's steady states).

    Parameters
    ----------
    record : Trajectory
        :func:`nlsysid.io.read_daisy_cstr`'s record.
    """
    from nlsysid import plants

    ours = plants.get("cstr")
    classic = plants.get("cstr", E_over_R=CLASSIC_E_OVER_R)
    labels = (
        f"classic E/R = {classic.E_over_R:g} K (Morningred; the record's)",
        f"ours, E/R = {ours.E_over_R:g} K (the paper's steady states)",
    )
    return [
        check_simulator(p, record, label=label, params={"E_over_R": p.E_over_R})
        for p, label in zip((classic, ours), labels, strict=True)
    ]


def results_markdown(record: Trajectory, checks: list[SimulatorCheck]) -> str:
    """A Markdown table of the checks, one row per check."""
    names = list(checks[0].fit_percent) if checks else []
    head = ["simulator", *(f"fit {n} [%]" for n in names)]
    head += [f"RMSE {n}" for n in names] + ["status", f"fit > {FIT_GOAL:g} % on all"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for c in checks:
        cells = [c.label, *(f"{c.fit_percent[n]:.2f}" for n in names)]
        cells += [f"{c.rmse[n]:.4g}" for n in names]
        cells += [c.status, "yes" if c.reproduces else "no"]
        lines.append("| " + " | ".join(cells) + " |")
    u = record.u[:, 0]
    lines.append("")
    lines.append(
        f"{record.t.size} samples, Ts = {record.t[1] - record.t[0]:.4g} min, "
        f"qc in [{u.min():.4g}, {u.max():.4g}] l/min, from x(0) = "
        f"({record.x[0, 0]:.4g}, {record.x[0, 1]:.5g}); fit = 100 (1 - |x - x_sim| / "
        "|x - mean(x)|) per state over the whole record."
    )
    return "\n".join(lines) + "\n"


def plot_checks(
    record: Trajectory, checks: list[SimulatorCheck], *, window: float = 150.0
) -> Figure:
    """The record's states against each check's free run over the first ``window``
    time units, and the free-run error over the whole record."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5), constrained_layout=True)
    t = record.t
    first = t <= t[0] + window
    names = list(checks[0].fit_percent) if checks else ["x1", "x2"]
    for j, ax in enumerate(axes[:2]):
        ax.plot(t[first], record.x[first, j], "k", lw=1.6, label="DaISy 98-002")
        for c in checks:
            ax.plot(t[first], c.simulated.x[first, j], lw=1.0, label=c.label)
        ax.set_ylabel(names[j])
    axes[0].legend(fontsize=7, loc="best")
    axes[0].set_title("Our CSTR simulator against an independent simulation")
    for c in checks:
        axes[2].plot(t, record.x[:, 1] - c.simulated.x[:, 1], lw=0.7, label=c.label)
    axes[2].set_ylabel("T error [K]")
    axes[2].set_xlabel("t [min]")
    axes[2].axhline(0.0, color="k", lw=0.5)
    axes[1].set_xlabel("t [min]")
    for ax in axes:
        ax.grid(alpha=0.3)
    return fig
