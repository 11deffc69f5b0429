"""Study 4, scaling: fit and simulate time of N3ARX (Adam and LM), ARX, NARXNN and FROLS
against the number of samples, on one long bioreactor PRBS record, with the log-log
slope per method."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from sklearn.base import clone

import nlsysid
from bench.harness import FIGURES, clock, md_table
from bench.peers_narx.peers import Scaled, frols, narxnn, peer_run
from nlsysid import protocols
from nlsysid.identify.arx import ARX
from nlsysid.identify.n3arx import N3ARX
from nlsysid.signals import PRBS
from nlsysid.simulate import simulate_excitation

#: lags of the scaling runs (1: with 10 epochs and no validation, lags 2 gave an unstable
#: N3ARX free run on the long records, which would time a run cut short)
LAG = 1


#: each scaling timing is the fastest of this many runs (every method alike)
SCALING_REPEATS = 3


def part_scaling(sizes: list[int], seed: int) -> tuple[list[str], dict, dict]:
    plant = nlsysid.plants.get("bioreactor")
    n_max = max(sizes)
    rec_a = simulate_excitation(
        plant, PRBS(), rng=np.random.default_rng(seed), horizon=(n_max - 1) * plant.dt
    )
    rec_b = simulate_excitation(
        plant,
        PRBS(),
        rng=np.random.default_rng(seed + 1),
        horizon=(n_max - 1) * plant.dt,
    )
    methods = ("N3ARX", "N3ARX LM", "ARX", "NARXNN", "FROLS")
    times: dict[str, dict[str, list[float]]] = {
        m: {"fit": [], "sim": []} for m in methods
    }
    rows = []
    for n in sizes:
        train, test = rec_a[:n], rec_b[:n]
        ours = N3ARX(
            random_state=seed,
            na=LAG,
            nb=LAG,
            width=16,
            epochs=10,
            val_fraction=0.0,
            early_stopping="none",
            refit=False,
        )
        lm = clone(ours).set_params(solver="lm", max_iter=10)
        arx = ARX(na=LAG, nb=LAG)
        split = protocols.Split(
            train, np.ones(n, bool), test, np.ones(n, bool), "scaling"
        )
        lr, bs = ours.learning_rate, ours.batch_size
        runs: dict[str, list[tuple]] = {m: [] for m in methods}
        # every method SCALING_REPEATS times, each time kept as its fastest (timeit's
        # rule): one wall-clock reading on the shared cores moved by up to 1.7x
        for _ in range(SCALING_REPEATS):
            for m, model in (("N3ARX", ours), ("N3ARX LM", lm), ("ARX", arx)):
                _, f, _ = clock(model.fit, train)
                sim, s_, _ = clock(model.simulate, test)
                runs[m].append((f, s_, sim))
            sc = Scaled(ours)
            runs["NARXNN"].append(
                peer_run(
                    lambda lr=lr, bs=bs: narxnn(LAG, LAG, 16, 10, lr, bs, seed),
                    split,
                    sc,
                    LAG,
                )
            )
            runs["FROLS"].append(peer_run(lambda: frols(LAG, LAG), split, sc, LAG))
        best = {
            m: (min(r[0] for r in v), min(r[1] for r in v)) for m, v in runs.items()
        }
        (f_o, s_o), (f_l, s_l), (f_a, s_a) = (
            best["N3ARX"],
            best["N3ARX LM"],
            best["ARX"],
        )
        (f_n, s_n), (f_f, s_f) = best["NARXNN"], best["FROLS"]
        sim_o, sim_l, sim_a = (runs[m][-1][2] for m in ("N3ARX", "N3ARX LM", "ARX"))
        _, _, r_n, note_n = runs["NARXNN"][-1]
        _, _, r_f, note_f = runs["FROLS"][-1]
        # a run that stopped early (diverged) would time less than a whole free run
        status = (
            f"N3ARX {sim_o.meta['status']}, N3ARX LM {sim_l.meta['status']} "
            f"({lm.history_['epochs']} steps), ARX {sim_a.meta['status']}, "
            + ("NARXNN ok" if np.isfinite(r_n) else "NARXNN non-finite")
            + (", FROLS ok" if np.isfinite(r_f) else ", FROLS non-finite")
        )
        note = "; ".join(x for x in (status, note_n, note_f) if x)
        for m, (f, s) in zip(
            methods,
            ((f_o, s_o), (f_l, s_l), (f_a, s_a), (f_n, s_n), (f_f, s_f)),
            strict=True,
        ):
            times[m]["fit"].append(f)
            times[m]["sim"].append(s)
        rows.append(
            f"| {n} | {f_o:.3f} | {s_o:.3f} | {f_l:.3f} | {s_l:.3f} | {f_a:.4f} | "
            f"{s_a:.4f} | {f_n:.3f} | "
            f"{s_n:.3f} | {f_f:.3f} | {s_f:.3f} | {note} |"
        )
        print(rows[-1], flush=True)
    slopes = {
        m: {
            k: float(np.polyfit(np.log(sizes), np.log(np.maximum(v, 1e-6)), 1)[0])
            for k, v in d.items()
        }
        for m, d in times.items()
    }
    return rows, times, slopes


def plot_scaling(sizes: list[int], times: dict, slopes: dict) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), sharex=True)
    for ax, key, title in zip(
        axes, ("fit", "sim"), ("fit", "free-run simulation"), strict=True
    ):
        for m, marker in zip(times, "osdv^", strict=True):
            ax.loglog(
                sizes,
                times[m][key],
                marker=marker,
                label=f"{m} (slope {slopes[m][key]:.2f})",
            )
        ax.set_xlabel("samples")
        ax.set_ylabel("wall time [s]")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    FIGURES.mkdir(exist_ok=True)
    path = FIGURES / "narx_scaling.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


#: the columns of the scaling table
COLUMNS = (
    "samples",
    "N3ARX fit s",
    "N3ARX sim s",
    "N3ARX LM fit s",
    "N3ARX LM sim s",
    "ARX fit s",
    "ARX sim s",
    "NARXNN fit s",
    "NARXNN sim s",
    "FROLS fit s",
    "FROLS sim s",
    "notes",
)


def block(rows: list[str], slopes: dict, fig: Path) -> list[str]:
    """RESULTS.md lines of the study: the slopes and the table."""
    slope_txt = ", ".join(
        f"{m}: fit {s['fit']:.2f}, simulate {s['sim']:.2f}" for m, s in slopes.items()
    )
    return [
        f"Scaling (bioreactor PRBS record, lags {LAG}; N3ARX and NARXNN width 16, 10 "
        "epochs, no validation; N3ARX LM the same network, at most 10 LM steps; FROLS "
        "as above; every time the fastest of "
        f"{SCALING_REPEATS} runs, for every method alike): log-log slopes "
        f"{slope_txt}. Figure: `bench/figures/{fig.name}`.",
        "",
        *md_table(COLUMNS, rows),
    ]
