"""Run the four NARX peer studies and write their section of RESULTS.md (see
:mod:`bench.peers_narx`)."""

from __future__ import annotations

import argparse
import logging
import warnings

from bench.harness import Session, clock, write_section
from bench.peers_narx import accuracy, inside, quality, scaling
from bench.peers_narx.cells import STEP_INSIDE, paper_cells, step_inside_cells
from bench.peers_narx.quality import SPREAD_SEEDS
from nlsysid.excitation_order import ExcitationWarning
from nlsysid.identify import narx_loops


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--sizes", type=int, nargs="+", default=[1000, 3000, 10000, 30000, 100000]
    )
    ap.add_argument(
        "--cells",
        nargs="+",
        metavar="PLANT/EXC",
        help="only these cells, e.g. cstr/prbs (prints, writes nothing)",
    )
    ap.add_argument(
        "--quick",
        action="store_true",
        help="scaling sizes 1000 3000 only; prints, writes nothing",
    )
    return ap.parse_args()


def chosen_cells(args: argparse.Namespace) -> tuple[list, list]:
    """The paper cells and the step-inside cells to run (``--cells`` picks among both)."""
    all_cells, inside_cells = paper_cells(), step_inside_cells()
    cells = [tuple(c.split("/")) for c in args.cells] if args.cells else all_cells
    for c in cells:
        if c not in all_cells + inside_cells:
            raise SystemExit(
                f"unknown cell {'/'.join(c)}; expected plant/step|prbs, or "
                f"{' '.join('/'.join(c) for c in inside_cells)}"
            )
    if args.cells:
        inside_cells = [c for c in cells if c[1] == STEP_INSIDE]
        cells = [c for c in cells if c[1] != STEP_INSIDE]
    return cells, inside_cells


def intro(session: Session, t_warm: float, seed: int) -> str:
    """The section's first paragraph: versions, threads, load, what the columns mean."""
    import sysidentpy
    import torch

    return (
        f"SysIdentPy {sysidentpy.__version__}, torch {torch.__version__}, every method "
        f"on {torch.get_num_threads()} thread; the whole script ran "
        f"{session.total:.0f} s, load average (1 min) {session.load0:.2f} at the start "
        f"and {session.load1:.2f} at the end (2 shared cores: wall times provisional). "
        "Our N3ARX's free-run loops are compiled by numba; loading (or compiling) them "
        f"took {t_warm:.2f} s before the clocks started "
        "(`nlsysid.identify.narx_loops.warm_up`; once per process, not in any time "
        "below). Holdout protocol, seed "
        f"{seed} (the records and fit seed of an experiment job at that seed). "
        "Structure (na, nb, width) chosen by our N3ARX validation grid "
        "and given to every other method. RMSE in the output unit on the common "
        "scoring window (SysIdentPy's copied first max_lag samples excluded, like our "
        "warm-up). Times in seconds as fit + simulate. 'N3ARX grid': our default fit "
        "(validation grid, then refit); 'N3ARX fixed': the chosen structure only, the "
        "fair comparison with NARXNN. E: epochs of that run's early-stopped training."
    )


def main() -> None:
    args = parse_args()
    logging.getLogger().setLevel(logging.WARNING)  # sysidentpy configures INFO logging
    # every step record warns (constant input); the notes say it once per cell
    warnings.filterwarnings("ignore", category=ExcitationWarning)
    import torch

    # equal resources: NARXNN on one thread like our fit (on a shared two-core machine
    # torch's default two threads made NARXNN up to ten times slower from run to run)
    torch.set_num_threads(1)
    cells, inside_cells = chosen_cells(args)
    sizes = [1000, 3000] if args.quick else args.sizes
    write = not (args.quick or args.cells)

    # our free runs are compiled (numba): load or compile them before any clock runs
    _, t_warm, _ = clock(narx_loops.warm_up)
    session = Session()
    rows, recs = accuracy.part_accuracy(args.seed, cells)
    spread = quality.part_spread(recs, args.seed, SPREAD_SEEDS)
    in_rows, in_recs = accuracy.part_accuracy(args.seed, inside_cells)
    in_spread = quality.part_spread(in_recs, args.seed, SPREAD_SEEDS, every=True)
    srows, times, slopes = scaling.part_scaling(sizes, args.seed)
    session.stop()
    notes = quality.notes_for(recs)
    in_notes = inside.notes_inside(in_recs, recs)
    print(
        "\n".join(
            [*quality.ladder_table(recs + in_recs), *notes, *in_notes, *in_spread[1]]
        )
    )
    print(f"total {session.total:.0f} s")
    if not write:
        return
    fig = scaling.plot_scaling(sizes, times, slopes)
    body = [
        intro(session, t_warm, args.seed),
        "",
        *accuracy.block(rows),
        *quality.block(recs, quality.spread_block(*spread, args.seed)),
        "Where a peer does better, and the speed goal:",
        "",
        *notes,
        "",
        *inside.block(
            in_rows,
            in_recs,
            in_notes,
            quality.spread_block(*in_spread, args.seed, every=True),
        ),
        *scaling.block(srows, slopes, fig),
    ]
    write_section(
        "peers_narx",
        "NARX peers: SysIdentPy FROLS and NARXNN vs N3ARX and ARX",
        "\n".join(body),
        "python -m bench.peers_narx",
    )


if __name__ == "__main__":
    main()
