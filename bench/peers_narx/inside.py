"""Study 3, a step inside the record (not the paper's protocol): studies 1 and 2 again
on step records whose step comes at ``INSIDE`` of the record, on the plants whose step
changes the input, so that the training input changes."""

from __future__ import annotations

from bench.peers_narx import accuracy, quality
from bench.peers_narx.cells import INSIDE, cells_of
from bench.peers_narx.quality import beats_notes, ladder_table, tally


def notes_inside(in_recs: list[dict], recs: list[dict]) -> list[str]:
    """The goal on the step-inside cells, and each plant's RMSEs beside its paper step."""
    if not in_recs:
        return []
    notes = beats_notes(in_recs)
    for key, label in (
        ("ttq", "Adam"),
        ("ttq_lm", "`solver='lm'`"),
        ("ttq_lmft", "LM + LM fine-tuning"),
    ):
        t = tally(in_recs, key)
        failed, open_ = t["failed"], t["open"]
        notes.append(
            f"- Step inside the record, time-to-quality reading with {label}: the goal "
            f"holds in {len(t['held'])} of {len(in_recs)} cells; it fails in "
            f"{len(failed)}"
            + (" (" + cells_of(failed) + ")" if failed else "")
            + (
                f"; undetermined in {len(open_)} (" + cells_of(open_) + ")"
                if open_
                else ""
            )
            + "."
        )
    paper = {r["plant"]: r for r in recs if r["excitation"] == "step"}
    for r in in_recs:
        p = paper.get(r["plant"])
        if p is None:
            continue
        notes.append(
            f"- {r['plant']}: test RMSE with the paper's step (training input order "
            f"{p['excitation_order']}) -> with the step inside the record (order "
            f"{r['excitation_order']}): N3ARX LM {p['ours_lm'][2]:.4g} -> "
            f"{r['ours_lm'][2]:.4g}, N3ARX Adam {p['ours_fixed'][2]:.4g} -> "
            f"{r['ours_fixed'][2]:.4g}, ARX {p['arx'][2]:.4g} -> {r['arx'][2]:.4g}, "
            f"FROLS {p['frols'][2]:.4g} -> {r['frols'][2]:.4g}, NARXNN (equal "
            f"epochs) {p['narxnn'][2]:.4g} -> {r['narxnn'][2]:.4g}."
        )
    at_arx = [
        r
        for r in in_recs
        if abs(r["ours_lm"][2] - r["arx"][2]) <= 0.01 * r["arx"][2]
        and abs(r["ours_fixed"][2] - r["arx"][2]) <= 0.01 * r["arx"][2]
    ]
    if at_arx:
        notes.append(
            "- Our N3ARX (Adam and LM) scores within 1 % of the ARX of the same lags in "
            + cells_of(at_arx)
            + ": it scores as its linear start (the ARX) does. That start already "
            "explains the one-step training data: its one-step MSE "
            "(`history_['start_loss']`, standardised target, 1 = the target's "
            "variance) is "
            + ", ".join(f"{r['plant']} {r['start_loss']:.2g}" for r in at_arx)
            + ", so the one-step objective leaves the network almost nothing to fit; "
            "and over the validation block (the last "
            + " / ".join(sorted({f"{r['val_fraction']:.0%}" for r in at_arx}))
            + " of the training samples) the output moves by "
            + ", ".join(f"{r['plant']} {r['val_motion']:.2g}" for r in at_arx)
            + " of its range over the record (the step has settled), so early "
            "stopping cannot tell apart models that differ only at other input "
            "levels. Another candidate, the L2 weight decay that pulls the network "
            "towards its linear term, is measured over seeds by "
            "`python -m bench.n3arx_decay` (its section below)."
        )
    return notes


def block(
    rows: list[str], recs: list[dict], notes: list[str], spread: list[str]
) -> list[str]:
    """RESULTS.md lines of the study (none without step-inside cells); ``spread``: the
    lines of :func:`quality.spread_block` over every cell."""
    if not recs:
        return []
    return [
        f"**A step inside the record** (not the paper's protocol). The "
        "paper's step starts at the first sample, so the training input is "
        f"constant. Here the step from u_init to u_nom comes at {INSIDE:.0%} "
        f"of the record (`Step(t_step_fraction={INSIDE})`, Hydra "
        f"`excitation.t_step_fraction={INSIDE}`); the holdout test is a step "
        "at another level at the same time. Only the plants whose step "
        f"changes the input ({cells_of(recs)}): the heat exchanger's and "
        "the column's step records hold u_init = u_nom. Everything else as "
        "above: our grid chooses the structure again on this record, every "
        "peer gets it, the same ladders and caps. The excitation order "
        "measures the rank of the finite record's lag covariance; one step "
        "inside the record gives "
        + ", ".join(f"{r['plant']} {r['excitation_order']}" for r in recs)
        + " (cap 50).",
        "",
        *accuracy.block(rows)[2:],
        "Time to quality, Adam (columns as in the Adam table above):",
        "",
        *quality.tables(recs, "ttq"),
        "",
        "Time to quality, LM (columns as in the LM table above):",
        "",
        *quality.tables(recs, "lm"),
        "",
        "Time to quality, LM then LM on the free-run error (columns as in "
        "the LM + fine-tuning table above):",
        "",
        *quality.tables(recs, "lmft"),
        "",
        *ladder_table(recs),
        "",
        *notes,
        "",
        *spread,
    ]
