"""Study 2, time to quality: NARXNN trained for more epochs (our recipe on a ladder of
budgets, SysIdentPy's documented recipe at its epochs) until it matches our N3ARX's
free-run RMSE, read against our Adam, LM and LM + fine-tuning fits; the LM reading
spread over seeds where it is thin; the verdicts on the speed goal."""

from __future__ import annotations

import numpy as np

from bench.harness import clock, fit_seed, md_table
from bench.peers_narx.cells import cells_of, holdout, score
from bench.peers_narx.peers import (
    CAP_RATIO,
    CAP_S,
    DOC_EPOCHS,
    Scaled,
    fmt_rung,
    ladder,
    ladder_rungs,
    narxnn,
    narxnn_doc,
)
from nlsysid.identify.arx import ARX
from nlsysid.identify.n3arx import N3ARX

#: the speed goal of issue #6: N3ARX at least this many times faster at equal or lower RMSE
GOAL = 5.0
#: the verdict column of every time-to-quality table
GOAL_COLUMN = f"goal (>= {GOAL:g}x at <= RMSE)"
#: LM steps of the output-error fine-tuning in the "LM + ft" reading
FT_STEPS = 50


#: seeds of the spread check (cells where the LM goal fails or holds thinly at seed 0)
SPREAD_SEEDS = 5
#: a seed-0 LM speed-up below THIN x GOAL is spread over seeds (timed readings move)
THIN = 2.0


def time_to_quality(rec: dict, ours: str = "ours_fixed") -> dict:
    """Cheapest rung (either recipe) at or below our fixed-structure RMSE, or the bound.

    ``ours``: which of our fits is the reference (``"ours_fixed"``: Adam, ``"ours_lm"``:
    Levenberg-Marquardt; both of the same structure, the ladder is the same).
    """
    r_ours = rec[ours][2]
    t_ours = rec[ours][0] + rec[ours][1]
    cand = [
        (g["fit"] + g["sim"], name, g)
        for name in ("ladder", "doc")
        for g in rec[name]["rungs"]
        if g["rmse"] <= r_ours
    ]
    every = [
        (g["rmse"], name, g) for name in ("ladder", "doc") for g in rec[name]["rungs"]
    ]
    best = min(every, key=lambda c: c[0]) if every else None
    if cand:
        t, name, g = min(cand, key=lambda c: c[0])
        return {
            "reached": True,
            "t": t,
            "recipe": name,
            "rung": g,
            "speed": t / t_ours,
            "best": best,
        }
    # no rung reached ours: a cut ladder bounds the cost of any later rung from below by
    # its training seconds at the cut; a recipe that ran all its rungs is exhausted
    bounds = [rec[n]["cut"][1] for n in ("ladder", "doc") if rec[n]["cut"] is not None]
    if not bounds:  # both recipes ran every rung (or failed): the dearest rung tried
        bounds = [max((g["fit"] + g["sim"] for _, _, g in every), default=np.nan)]
    x = min(bounds)
    return {"reached": False, "t": x, "speed": x / t_ours, "best": best}


def part_spread(
    recs: list[dict], seed0: int, n_seeds: int, every: bool = False
) -> tuple[list[str], list[str]]:
    """The LM time-to-quality reading over seeds, for the cells where at seed0 it fails
    or holds by a thin margin (speed-up below ``THIN`` x the goal: timed readings move
    by up to 2x between runs), or (``every``) for every cell, so that which cells are
    spread does not hang on one timed verdict.

    Every seed draws its own records (training excitation and test excitation; for a step
    another test level) and seeds every fit; structure, ladder rungs and time cap are the
    main seed's. Returns the table rows and one summary line per cell: in how many seeds
    the goal holds, and in how many NARXNN is more accurate than our LM model at its best
    rung (either recipe; chosen on the test record) and at rung E (equal epochs), which
    tells whether a peer's win at seed0 is one draw or the rule.
    """
    rows, lines = [], []
    for rec in recs:
        if not every and rec["ttq_lm"]["speed"] >= THIN * GOAL:
            continue
        name, exc = rec["plant"], rec["excitation"]
        na, nb, width = rec["structure"]
        defaults = N3ARX()
        lr, bs = defaults.learning_rate, defaults.batch_size
        held, beaten, beaten_e = [], [], []
        for seed in range(seed0, seed0 + n_seeds):
            if seed == seed0:
                sub = rec
            else:
                split, rs = holdout(name, exc, seed), fit_seed(seed)
                lm = N3ARX(random_state=rs, na=na, nb=nb, width=width, solver="lm")
                _, f_lm, _ = clock(lm.fit, split.train, split.train_mask)
                sim_lm, s_lm, _ = clock(lm.simulate, split.test)
                window = lm.n_warmup_
                arx = ARX(na=na, nb=nb).fit(split.train, split.train_mask)
                r_arx = score(split, arx.simulate(split.test).y, window)
                sc = Scaled(lm)

                def recipe(k, na=na, nb=nb, w=width, lr=lr, bs=bs, rs=rs):
                    return narxnn(na, nb, w, k, lr, bs, rs)

                sub = {
                    "ours_lm": (f_lm, s_lm, score(split, sim_lm.y, window)),
                    "arx": (0.0, 0.0, r_arx),
                    "ladder": ladder(
                        recipe,
                        ladder_rungs(rec["epochs"]),
                        split,
                        sc,
                        window,
                        rec["cap"],
                    ),
                    "doc": ladder(
                        lambda k, na=na, nb=nb, rs=rs: narxnn_doc(na, nb, k, rs),
                        {k: str(k) for k in DOC_EPOCHS},
                        split,
                        sc,
                        window,
                        rec["cap"],
                    ),
                }
                sub["ttq_lm"] = time_to_quality(sub, "ours_lm")
            f, s_, r = sub["ours_lm"]
            best, hit, t_hit, speed = _ttq_cells(sub["ttq_lm"])
            v = verdict(sub, "ttq_lm")
            held.append(v.startswith("holds"))
            q_best = sub["ttq_lm"]["best"]
            beaten.append(q_best is not None and q_best[0] < r)
            at_e = [g["rmse"] for g in sub["ladder"]["rungs"] if g["label"] == "E"]
            beaten_e.append(bool(at_e) and at_e[0] < r)
            rows.append(
                f"| {name} | {exc} | {seed} | {r:.4g} | {f + s_:.2f} | "
                f"{sub['arx'][2]:.4g} | {best} | {hit} | {t_hit} | {speed} | {v} |"
            )
            print("   ", rows[-1], flush=True)
        lines.append(
            f"- {name}/{exc} over seeds {seed0}-{seed0 + n_seeds - 1}: the LM goal holds "
            f"in {sum(held)} of {n_seeds} seeds. NARXNN is more accurate than our LM "
            f"model at its best rung in {sum(beaten)} of {n_seeds} (the best of every "
            "rung of both recipes, picked on the test record: an oracle choice), and "
            f"at equal epochs (our recipe, rung E) in {sum(beaten_e)} of {n_seeds}."
        )
    return rows, lines


def spread_block(
    rows: list[str], lines: list[str], seed0: int, every: bool = False
) -> list[str]:
    """RESULTS.md lines of a :func:`part_spread` table (none if no cell was spread)."""
    if not rows:
        return []
    which = (
        "every cell"
        if every
        else f"where the LM reading at seed {seed0} fails or holds by less than "
        f"{THIN:g}x the goal (speed-up below {THIN * GOAL:g}x)"
    )
    return [
        f"**Over seeds, {which}.** The same "
        f"comparison for seeds {seed0} to {seed0 + SPREAD_SEEDS - 1}: each seed draws "
        "its own training and test records (for a step, another test level) and seeds "
        f"every fit; structure, rungs and cap are seed {seed0}'s. ARX: the same lags, "
        "for scale.",
        "",
        *md_table(
            (
                "plant",
                "exc.",
                "seed",
                "N3ARX LM RMSE",
                "N3ARX LM s",
                "ARX RMSE",
                "best NARXNN RMSE (rung)",
                "cheapest NARXNN rung <= LM",
                "its s",
                "time-to-quality speed-up",
                GOAL_COLUMN,
            ),
            rows,
        ),
        "",
        *lines,
        "",
    ]


def verdict(rec: dict, key: str = "ttq") -> str:
    q = rec[key]
    if q["reached"]:
        return "holds" if q["speed"] >= GOAL else "fails"
    if q["speed"] >= GOAL:
        return "holds (not reached: lower bound)"
    return "undetermined (ladder cut below 5x)"


def tally(recs: list[dict], key: str = "ttq") -> dict[str, list[dict]]:
    """The cells by verdict of reading ``key``: ``held`` (including the lower bounds),
    ``bound`` (held as a lower bound), ``failed`` and ``open`` (undetermined)."""
    v = [(r, verdict(r, key)) for r in recs]
    return {
        "held": [r for r, x in v if x.startswith("holds")],
        "bound": [r for r, x in v if x == "holds (not reached: lower bound)"],
        "failed": [r for r, x in v if x == "fails"],
        "open": [r for r, x in v if x.startswith("undetermined")],
    }


def _ttq_cells(q: dict) -> tuple[str, str, str, str]:
    """Best rung, cheapest rung <= ours, its seconds, speed-up (time-to-quality row)."""
    rmse_b, recipe_b, g_b = q["best"] if q["best"] else (np.inf, "-", {"label": "-"})
    best = f"{rmse_b:.4g} ({recipe_b} {g_b['label']})"
    if q["reached"]:
        g = q["rung"]
        hit = f"{q['recipe']} {g['label']} ({g['epochs']} ep.)"
        return best, hit, f"{q['t']:.2f}", f"{q['speed']:.1f}"
    return (
        best,
        "not reached",
        f"not reached within {q['t']:.1f} s",
        f">= {q['speed']:.1f} (lower bound)",
    )


def ttq_row(rec: dict) -> str:
    f, s, r = rec["ours_fixed"]
    best, hit, t_hit, speed = _ttq_cells(rec["ttq"])
    return (
        f"| {rec['plant']} | {rec['excitation']} | {rec['epochs']} | {r:.4g} | "
        f"{f + s:.2f} | {best} | {hit} | {t_hit} | {speed} | {verdict(rec)} |"
    )


def ttq_row_lm(rec: dict, key: str = "lm") -> str:
    """Time-to-quality row of ``rec["ours_" + key]`` (``"lm"``, or ``"lmft"``: LM then
    the LM fine-tuning on the free-run error)."""
    f, s, r = rec[f"ours_{key}"]
    _, hit, t_hit, speed = _ttq_cells(rec[f"ttq_{key}"])
    steps, best_step = rec[f"{key}_steps"]
    return (
        f"| {rec['plant']} | {rec['excitation']} | {rec['excitation_order']} | "
        f"{steps} ({best_step}) | {r:.4g} | "
        f"{f + s:.2f} | {rec['ours_fixed'][2]:.4g} | "
        f"{(rec['ours_fixed'][0] + rec['ours_fixed'][1]) / (f + s):.1f} | {hit} | "
        f"{t_hit} | {speed} | {verdict(rec, f'ttq_{key}')} |"
    )


def ladder_table(recs: list[dict]) -> list[str]:
    labels: list[str] = []
    for rec in recs:
        for g in rec["ladder"]["rungs"]:
            if g["label"] not in labels:
                labels.append(g["label"])
    head = (
        "| plant | exc. | N3ARX fixed RMSE (s) | "
        + " | ".join(f"NARXNN {x}" for x in labels)
        + " | ladder cut | "
        + " | ".join(f"doc {k} ep." for k in DOC_EPOCHS)
        + " | doc cut |"
    )
    rows = [head, "|" + "---|" * (head.count("|") - 1)]
    for rec in recs:
        r = rec["ours_fixed"][2]
        lad = {g["label"]: fmt_rung(g, r) for g in rec["ladder"]["rungs"]}
        doc = {g["label"]: fmt_rung(g, r) for g in rec["doc"]["rungs"]}
        cuts = []
        for name in ("ladder", "doc"):
            c, err = rec[name]["cut"], rec[name]["error"]
            cuts.append(
                err
                or (f"epoch {c[0]}, {c[1]:.1f} s" if c is not None else "all rungs ran")
            )
        t = rec["ours_fixed"][0] + rec["ours_fixed"][1]
        rows.append(
            f"| {rec['plant']} | {rec['excitation']} | {r:.4g} ({t:.2f}) | "
            + " | ".join(lad.get(x, "") for x in labels)
            + f" | {cuts[0]} | "
            + " | ".join(doc.get(str(k), "") for k in DOC_EPOCHS)
            + f" | {cuts[1]} |"
        )
    return rows


def beats_notes(recs: list[dict]) -> list[str]:
    """Plain statements of where a peer's free-run RMSE beats ours, cell by cell."""
    notes = []
    for r in recs:
        cell = f"{r['plant']}/{r['excitation']}"
        r_o, r_f = r["ours_grid"][2], r["ours_fixed"][2]
        for peer in ("frols", "narxnn"):
            if r[peer][2] < r_o:
                notes.append(
                    f"- {cell}: {peer.upper()} (equal epochs) beats our N3ARX (grid) in "
                    f"free-run RMSE ({r[peer][2]:.4g} vs {r_o:.4g})."
                )
        better = [
            (g["rmse"], name, g)
            for name in ("ladder", "doc")
            for g in r[name]["rungs"]
            if g["rmse"] < r_f
        ]
        if better:
            rm, name, g = min(better, key=lambda c: c[0])
            notes.append(
                f"- {cell}: NARXNN beats our N3ARX (fixed) in free-run RMSE at "
                f"{len(better)} rung(s); best {rm:.4g} vs {r_f:.4g} ({name} recipe, "
                f"{g['epochs']} epochs, {g['fit'] + g['sim']:.2f} s)."
            )
    return notes


def notes_for(recs: list[dict]) -> list[str]:
    """Plain statements: where peers beat us, the rung-E check, and the speed goal."""
    notes = beats_notes(recs)
    # the ladder's rung E must be part 1's separate fit (same weights bit for bit)
    same = [
        g["rmse"] == r["narxnn"][2]
        for r in recs
        for g in r["ladder"]["rungs"]
        if g["epochs"] == r["epochs"]
    ]
    notes.append(
        f"- Check: the ladder's rung E gives the RMSE of part 1's separate "
        f"`fit(epochs=E)` exactly in {sum(same)} of {len(same)} cells."
    )
    eq = [
        (r["narxnn"][0] + r["narxnn"][1]) / (r["ours_fixed"][0] + r["ours_fixed"][1])
        >= GOAL
        and r["ours_fixed"][2] <= r["narxnn"][2]
        for r in recs
    ]
    notes.append(
        f"- Equal-epochs reading: 'N3ARX (fixed structure) >= {GOAL:g}x faster than "
        f"NARXNN at equal or lower RMSE' holds in {sum(eq)} of {len(recs)} cells."
    )
    t = tally(recs)
    notes.append(
        f"- Time-to-quality reading: the goal holds in {len(t['held'])} of {len(recs)} "
        f"cells ({len(t['bound'])} of them because no NARXNN rung reached our RMSE "
        f"within the cap, a lower bound); it fails in {len(t['failed'])}."
    )
    t = tally(recs, "ttq_lm")
    failed = t["failed"]
    notes.append(
        f"- Time-to-quality reading with `solver='lm'`: the goal holds in "
        f"{len(t['held'])} of {len(recs)} cells ({len(t['bound'])} of them as a lower "
        f"bound); it fails in "
        f"{len(failed)}" + (" (" + cells_of(failed) + ")." if failed else ".")
    )
    t = tally(recs, "ttq_lmft")
    failed = t["failed"]
    better = [r for r in recs if r["ours_lmft"][2] < r["ours_lm"][2]]
    notes.append(
        f"- Time-to-quality reading with LM and the LM fine-tuning on the free-run error "
        f"(`finetune_solver='lm'`, at most {FT_STEPS} steps): the goal holds in "
        f"{len(t['held'])} of {len(recs)} cells; it fails in {len(failed)}"
        + (" (" + cells_of(failed) + ")" if failed else "")
        + f". The fine-tuning lowers the LM model's test RMSE in {len(better)} of "
        f"{len(recs)} cells"
        + (
            " ("
            + ", ".join(
                f"{r['plant']}/{r['excitation']} {r['ours_lm'][2]:.4g} -> "
                f"{r['ours_lmft'][2]:.4g}"
                for r in better
            )
            + ")"
            if better
            else ""
        )
        + "."
    )
    flat = [r for r in recs if r["excitation_order"] == 0]
    if flat:
        notes.append(
            "- Training input constant (excitation order 0) in "
            + cells_of(flat)
            + ": the step starts at the first sample, so no black-box model (ours, "
            "ARX, FROLS, NARXNN) can learn from the record how the output depends on the "
            "input, and its free run at the test's other step level is an extrapolation "
            "the training data do not support; the RMSEs there rank those "
            "extrapolations (`nlsysid.excitation_order`; `fit` warns)."
        )
        rest = [r for r in recs if r["excitation_order"] > 0]
        notes.append(
            f"- Time-to-quality reading with `solver='lm'` on the {len(rest)} cells whose "
            f"training input is exciting: the goal holds in "
            f"{len(tally(rest, 'ttq_lm')['held'])} of {len(rest)}; "
            f"on the {len(flat)} constant-input cells in "
            f"{len(tally(flat, 'ttq_lm')['held'])} of {len(flat)}."
        )
    for r in recs:
        cell = f"{r['plant']}/{r['excitation']}"
        r_lm, r_adam = r["ours_lm"][2], r["ours_fixed"][2]
        if r_lm > r_adam:
            notes.append(
                f"- {cell}: our Adam training beats our LM training in free-run RMSE "
                f"({r_adam:.6g} vs {r_lm:.6g})."
            )
    return notes


#: the columns of the Adam time-to-quality table
ADAM_COLUMNS = (
    "plant",
    "exc.",
    "E",
    "N3ARX fixed RMSE",
    "N3ARX fixed s",
    "best NARXNN RMSE (rung)",
    "cheapest NARXNN rung <= ours",
    "its s",
    "time-to-quality speed-up",
    GOAL_COLUMN,
)


def lm_columns(key: str = "lm") -> tuple[str, ...]:
    """The columns of the LM (``"lm"``) or LM + fine-tuning (``"lmft"``) table."""
    steps, fit = (
        ("LM steps (kept)", "LM")
        if key == "lm"
        else ("fine-tuning steps (kept)", "LM+ft")
    )
    return (
        "plant",
        "exc.",
        "training input's excitation order",
        steps,
        f"N3ARX {fit} RMSE",
        f"N3ARX {fit} s",
        "N3ARX Adam RMSE",
        f"Adam s / {fit} s",
        f"cheapest NARXNN rung <= {fit}",
        "its s",
        "time-to-quality speed-up",
        GOAL_COLUMN,
    )


def tables(recs: list[dict], key: str) -> list[str]:
    """The time-to-quality table of reading ``key`` (``"ttq"``: Adam, ``"lm"``,
    ``"lmft"``) over ``recs``."""
    if key == "ttq":
        return md_table(ADAM_COLUMNS, (ttq_row(r) for r in recs))
    return md_table(lm_columns(key), (ttq_row_lm(r, key) for r in recs))


def block(recs: list[dict], spread: list[str]) -> list[str]:
    """RESULTS.md lines of the study: the three readings, the spread (``spread``: the
    lines of :func:`spread_block`) and every rung."""
    return [
        "**Time to quality.** NARXNN trained for more epochs until it matches our "
        "N3ARX-fixed free-run RMSE. Two recipes: 'ladder', our recipe as above at E/4, "
        f"E/2, E, 2E, 4E, 8E, 16E and on by doubling until a rung costs more than "
        f"min({CAP_RATIO:g} x our fixed time, {CAP_S:g} s); 'doc', SysIdentPy's "
        "documented NARXNN recipe (how-to 'Create a NARX Neural Network': "
        "Polynomial(degree=1) regressors, two tanh layers of 30, Adam with the default "
        "learning rate 0.01 and betas (0.9, 0.999), eps 1e-5, the default batch of 100 "
        "unshuffled, 2000 epochs; our lags, data scaling and seed), read at "
        f"{', '.join(map(str, DOC_EPOCHS))} epochs under the same cap. Each recipe "
        "is one SysIdentPy `fit` for its largest budget, read out at each rung with "
        "the clock paused (a rung's time = training seconds to "
        "that epoch + that rung's free run = what `fit(epochs=k)` + `predict` costs; "
        "same weights bit for bit, checked below at rung E). Time-to-quality speed-up "
        "= time of the cheapest rung of either recipe with RMSE <= N3ARX fixed / "
        "N3ARX-fixed time. 'Not reached within X s': no rung got there; X is the "
        "training time when the ladder was cut, so any later rung costs more and "
        "X / ours is a lower bound (rungs are a factor 2 apart: an epoch count between "
        "two rungs was not tried).",
        "",
        *tables(recs, "ttq"),
        "",
        "**Time to quality, our N3ARX trained by Levenberg-Marquardt** "
        "(`solver='lm'`: the same structure, objective, initial weights and "
        "validation early stopping, no refit; the estimator's docstring). The same "
        "NARXNN rungs as above (the ladder is a multiple of the Adam run's E and its "
        "cap comes from the Adam time), read against the LM model's RMSE; speed-up = "
        "that rung's time / the LM fit + simulate time. Steps: LM steps taken (the "
        "kept one). Excitation order: of the training record's input about its "
        "mean (`nlsysid.excitation_order`, MATLAB `pexcit`'s measure, capped at "
        "50); 0 = constant.",
        "",
        *tables(recs, "lm"),
        "",
        *spread,
        "**Time to quality, LM then LM on the free-run error** (`solver='lm', "
        f"finetune_solver='lm', finetune_steps={FT_STEPS}`: the LM model above, "
        "then Levenberg-Marquardt on the simulation error of the whole training "
        "free run, early-stopped on the validation free run). Same rungs; columns "
        "as in the LM table (steps: fine-tuning steps taken (kept); 'Adam s / LM s' "
        "compares with this fit's time).",
        "",
        *tables(recs, "lmft"),
        "",
        "Every rung: free-run RMSE (fit + simulate seconds); bold: RMSE <= N3ARX fixed.",
        "",
        *ladder_table(recs),
        "",
    ]
