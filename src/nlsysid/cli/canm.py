"""``nlsysid-canm``: the Δ0 table (paper Tables 5-6) and the interpretation search.

Examples
--------
::

    nlsysid-canm                               # default reading, 5 plants x {step, prbs}
    nlsysid-canm --point initial --band 0.05   # another reading
    nlsysid-canm --csv results/canm/table.csv  # also write the table
    nlsysid-canm --search --out results/canm   # every reading beside the printed values
    nlsysid-canm --plants tests.mimo_plants:ToyMIMO   # a MIMO plant: Δ0 per input-output pair

A plant with several inputs or outputs gets its Δ0 matrix (one value and class per
input-output pair, the aggregate the maximum over the responding pairs,
:mod:`nlsysid.canm.matrix`); the search covers SISO plants only.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from nlsysid import canm, plants
from nlsysid.cli.paths import unwritable
from nlsysid.replication import search
from nlsysid.signals import PRBS, Step

_EXCITATIONS = {"step": Step, "prbs": PRBS}


def _plant_list(values: Sequence[str]) -> list[str]:
    # accept both "--plants cstr bioreactor" and "--plants cstr,bioreactor"
    return [v for item in values for v in item.split(",") if v]


def _resolve_plants(
    parser: argparse.ArgumentParser, names: Sequence[str]
) -> list[plants.Plant]:
    """The plants named: registered names, or ``pkg.module:Class`` as
    :func:`nlsysid.plants.get` takes them; a name that is neither is a usage error."""
    unknown = [n for n in names if ":" not in n and n not in plants.names()]
    if unknown or not names:
        parser.error(
            f"unknown plant(s) {', '.join(unknown) or '(none given)'}; "
            f"registered: {', '.join(plants.names())}, or give pkg.module:Class"
        )
    out = []
    for n in names:
        try:
            out.append(plants.get(n))
        except (ImportError, KeyError, TypeError, ValueError) as err:
            parser.error(
                f"plant {n!r} cannot be loaded ({type(err).__name__}: {err}); a plant "
                "outside the registry is given as pkg.module:Class, its module on the "
                "Python path"
            )
    return out


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for tests and documentation)."""
    d = canm.CANMOptions()
    p = argparse.ArgumentParser(
        prog="nlsysid-canm",
        description=(
            "Δ0 (CANM, paper Eqs. 2-8) of the paper's plants under step and PRBS, beside "
            "the printed Tables 5-6. With --search: every reading of the open choices "
            "and which of them reproduce the printed values and classes."
        ),
    )
    g = p.add_argument_group("reading (defaults: the documented default reading)")
    g.add_argument(
        "--point",
        choices=canm.POINTS,
        default=d.point,
        help="linearisation point P: steady state under u_nom (final), under u_init "
        "(initial), or the initial state x0 with the affine term (start) [%(default)s]",
    )
    g.add_argument(
        "--lin-x0",
        choices=canm.LIN_X0,
        default=d.lin_x0,
        help="initial state of the linear response: the plant's x0 or the point P "
        "[%(default)s]",
    )
    g.add_argument(
        "--normalisation",
        choices=canm.NORMALISATIONS,
        default=d.normalisation,
        help="min-max of y_true over the window applied to both responses, or none "
        "[%(default)s]",
    )
    g.add_argument(
        "--band",
        type=float,
        default=d.band,
        help="settling band defining t_f, a fraction of the output change [%(default)s]",
    )
    g.add_argument(
        "--window",
        choices=canm.WINDOWS,
        default=d.window,
        help="integration window: t_f / t_cycle (settling) or the whole record "
        "[%(default)s]",
    )
    g.add_argument(
        "--n-regions",
        type=int,
        default=d.n_regions,
        help="regions R_x for an unstable point (Eqs. 6-7) [%(default)s]",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the PRBS [%(default)s]")
    p.add_argument(
        "--plants",
        nargs="+",
        default=list(plants.PAPER_PLANTS),
        metavar="PLANT",
        help="plants (space- or comma-separated), registered names or "
        "pkg.module:Class [the paper's five]",
    )
    p.add_argument(
        "--excitations",
        nargs="+",
        choices=("step", "prbs"),
        default=["step", "prbs"],
        help="excitations [%(default)s]",
    )
    p.add_argument(
        "--csv", type=Path, metavar="PATH", help="also write the table as CSV"
    )
    p.add_argument(
        "--search",
        action="store_true",
        help="run the interpretation search over every reading instead of one table",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("results/canm"),
        metavar="DIR",
        help="directory for the search's CSV and Markdown [%(default)s]",
    )
    p.add_argument(
        "--rel-tol",
        type=float,
        default=canm.VALUE_RTOL,
        help="relative tolerance for 'reproduces the printed value' [%(default)s]",
    )
    return p


def _fmt(v: object, spec: str = ".4g") -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return format(v, spec) if isinstance(v, int | float) else str(v)


def format_table(df: pd.DataFrame, units: dict[str, str] | None = None) -> str:
    """The Δ0 table as fixed-width text (t_f with the plant's time unit)."""
    units = units or {}
    rows = [
        {
            "plant": r.plant,
            "excitation": r.excitation,
            "delta0": _fmt(r.delta0),
            "class": r.level,
            "case": r.case,
            "t_f": (_fmt(r.t_f, ".5g") + " " + units.get(r.plant, "")).rstrip(),
            "paper delta0": _fmt(r.paper_delta0),
            "paper class": _fmt(r.paper_level),
        }
        for r in df.itertuples(index=False)
    ]
    return pd.DataFrame(rows).to_string(index=False)


def format_summary(summary: pd.DataFrame) -> str:
    """The search summary as fixed-width text (one line per cell)."""
    rows = [
        {
            "plant": r.plant,
            "excitation": r.excitation,
            "paper": f"{_fmt(r.paper_delta0)} {_fmt(r.paper_level)}",
            "default": f"{_fmt(r.default_delta0)} {_fmt(r.default_level)}",
            "value match": f"{r.n_value_match}/{r.n_readings}",
            "class match": f"{r.n_class_match}/{r.n_readings}",
            "closest reading": f"{_fmt(r.closest_reading)} ({_fmt(r.closest_delta0)})",
        }
        for r in summary.itertuples(index=False)
    ]
    return pd.DataFrame(rows).to_string(index=False)


def _search(args: argparse.Namespace, base: canm.CANMOptions, names: list[str]) -> int:
    df = search.interpretation_search(
        names, args.excitations, args.seed, base=base, rel_tol=args.rel_tol
    )
    summary = search.search_summary(df)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    df.to_csv(out / "canm_search.csv", index=False)
    summary.to_csv(out / "canm_search_summary.csv", index=False)
    tol = f"{100 * args.rel_tol:g} %"
    md = [
        "# CANM interpretation search",
        "",
        f"Every reading of the open choices ({len(search.readings(base))} per cell), seed "
        f"{args.seed}. A reading reproduces a printed Δ0 when within {tol} of it "
        "(relative), and its class when the Eq. 8 class is the printed one. Nothing "
        "is tuned toward the printed values.",
        "",
        "## Summary",
        "",
        summary.to_markdown(index=False),
        "",
        "## All readings",
        "",
        df.to_markdown(index=False),
        "",
    ]
    (out / "canm_search.md").write_text("\n".join(md))
    print(format_summary(summary))
    hits = summary[summary["n_value_match"] > 0]
    print()
    if len(hits):
        print(f"cells whose printed Δ0 some reading reproduces (within {tol}):")
        for r in hits.itertuples(index=False):
            print(f"  {r.plant}/{r.excitation}: {r.value_readings}")
    else:
        print(f"no reading reproduces any printed Δ0 within {tol}")
    none = summary[summary["n_class_match"] == 0]
    if len(none):
        cells = ", ".join(f"{r.plant}/{r.excitation}" for r in none.itertuples())
        print(f"no reading reproduces the printed class of: {cells}")
    print(
        f"wrote {out / 'canm_search.csv'}, {out / 'canm_search_summary.csv'}, "
        f"{out / 'canm_search.md'}"
    )
    return 0


def _check_args(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Refuse a negative seed and an output path that cannot be written, in one line
    (exit status 2), before any Δ0 is computed."""
    problem = None
    if args.seed < 0:
        problem = f"--seed: must be a non-negative integer, got {args.seed}"
    elif args.csv is not None and (why := unwritable(args.csv, directory=False)):
        problem = f"--csv: cannot write {args.csv}: {why}"
    elif args.search and (why := unwritable(args.out, directory=True)):
        problem = f"--out: cannot write into {args.out}: {why}"
    if problem is not None:
        parser.exit(2, f"{parser.prog}: error: {problem}\n")


def _mimo_tables(
    args: argparse.Namespace, base: canm.CANMOptions, mimo: list[plants.Plant]
) -> tuple[pd.DataFrame, int]:
    """Print each MIMO plant's Δ0 matrix; returns the pair rows and the exit status."""
    frames, status = [], 0
    for plant in mimo:
        for name in args.excitations:
            try:
                m = canm.delta0(plant, _EXCITATIONS[name](), base, seed=args.seed)
            except canm.CANMError as err:
                print(f"{plant.name} under {name}: Δ0 undefined ({err})")
                status = 1
                continue
            print()
            print(m.summary())
            for note in m.notes:
                print(f"  undefined: {note}")
            frame = m.to_frame()
            frame.insert(0, "excitation", name)
            frame.insert(0, "plant", plant.name)
            frames.append(frame)
    return (pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()), status


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``nlsysid-canm``; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    _check_args(parser, args)
    try:
        base = canm.CANMOptions(
            point=args.point,
            lin_x0=args.lin_x0,
            normalisation=args.normalisation,
            band=args.band,
            window=args.window,
            n_regions=args.n_regions,
        )
    except ValueError as err:
        parser.error(str(err))
    if not args.rel_tol > 0:
        parser.error(f"--rel-tol must be positive, got {args.rel_tol}")
    names = _plant_list(args.plants)
    resolved = _resolve_plants(parser, names)
    mimo = [p for p in resolved if canm.matrix.is_mimo(p)]
    siso = [
        n for n, p in zip(names, resolved, strict=True) if not canm.matrix.is_mimo(p)
    ]
    if args.search:
        if mimo:
            parser.error(
                "--search compares readings with the paper's SISO tables; MIMO plant(s) "
                f"{', '.join(p.name for p in mimo)} have no printed values"
            )
        return _search(args, base, names)
    print(
        f"CANM Δ0, reading {base.label} (point/lin_x0/normalisation/band/window), "
        f"seed {args.seed}"
    )
    df = pd.DataFrame(columns=list(search.TABLE_COLUMNS))
    if siso:
        df = search.table(siso, args.excitations, base, args.seed)
        units = {p.name: p.time_unit for p in resolved}
        print(format_table(df, units))
        paper = df.dropna(subset=["paper_level"])
        if len(paper):
            agree = int((paper["level"] == paper["paper_level"]).sum())
            print(f"class as printed in {agree}/{len(paper)} cells")
    pairs, status = _mimo_tables(args, base, mimo)
    if args.csv is not None:
        args.csv.parent.mkdir(parents=True, exist_ok=True)
        if pairs.empty or df.empty:
            out = df if pairs.empty else pairs
        else:
            out = pd.concat([df, pairs], ignore_index=True)
        out.to_csv(args.csv, index=False)
        print(f"wrote {args.csv}")
    return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
