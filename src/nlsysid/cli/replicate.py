"""``nlsysid-replicate``: the paper's tables, figures and REPORT.md from tracked runs.

Reads whatever runs an MLflow store holds (it never fits anything) and writes::

    <out>/tables/    table4, table4_holdout, table4_realistic, table5, table6, canm_search,
                     ksindyc_vs_sindyc, data_size, noise, timing (.md, .csv, .tex);
                     runs.csv, canm_cells.csv, canm_search_full.csv
    <out>/figures/   fig02_three_tank_step ... fig11_distillation_prbs,
                     fig12_rmse_delta0_step, fig13_rmse_delta0_prbs (+ _holdout, _realistic),
                     data_size, noise, canm_search (.png, .pdf)
    <out>/REPORT.md  verdicts on every claim
    <metrics>        headline numbers (JSON; default <out>/metrics.json)

Examples
--------
::

    nlsysid-replicate                                   # logs/mlflow.db -> replication/
    nlsysid-replicate --tracking-uri sqlite:///results/replication/mlflow.db
    nlsysid-replicate tables --out /tmp/rep --quick     # one stage, quick-mode runs
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from nlsysid import plants as _plants
from nlsysid.canm import CANMOptions
from nlsysid.cli.paths import unwritable
from nlsysid.replication import figures as V
from nlsysid.replication import labels as L
from nlsysid.replication import mimo as M
from nlsysid.replication import mismatch as MM
from nlsysid.replication import paper
from nlsysid.replication import tables as T
from nlsysid.replication.formatting import write_table
from nlsysid.replication.inputs import read_inputs
from nlsysid.replication.regimes import regime_table, regime_wide
from nlsysid.replication.report import render
from nlsysid.replication.runs import (
    RUN_COLUMNS,
    ReplicationError,
    load_predictions,
    load_runs,
)
from nlsysid.replication.search import canm_search
from nlsysid.replication.stats import main_runs
from nlsysid.tracking import first_line

log = logging.getLogger("nlsysid.replicate")
STAGES = ("tables", "figures", "report")
DPI = 130


# ---------------------------------------------------------------------------- tables


def build_tables(runs: pd.DataFrame, out: Path) -> dict[str, pd.DataFrame]:
    """Every table of the replication into ``out/tables``."""
    td = out / "tables"
    td.mkdir(parents=True, exist_ok=True)
    cols = [c for c in RUN_COLUMNS if c in runs.columns]
    runs[cols].to_csv(td / "runs.csv", index=False)
    made: dict[str, pd.DataFrame] = {}
    for pr in L.PROTOCOLS:
        stem = L.table4_stem(pr)
        t = T.table4(runs, pr)
        made[stem] = t
        write_table(
            t,
            td,
            stem,
            wide=T.table4_wide(t) if len(t) else None,
            caption=f"Table 4: test RMSE ({pr} protocol), ours (mean ± std over seeds) beside the paper's",
        )
    cells = T.canm_cells(runs, seeds=(0,))
    cells.to_csv(td / "canm_cells.csv", index=False)
    made["canm_cells"] = cells
    for exc, n in (("step", 5), ("prbs", 6)):
        t = T.table56(runs, cells, exc)
        made[f"table{n}"] = t
        write_table(
            t,
            td,
            f"table{n}",
            wide=T.table56_wide(t) if len(t) else None,
            caption=f"Table {n}: system identification from Δ0 ({L.EXCITATION_LABELS[exc]}), ours / paper",
        )
    full, summary = canm_search(seed=0)
    full.to_csv(td / "canm_search_full.csv", index=False)
    made["canm_search_full"] = full
    made["canm_search"] = summary
    write_table(
        summary,
        td,
        "canm_search",
        caption="CANM interpretation search: Δ0 under every reading",
    )
    k = T.ksindyc_vs_sindyc(runs)
    made["ksindyc_vs_sindyc"] = k
    write_table(k, td, "ksindyc_vs_sindyc", caption="kSINDYc against plain SINDYc")
    for stem, fn, axis, fmt in (
        ("data_size", T.data_size, "train_fraction", T.fraction_label),
        ("noise", T.noise, "noise_snr", L.snr_label),
    ):
        t = fn(runs)
        made[stem] = t
        write_table(
            t,
            td,
            stem,
            wide=T.ablation_wide(t, axis, fmt) if len(t) else None,
            caption=f"{stem} ablation: test RMSE",
        )
    t = T.timing(runs)
    made["timing"] = t
    write_table(t, td, "timing", caption="Fit and simulation time per method")
    for stem, fn, caption in (
        (
            "mismatch",
            MM.table,
            "NL2SQ under model mismatch: test RMSE beside the exact model and the best black box",
        ),
        ("mimo", M.scores, "MIMO plants: test fit % and RMSE per output and method"),
        ("mimo_delta0", M.delta0_matrix, "MIMO plants: Δ0 per input-output pair"),
    ):
        t = fn(runs)
        made[stem] = t
        write_table(t, td, stem, caption=caption)
    t = regime_table(runs)
    made["regime_search"] = t
    write_table(
        t,
        td,
        "regime_search",
        wide=regime_wide(t) if len(t) else None,
        caption="Regime search for Table 4: median |log10(ours / paper)| per regime and method",
    )
    return made


# ---------------------------------------------------------------------------- figures


def _save(fig: object, path: Path) -> list[Path]:
    paths = [path.with_suffix(".png"), path.with_suffix(".pdf")]
    for p in paths:
        # no creation date in the PDF: a rerun on the same runs writes the same bytes
        meta = {"CreationDate": None} if p.suffix == ".pdf" else None
        fig.savefig(p, dpi=DPI, metadata=meta)  # type: ignore[attr-defined]
    return paths


def response_frames(
    runs: pd.DataFrame, tracking_uri: str, protocol: str = "paper"
) -> dict[tuple[str, str], tuple[int, pd.DataFrame]]:
    """Per (plant, excitation): the lowest seed of ``protocol``'s main runs and the tidy
    predictions of every method at that seed."""
    sub = main_runs(runs, protocol)
    out = {}
    for (p, e), g in sub.groupby(["plant", "excitation"], sort=False):
        seed = int(g["seed"].min())
        parts = []
        for _, r in g[g["seed"] == seed].iterrows():
            if r["status"] == "failed":
                continue
            try:
                pred = load_predictions(r, tracking_uri)
            except ReplicationError as err:
                log.warning("%s", err)
                continue
            parts.append(
                pred.assign(
                    method=r["method"], status=r["status"], test_rmse=r["test_rmse"]
                )
            )
        if parts:
            frame = pd.concat(parts, ignore_index=True)
            order = L.method_order(frame["method"])
            frame["method"] = pd.Categorical(frame["method"], order, ordered=True)
            frame = frame.sort_values("method", kind="stable")
            frame["method"] = frame["method"].astype(str)
            out[(p, e)] = (seed, frame)
    return out


def build_figures(
    runs: pd.DataFrame, tables: dict[str, pd.DataFrame], out: Path, tracking_uri: str
) -> list[Path]:
    """Figs. 2-13 and the extra figures into ``out/figures``."""
    fd = out / "figures"
    fd.mkdir(parents=True, exist_ok=True)
    made: list[Path] = []
    for (p, e), (seed, frame) in response_frames(runs, tracking_uri).items():
        n = L.FIGURES.get((p, e))
        try:
            plant = _plants.get(p)
            unit, name, tu = (
                plant.output_units[0],
                plant.output_names[0],
                plant.time_unit,
            )
        except KeyError:
            unit, name, tu = "", "y", ""
        label = L.PLANT_LABELS.get(p, p)
        head = f"Fig. {n}" if n else "Figure"
        fig = V.response_figure(
            frame,
            title=f"{head}: true and learned {name} of {label}, {'PRBS' if e == 'prbs' else e} input {L.EXCITATION_LABELS.get(e, e)} (paper protocol, seed {seed})",
            output_label=name,
            output_unit=unit,
            time_unit=tu,
            labels=L.METHOD_LABELS,
        )
        stem = f"fig{n:02d}_{p}_{e}" if n else f"response_{p}_{e}"
        made += _save(fig, fd / stem)
    cells = tables.get("canm_cells", pd.DataFrame())
    for pr in L.PROTOCOLS:
        t4 = tables.get(L.table4_stem(pr), pd.DataFrame())
        if t4.empty or cells.empty:
            continue
        for e, n in L.DELTA0_FIGURES.items():
            pts = _delta0_points(t4, cells, e)
            if pts.empty:
                continue
            fig = V.rmse_delta0_figure(
                pts,
                title=f"Fig. {n}: test RMSE of the learned models against Δ0, input {L.EXCITATION_LABELS[e]} ({pr} protocol)",
                paper_points=_paper_points(e) if pr == "paper" else None,
                limits=L.CLASS_LIMITS,
                labels=L.METHOD_LABELS,
                plant_labels=L.PLANT_LABELS,
            )
            made += _save(fig, fd / f"fig{n}_rmse_delta0_{e}{L.protocol_suffix(pr)}")
    units = {}
    for p in set(runs["plant"]):
        try:
            units[p] = _plants.get(p).output_units[0]
        except KeyError:
            units[p] = ""
    for stem, x, xlabel, kw in (
        (
            "data_size",
            "train_fraction",
            "training fraction of the record",
            {"log_x": True},
        ),
        ("noise", "noise_snr", "measurement SNR [dB]", {"inf_label": "none"}),
    ):
        t = tables.get(stem, pd.DataFrame())
        for pr in t["protocol"].unique() if len(t) else []:
            fig = V.ablation_figure(
                t[t["protocol"] == pr],
                x=x,
                xlabel=xlabel,
                title=f"{stem.replace('_', '-')} ablation ({pr} protocol): test RMSE, {_seed_text(runs, stem)} (a missing point: diverged or failed)",
                labels=L.METHOD_LABELS,
                plant_labels=L.PLANT_LABELS,
                plant_units=units,
                **kw,
            )
            made += _save(fig, fd / f"{stem}_{pr}")
    full = tables.get("canm_search_full", pd.DataFrame())
    if len(full):
        fig = V.canm_search_figure(
            full,
            title="CANM interpretation search: Δ0 of every reading, the default one and the paper's",
            default_reading=CANMOptions().label,
            limits=L.CLASS_LIMITS,
            plant_labels=L.PLANT_LABELS,
        )
        made += _save(fig, fd / "canm_search")
    return made


def _seed_text(runs: pd.DataFrame, stem: str) -> str:
    axis = "train_fraction" if stem == "data_size" else "noise_snr"
    s = sorted({int(v) for v in T.ablation_runs(runs, axis)["seed"].dropna()})
    return ("seed " if len(s) == 1 else "seeds ") + (", ".join(map(str, s)) or "none")


def _delta0_points(t4: pd.DataFrame, cells: pd.DataFrame, exc: str) -> pd.DataFrame:
    d0 = {r.plant: r.delta0 for r in cells[cells["excitation"] == exc].itertuples()}
    t = t4[(t4["excitation"] == exc) & t4["plant"].isin(d0)]
    return pd.DataFrame(
        {
            "plant": t["plant"],
            "method": t["method"],
            "delta0": t["plant"].map(d0),
            "rmse": np.where(np.isfinite(t["rank_value"]), t["mean"], np.inf),
            "rmse_std": t["std"].fillna(0.0),
            "n_bad": t["n_diverged"] + t["n_failed"],
        }
    )


def _paper_points(exc: str) -> pd.DataFrame:
    tabs = paper.tables()
    rows = []
    for p, by_m in tabs["table4"][exc].items():
        d0 = tabs["table5" if exc == "step" else "table6"][p]["delta0"]
        rows += [
            {"plant": p, "method": m, "delta0": float(d0), "rmse": float(v)}
            for m, v in by_m.items()
        ]
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------------- report


def build_report(
    out: Path, *, store: str, quick: bool, metrics: Path | None
) -> tuple[Path, Path]:
    """REPORT.md and the headline metrics JSON from ``out/tables`` and ``out/figures``
    (and the studies' results in ``out/cascaded_tanks``, ``out/crosscheck``)."""
    text, head = render(read_inputs(out), store=store, quick=quick, out=out)
    out.mkdir(parents=True, exist_ok=True)
    rp = out / "REPORT.md"
    rp.write_text(text)
    mp = metrics or out / "metrics.json"
    mp.parent.mkdir(parents=True, exist_ok=True)
    mp.write_text(json.dumps(head, indent=2, sort_keys=True) + "\n")
    return rp, mp


# ---------------------------------------------------------------------------- main


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="nlsysid-replicate",
        description="Tables 4-6, Figs. 2-13, the extras and REPORT.md from the runs an MLflow store holds (no fitting).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=__doc__.split("Examples", 1)[1] if __doc__ else None,
    )
    ap.add_argument(
        "stage",
        nargs="?",
        default="all",
        choices=("all", *STAGES),
        help="what to (re)build (default: all)",
    )
    ap.add_argument(
        "--tracking-uri",
        default="sqlite:///logs/mlflow.db",
        help="MLflow store to read (default: %(default)s, nlsysid-run's default)",
    )
    ap.add_argument(
        "--out",
        type=Path,
        default=Path("replication"),
        help="output folder; the report also reads the studies' results in "
        "<out>/cascaded_tanks and <out>/crosscheck (default: %(default)s, relative to "
        "the current directory)",
    )
    ap.add_argument(
        "--metrics",
        type=Path,
        default=None,
        help="headline metrics JSON (default: <out>/metrics.json)",
    )
    ap.add_argument(
        "--quick",
        nargs="?",
        const=True,
        default=False,
        type=_flag,
        metavar="true|false",
        help="read the quick-mode runs (quick=true) instead of the full ones; "
        "--quick alone means true",
    )
    return ap


def _flag(text: str) -> bool:
    t = str(text).strip().lower()
    if t in ("1", "true", "yes", "on"):
        return True
    if t in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def _fail(message: str) -> None:
    """One line and exit status 2 (a bad option), before or instead of any output."""
    print(f"nlsysid-replicate: error: {message}", file=sys.stderr)
    raise SystemExit(2)


def _check_paths(args: argparse.Namespace) -> None:
    """Output paths that cannot be written fail here, before the store is read."""
    why = unwritable(args.out, directory=True)
    if why is not None:
        _fail(f"--out: cannot write into {args.out}: {why}")
    if args.metrics is not None:
        why = unwritable(args.metrics, directory=False)
        if why is not None:
            _fail(f"--metrics: cannot write {args.metrics}: {why}")


def _load(uri: str, quick: bool) -> pd.DataFrame:
    if "://" not in uri:  # MLflow would take it for its retired file store
        _fail(
            f"--tracking-uri: expected a store URI such as sqlite:///<path>/mlflow.db "
            f"or http://<host>:<port>, got the plain path {uri!r}"
        )
    try:
        runs = load_runs(uri, quick=quick)
    except ReplicationError as err:
        raise SystemExit(f"nlsysid-replicate: {err}") from None
    except Exception as err:  # MLflow's: an unknown scheme, a server not answering
        _fail(f"--tracking-uri {uri!r}: {first_line(err)}")
    if runs.empty:
        raise SystemExit(
            f"nlsysid-replicate: no {'quick-mode' if quick else 'full'} runs in {uri}"
            + ("" if quick else " (quick-mode runs are read with --quick)")
        )
    return runs


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``nlsysid-replicate``."""
    args = _parser().parse_args(argv)
    _check_paths(args)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    out: Path = args.out
    stages = STAGES if args.stage == "all" else (args.stage,)
    t0 = time.perf_counter()
    tables: dict[str, pd.DataFrame] = {}
    runs = None
    if "tables" in stages or "figures" in stages:
        runs = _load(args.tracking_uri, args.quick)
        log.info(
            "read %d runs from %s in %.1f s",
            len(runs),
            args.tracking_uri,
            time.perf_counter() - t0,
        )
    if "tables" in stages:
        tables = build_tables(runs, out)
        log.info("tables written to %s", out / "tables")
    if "figures" in stages:
        if not tables:
            tables = _read_tables(out)
        made = build_figures(runs, tables, out, args.tracking_uri)
        log.info("%d figure files written to %s", len(made), out / "figures")
    if "report" in stages:
        rp, mp = build_report(
            out, store=args.tracking_uri, quick=args.quick, metrics=args.metrics
        )
        log.info("report %s, metrics %s", rp, mp)
    log.info("done in %.1f s", time.perf_counter() - t0)
    return 0


def _read_tables(out: Path) -> dict[str, pd.DataFrame]:
    td = out / "tables"
    names = (
        *(L.table4_stem(pr) for pr in L.PROTOCOLS),
        "canm_cells",
        "canm_search_full",
        "data_size",
        "noise",
    )
    res = {}
    for n in names:
        p = td / f"{n}.csv"
        if not p.is_file():
            raise SystemExit(
                f"nlsysid-replicate: {p} is missing; run the tables stage first"
            )
        try:
            res[n] = pd.read_csv(p)
        except pd.errors.EmptyDataError:
            res[n] = pd.DataFrame()
    return res


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
