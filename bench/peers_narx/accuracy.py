"""Study 1, accuracy and time at equal epochs: on each cell our N3ARX chooses the
structure (validation grid), then every method fits that structure on the same holdout
records; NARXNN trains for as many epochs as our early-stopped fit ran."""

from __future__ import annotations

import numpy as np
from sklearn.base import clone

from bench.harness import clock, fit_seed, md_table
from bench.peers_narx.cells import holdout, score
from bench.peers_narx.peers import (
    CAP_RATIO,
    CAP_S,
    DOC_EPOCHS,
    Scaled,
    frols,
    ladder,
    ladder_rungs,
    narxnn,
    narxnn_doc,
    peer_run,
)
from bench.peers_narx.quality import FT_STEPS, time_to_quality, ttq_row, ttq_row_lm
from nlsysid import protocols
from nlsysid.excitation_order import excitation_order
from nlsysid.identify.arx import ARX
from nlsysid.identify.n3arx import N3ARX
from nlsysid.identify.narx_data import validation_split

#: the columns of the equal-epochs table
COLUMNS = (
    "plant",
    "exc.",
    "(na, nb, w)",
    "E",
    "N3ARX grid RMSE",
    "N3ARX fixed RMSE",
    "ARX RMSE",
    "FROLS RMSE",
    "NARXNN RMSE",
    "N3ARX grid s",
    "N3ARX fixed s",
    "FROLS s",
    "NARXNN s",
    "speed-up vs NARXNN",
    "RMSE ratio vs NARXNN",
    "notes",
)


def val_motion(split: protocols.Split, model: N3ARX) -> float:
    """Range of the training output over the model's validation block / its range over
    the whole training record (near 0: the block sees a settled output)."""
    _, val = validation_split(split.train_mask, model.val_fraction, model.val_split)
    y = split.train.y[:, 0]
    every = np.ptp(y[split.train_mask])
    return float(np.ptp(y[val]) / every) if every > 0 else np.nan


def part_accuracy(
    seed: int, cells: list[tuple[str, str]]
) -> tuple[list[str], list[dict]]:
    """Every method on each cell at ``seed``: the equal-epochs table rows, and one record
    per cell that the other studies read (times, RMSEs, ladders, verdicts)."""
    rows, recs = [], []
    rs = fit_seed(seed)
    for name, exc in cells:
        split = holdout(name, exc, seed)
        ours = N3ARX(random_state=rs)
        _, f_grid, _ = clock(ours.fit, split.train, split.train_mask)
        sim, s_ours, _ = clock(ours.simulate, split.test)
        na, nb, width = ours.na_, ours.nb_, ours.width_
        window = ours.n_warmup_
        r_ours = score(split, sim.y, window)
        fixed = N3ARX(random_state=rs, na=na, nb=nb, width=width)
        _, f_fixed, _ = clock(fixed.fit, split.train, split.train_mask)
        sim_f, s_fixed, _ = clock(fixed.simulate, split.test)
        r_fixed = score(split, sim_f.y, window)
        # the same structure trained by Levenberg-Marquardt (solver="lm")
        lm = N3ARX(random_state=rs, na=na, nb=nb, width=width, solver="lm")
        _, f_lm, _ = clock(lm.fit, split.train, split.train_mask)
        sim_lm, s_lm, _ = clock(lm.simulate, split.test)
        r_lm = score(split, sim_lm.y, window)
        # ... then fine-tuned by LM on the free-run error (finetune_solver="lm")
        lmft = clone(lm).set_params(finetune_steps=FT_STEPS, finetune_solver="lm")
        _, f_lmft, _ = clock(lmft.fit, split.train, split.train_mask)
        sim_lmft, s_lmft, _ = clock(lmft.simulate, split.test)
        r_lmft = score(split, sim_lmft.y, window)
        arx = ARX(na=na, nb=nb)
        _, f_arx, _ = clock(arx.fit, split.train, split.train_mask)
        sim_a, s_arx, _ = clock(arx.simulate, split.test)
        r_arx = score(split, sim_a.y, window)
        sc = Scaled(ours)
        fr = peer_run(lambda na=na, nb=nb: frols(na, nb), split, sc, window)
        epochs = max(1, fixed.history_["epochs"])
        lr, bs = fixed.learning_rate, fixed.batch_size

        def ours_recipe(k, na=na, nb=nb, w=width, lr=lr, bs=bs):
            return narxnn(na, nb, w, k, lr, bs, rs)

        nn_ = peer_run(lambda e=epochs: ours_recipe(e), split, sc, window)
        t_fixed = f_fixed + s_fixed
        cap = min(CAP_RATIO * t_fixed, CAP_S)
        lad = ladder(ours_recipe, ladder_rungs(epochs), split, sc, window, cap)
        doc = ladder(
            lambda k, na=na, nb=nb: narxnn_doc(na, nb, k, rs),
            {k: str(k) for k in DOC_EPOCHS},
            split,
            sc,
            window,
            cap,
        )
        rec = {
            "plant": name,
            "excitation": exc,
            "split": split,  # the diagnostic of the step-inside cells fits on it again
            # order of persistent excitation of the training input (0: constant)
            "excitation_order": int(excitation_order(split.train.u).min()),
            "structure": (na, nb, width),
            "epochs": epochs,
            "ours_grid": (f_grid, s_ours, r_ours),
            "ours_fixed": (f_fixed, s_fixed, r_fixed),
            "ours_lm": (f_lm, s_lm, r_lm),
            "lm_steps": (lm.history_["epochs"], lm.history_["best_epoch"]),
            # one-step MSE of the linear start (standardised target; 1 = its variance)
            "start_loss": lm.history_["start_loss"],
            "val_motion": val_motion(split, lm),
            "val_fraction": float(lm.val_fraction),
            "fixed_best": fixed.history_["best_epoch"],
            "ours_lmft": (f_lmft, s_lmft, r_lmft),
            "lmft_steps": (
                lmft.history_["finetune"]["steps"],
                lmft.history_["finetune"].get("best_step", 0),
            ),
            "arx": (f_arx, s_arx, r_arx),
            "frols": fr,
            "narxnn": nn_,
            "ladder": lad,
            "doc": doc,
            "cap": cap,
        }
        rec["ttq"] = time_to_quality(rec)
        rec["ttq_lm"] = time_to_quality(rec, "ours_lm")
        rec["ttq_lmft"] = time_to_quality(rec, "ours_lmft")
        recs.append(rec)
        t_nn = nn_[0] + nn_[1]
        speed = t_nn / t_fixed if np.isfinite(t_nn) else np.nan
        rows.append(
            f"| {name} | {exc} | ({na}, {nb}, {width}) | {epochs} | {r_ours:.4g} | "
            f"{r_fixed:.4g} | {r_arx:.4g} | {fr[2]:.4g} | {nn_[2]:.4g} | "
            f"{f_grid:.2f} + {s_ours:.3f} | {f_fixed:.2f} + {s_fixed:.3f} | "
            f"{fr[0]:.2f} + {fr[1]:.3f} | {nn_[0]:.2f} + {nn_[1]:.3f} | "
            f"{speed:.1f} | {r_fixed / nn_[2] if np.isfinite(nn_[2]) else 0:.3f} | "
            f"{'; '.join(x for x in (fr[3], nn_[3]) if x)} |"
        )
        print(rows[-1], flush=True)
        print("   ", ttq_row(rec), flush=True)
        print("   ", ttq_row_lm(rec), flush=True)
        print("   ", ttq_row_lm(rec, "lmft"), flush=True)
    return rows, recs


def block(rows: list[str]) -> list[str]:
    """RESULTS.md lines of the study: what equal epochs means, and the table."""
    return [
        "**Equal epochs.** NARXNN (one hidden ReLU layer of our width, Adam, our "
        "learning rate and batch size) trained for E epochs. Speed-up = NARXNN time / "
        "N3ARX-fixed time; RMSE ratio = N3ARX fixed / NARXNN. FROLS: polynomial "
        "degree 2, AIC order selection, least squares.",
        "",
        *md_table(COLUMNS, rows),
        "",
    ]
