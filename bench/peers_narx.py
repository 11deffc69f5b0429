"""N3ARX and ARX side by side with SysIdentPy 0.9.0 (FROLS polynomial NARX, NARXNN).

Two parts, one process, same data for every method:

1. **Accuracy and time per plant x excitation** (holdout protocol, seed 0; a step is tested
   on another step level, a PRBS on a fresh realisation). Our N3ARX with its defaults
   (validation grid) chooses the lags and hidden width; every peer then gets the same
   lags, and NARXNN the same one-hidden-layer ReLU network (width as chosen), Adam, the
   same learning rate and batch size, and as many epochs as our early-stopped training
   ran. Peers get the data standardised with our training statistics (their predictions
   are mapped back): neither SysIdentPy estimator scales by itself, and the three-tank
   input is of order 1e-5. SysIdentPy copies the first ``max_lag`` measured outputs into
   its predictions (anchors.md §3), so every method is scored on the same window: the
   test samples from ``max(our n_warmup_, peer max_lag)`` on.
2. **Scaling**: fit and simulate time of N3ARX, ARX and NARXNN (lags ``LAG``, width
   16, 10 epochs of batch 128, no validation or early stopping so that only the
   per-sample cost is timed) against the number of samples, 1e3 ... 1e5 (a bioreactor
   PRBS record simulated that long), with the log-log slope per method.

Run: ``.venv/bin/python bench/peers_narx.py`` (a few minutes on two cores).
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_section

import nlsysid
from nlsysid import protocols
from nlsysid.identify.arx import ARX
from nlsysid.identify.n3arx import N3ARX
from nlsysid.metrics import evaluate
from nlsysid.signals import PRBS, Step
from nlsysid.simulate import simulate_excitation

FIGURES = Path(__file__).resolve().parent / "figures"
#: lags of the scaling runs (1: with 10 epochs and no validation, lags 2 gave an unstable
#: N3ARX free run on the long records, which would time a run cut short)
LAG = 1


def holdout(name: str, excitation: str, seed: int = 0) -> protocols.Split:
    plant = nlsysid.plants.get(name)
    exc = PRBS() if excitation == "prbs" else Step()
    rng = np.random.default_rng(seed)
    train = simulate_excitation(plant, exc, rng=rng)
    test_exc = protocols.fresh_excitation(exc, plant, rng)
    fresh = simulate_excitation(plant, test_exc, rng=np.random.default_rng(seed + 1))
    return protocols.get("holdout").split(train, fresh, rng)


class Scaled:
    """Standardise u, y with the training statistics of our model; map predictions back."""

    def __init__(self, model: N3ARX) -> None:
        self.s = model.scaler_

    def fwd(self, split: protocols.Split) -> tuple[np.ndarray, ...]:
        s = self.s
        return (
            s.u(split.train.u),
            s.y(split.train.y),
            s.u(split.test.u),
            s.y(split.test.y),
        )

    def back(self, ys: np.ndarray) -> np.ndarray:
        return self.s.y_inverse(np.asarray(ys, dtype=float).reshape(-1, 1))


def score(split: protocols.Split, y_pred: np.ndarray, window: int) -> float:
    return evaluate(split.test.y, y_pred, split.test_mask, n_warmup=window)["rmse"]


def timed(fn, *a, **kw):
    t0 = time.perf_counter()
    out = fn(*a, **kw)
    return out, time.perf_counter() - t0


def frols(na: int, nb: int):
    from sysidentpy.basis_function import Polynomial
    from sysidentpy.model_structure_selection import FROLS
    from sysidentpy.parameter_estimation import LeastSquares

    n_cand = 1 + (na + nb) + (na + nb) * (na + nb + 1) // 2
    return FROLS(
        ylag=na,
        xlag=nb,
        elag=na,
        basis_function=Polynomial(degree=2),
        estimator=LeastSquares(),
        order_selection=True,
        info_criteria="aic",
        n_info_values=min(20, n_cand - 1),
        model_type="NARMAX",
    )


def narxnn(na: int, nb: int, width: int, epochs: int, lr: float, batch: int, seed: int):
    from sysidentpy.basis_function import Polynomial
    from sysidentpy.neural_network import NARXNN
    from torch import nn

    net = nn.Sequential(nn.Linear(na + nb, width), nn.ReLU(), nn.Linear(width, 1))
    return NARXNN(
        ylag=na,
        xlag=nb,
        basis_function=Polynomial(degree=1),
        epochs=int(epochs),
        batch_size=batch,
        learning_rate=lr,
        optimizer="Adam",
        net=net,
        shuffle_batches=True,
        random_state=seed,
    )


def peer_run(make, split, sc: Scaled, window: int) -> tuple[float, float, float, str]:
    """Fit seconds, predict seconds, RMSE on the common window, note."""
    u_tr, y_tr, u_te, y_te = sc.fwd(split)
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            model = make()
            _, t_fit = timed(model.fit, X=u_tr, y=y_tr)
            yh, t_sim = timed(model.predict, X=u_te, y=y_te)
        y_pred = sc.back(yh)
        if y_pred.shape != split.test.y.shape:
            return t_fit, t_sim, np.inf, f"prediction shape {y_pred.shape}"
        return t_fit, t_sim, score(split, y_pred, max(window, model.max_lag)), ""
    except Exception as err:  # a peer failing is a result
        return np.nan, np.nan, np.inf, f"{type(err).__name__}: {str(err)[:60]}"


def part_accuracy(seed: int) -> tuple[list[str], list[dict]]:
    rows, recs = [], []
    for name in nlsysid.plants.PAPER_PLANTS:
        for exc in ("step", "prbs"):
            split = holdout(name, exc, seed)
            ours = N3ARX(random_state=seed)
            _, f_grid = timed(ours.fit, split.train, split.train_mask)
            sim, s_ours = timed(ours.simulate, split.test)
            na, nb, width = ours.na_, ours.nb_, ours.width_
            window = ours.n_warmup_
            r_ours = score(split, sim.y, window)
            fixed = N3ARX(random_state=seed, na=na, nb=nb, width=width)
            _, f_fixed = timed(fixed.fit, split.train, split.train_mask)
            sim_f, s_fixed = timed(fixed.simulate, split.test)
            r_fixed = score(split, sim_f.y, window)
            arx = ARX(na=na, nb=nb)
            _, f_arx = timed(arx.fit, split.train, split.train_mask)
            sim_a, s_arx = timed(arx.simulate, split.test)
            r_arx = score(split, sim_a.y, window)
            sc = Scaled(ours)
            fr = peer_run(lambda na=na, nb=nb: frols(na, nb), split, sc, window)
            epochs = max(1, fixed.history_["epochs"])
            nn_ = peer_run(
                lambda na=na, nb=nb, w=width, e=epochs, f=fixed: narxnn(
                    na, nb, w, e, f.learning_rate, f.batch_size, seed
                ),
                split,
                sc,
                window,
            )
            rec = {
                "plant": name,
                "excitation": exc,
                "structure": (na, nb, width),
                "epochs": epochs,
                "ours_grid": (f_grid, s_ours, r_ours),
                "ours_fixed": (f_fixed, s_fixed, r_fixed),
                "arx": (f_arx, s_arx, r_arx),
                "frols": fr,
                "narxnn": nn_,
            }
            recs.append(rec)
            t_fixed = f_fixed + s_fixed
            t_nn = nn_[0] + nn_[1]
            speed = t_nn / t_fixed if np.isfinite(t_nn) else np.nan
            rows.append(
                f"| {name} | {exc} | ({na}, {nb}, {width}) | {r_ours:.4g} | "
                f"{r_fixed:.4g} | {r_arx:.4g} | {fr[2]:.4g} | {nn_[2]:.4g} | "
                f"{f_grid:.2f} + {s_ours:.3f} | {f_fixed:.2f} + {s_fixed:.3f} | "
                f"{fr[0]:.2f} + {fr[1]:.3f} | {nn_[0]:.2f} + {nn_[1]:.3f} | "
                f"{speed:.1f} | {r_fixed / nn_[2] if np.isfinite(nn_[2]) else 0:.3f} | "
                f"{'; '.join(x for x in (fr[3], nn_[3]) if x)} |"
            )
            print(rows[-1], flush=True)
    return rows, recs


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
    times: dict[str, dict[str, list[float]]] = {
        m: {"fit": [], "sim": []} for m in ("N3ARX", "ARX", "NARXNN")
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
        _, f_o = timed(ours.fit, train)
        sim_o, s_o = timed(ours.simulate, test)
        arx = ARX(na=LAG, nb=LAG)
        _, f_a = timed(arx.fit, train)
        sim_a, s_a = timed(arx.simulate, test)
        split = protocols.Split(
            train, np.ones(n, bool), test, np.ones(n, bool), "scaling"
        )
        lr, bs = ours.learning_rate, ours.batch_size
        f_n, s_n, r_n, note = peer_run(
            lambda lr=lr, bs=bs: narxnn(LAG, LAG, 16, 10, lr, bs, seed),
            split,
            Scaled(ours),
            LAG,
        )
        # a run that stopped early (diverged) would time less than a whole free run
        status = f"N3ARX {sim_o.meta['status']}, ARX {sim_a.meta['status']}, " + (
            "NARXNN ok" if np.isfinite(r_n) else "NARXNN non-finite"
        )
        note = "; ".join(x for x in (status, note) if x)
        for m, (f, s) in {
            "N3ARX": (f_o, s_o),
            "ARX": (f_a, s_a),
            "NARXNN": (f_n, s_n),
        }.items():
            times[m]["fit"].append(f)
            times[m]["sim"].append(s)
        rows.append(
            f"| {n} | {f_o:.3f} | {s_o:.3f} | {f_a:.4f} | {s_a:.4f} | {f_n:.3f} | "
            f"{s_n:.3f} | {note} |"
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
        for m, marker in zip(times, "osd", strict=True):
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--sizes", type=int, nargs="+", default=[1000, 3000, 10000, 30000, 100000]
    )
    args = ap.parse_args()
    logging.getLogger().setLevel(logging.WARNING)  # sysidentpy configures INFO logging
    import sysidentpy
    import torch

    # equal resources: NARXNN on one thread like our fit (on a shared two-core machine
    # torch's default two threads made NARXNN up to ten times slower from run to run)
    torch.set_num_threads(1)

    rows, recs = part_accuracy(args.seed)
    srows, times, slopes = part_scaling(args.sizes, args.seed)
    fig = plot_scaling(args.sizes, times, slopes)

    # plain statements: where peers beat us, and the speed goal
    notes = []
    for r in recs:
        cell = f"{r['plant']}/{r['excitation']}"
        r_o = r["ours_grid"][2]
        for peer in ("frols", "narxnn"):
            if r[peer][2] < r_o:
                notes.append(
                    f"- {cell}: {peer.upper()} beats our N3ARX in free-run RMSE "
                    f"({r[peer][2]:.4g} vs {r_o:.4g})."
                )
    speed_ok = [
        (r["narxnn"][0] + r["narxnn"][1]) / (r["ours_fixed"][0] + r["ours_fixed"][1])
        >= 5
        and r["ours_fixed"][2] <= r["narxnn"][2]
        for r in recs
    ]
    notes.append(
        f"- Goal 'N3ARX (fixed structure) >= 5x faster than NARXNN at equal or lower "
        f"RMSE' holds in {sum(speed_ok)} of {len(recs)} cells."
    )
    slope_txt = ", ".join(
        f"{m}: fit {s['fit']:.2f}, simulate {s['sim']:.2f}" for m, s in slopes.items()
    )
    body = "\n".join(
        [
            f"SysIdentPy {sysidentpy.__version__}, torch {torch.__version__}, every method "
            f"on {torch.get_num_threads()} thread. "
            "Holdout protocol, seed "
            f"{args.seed}. Structure (na, nb, width) chosen by our N3ARX grid and given to "
            "every other method. RMSE in the output unit on the common scoring window "
            "(SysIdentPy's copied first max_lag samples excluded, like our warm-up). "
            "Times in seconds as fit + simulate. 'N3ARX grid': our default fit (9 grid "
            "points + refit); 'N3ARX fixed': the chosen structure only, the fair "
            "comparison with NARXNN, which gets as many epochs as that run's training. "
            "Speed-up = NARXNN time / N3ARX-fixed time; RMSE ratio = N3ARX fixed / "
            "NARXNN. FROLS: polynomial degree 2, AIC order selection, least squares.",
            "",
            "| plant | exc. | (na, nb, w) | N3ARX grid RMSE | N3ARX fixed RMSE | "
            "ARX RMSE | FROLS RMSE | NARXNN RMSE | N3ARX grid s | N3ARX fixed s | "
            "FROLS s | NARXNN s | speed-up vs NARXNN | RMSE ratio vs NARXNN | notes |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
            *rows,
            "",
            "Where a peer does better, and the speed goal:",
            "",
            *notes,
            "",
            f"Scaling (bioreactor PRBS record, lags {LAG}, width 16, 10 epochs, no "
            f"validation): log-log slopes {slope_txt}. Figure: "
            f"`bench/figures/{fig.name}`.",
            "",
            "| samples | N3ARX fit s | N3ARX sim s | ARX fit s | ARX sim s | NARXNN fit s | "
            "NARXNN sim s | notes |",
            "|---|---|---|---|---|---|---|---|",
            *srows,
        ]
    )
    write_section(
        "peers_narx",
        "NARX peers: SysIdentPy FROLS and NARXNN vs N3ARX and ARX",
        body,
        "python bench/peers_narx.py",
    )


if __name__ == "__main__":
    main()
