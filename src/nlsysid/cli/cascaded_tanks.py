"""``nlsysid-cascaded-tanks``: every method on the Cascaded Tanks benchmark.

Writes the results table (Markdown and CSV), the figure of measured vs simulated test
output (PNG and PDF) and a JSON of the numbers into ``--out`` (default
``replication/cascaded_tanks``).

Examples
--------
::

    python -m nlsysid.cli.cascaded_tanks                 # the full study
    python -m nlsysid.cli.cascaded_tanks --quick --out /tmp/ct
    python -m nlsysid.cli.cascaded_tanks --data-dir /path/to/shared/data
    python -m nlsysid.cli.cascaded_tanks --download      # the loader downloads the data
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from nlsysid import io
from nlsysid.cli.paths import unwritable
from nlsysid.studies import cascaded_tanks as study

#: files written into --out
OUTPUTS = (
    "table.md",
    "table.csv",
    "results.json",
    "test_output.png",
    "test_output.pdf",
    "residuals.png",
)


def default_out() -> Path:
    """``<repo>/replication/cascaded_tanks`` (or ``./replication/cascaded_tanks``)."""
    return io.replication_dir("cascaded_tanks")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for tests and documentation)."""
    p = argparse.ArgumentParser(
        prog="nlsysid-cascaded-tanks",
        description=(
            "The Cascaded Tanks benchmark (Schoukens et al. 2016): NL2SQ grey box, "
            "kSINDYc, SINDYc, N3ARX and ARX trained on the estimation record and "
            "simulated freely on the test record; RMSE [V] over all 1024 and the last "
            "974 test samples beside the published numbers; Δ0 of the fitted grey box."
        ),
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder [replication/cascaded_tanks]",
    )
    src = p.add_argument_group("data (default: offline copy of the shared data)")
    src.add_argument(
        "--data-dir",
        type=Path,
        default=None,
        help=f"shared data folder or the CSV itself [${io.SHARED_DATA_ENV} or "
        "<repo>/../shared/data]",
    )
    src.add_argument(
        "--cache-dir",
        type=Path,
        default=None,
        help="where the loader's offline copy is built [a temporary folder]",
    )
    src.add_argument(
        "--download",
        action="store_true",
        help="let nonlinear-benchmarks download the data instead (needs the network)",
    )
    p.add_argument("--quick", action="store_true", help="small settings (for checks)")
    p.add_argument(
        "--methods",
        nargs="+",
        default=None,
        help=f"subset of {' '.join(study.KNOWN)} [all]",
    )
    p.add_argument("--seed", type=int, default=0, help="root seed [%(default)s]")
    p.add_argument(
        "--n3arx-seeds", type=int, default=None, help="N3ARX seeds [3; quick: 1]"
    )
    return p


def write_outputs(result: study.StudyResult, out: Path) -> dict[str, Path]:
    """Write table.md, table.csv, results.json, the figure (PNG, PDF) and the grey box's
    residual figure (when there is a grey box) into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    paths = {name: out / name for name in OUTPUTS}
    paths["table.md"].write_text(
        "# Cascaded Tanks benchmark: test RMSE\n\n" + study.results_markdown(result)
    )
    study.results_frame(result).to_csv(paths["table.csv"], index=False)
    paths["results.json"].write_text(
        json.dumps(result.numbers(), indent=2, allow_nan=False) + "\n"
    )
    fig = study.plot_test_record(result)
    fig.savefig(paths["test_output.png"], dpi=150)
    fig.savefig(paths["test_output.pdf"])
    fig_r = study.plot_residuals(result)
    if fig_r is not None:  # no grey box: no residuals to plot
        fig_r.savefig(paths["residuals.png"], dpi=150)
    else:
        paths.pop("residuals.png")
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    """Run the study and write its outputs; returns the exit status."""
    args = build_parser().parse_args(argv)
    changes = {"seed": args.seed}
    if args.methods:
        changes["methods"] = tuple(
            m for item in args.methods for m in item.split(",") if m
        )
    if args.n3arx_seeds is not None:
        changes["n3arx_seeds"] = args.n3arx_seeds
    try:  # every setting is checked here, before the data are loaded
        settings = (
            study.StudySettings.quick(**changes)
            if args.quick
            else study.StudySettings(**changes)
        )
    except ValueError as err:
        field, _, what = str(err).partition(": ")
        option = {
            "seed": "--seed",
            "n3arx_seeds": "--n3arx-seeds",
            "methods": "--methods",
        }
        print(f"error: {option.get(field, field)}: {what}", file=sys.stderr)
        return 2
    out = args.out if args.out is not None else default_out()
    why = unwritable(out, directory=True)
    if why is not None:
        print(f"error: --out: cannot write into {out}: {why}", file=sys.stderr)
        return 2
    try:
        data = io.load_cascaded_tanks(
            offline=not args.download,
            data_dir=args.data_dir,
            cache_dir=args.cache_dir,
        )
    except io.DataUnavailableError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    except io.DataFormatError as err:  # a file that is not the benchmark's CSV
        where = "--data-dir: " if args.data_dir is not None else ""
        print(f"error: {where}{err}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()

    def log(msg: str) -> None:
        print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", flush=True)

    result = study.run_study(data, settings, log=log)
    paths = write_outputs(result, out)
    print(study.results_markdown(result))
    for p in paths.values():
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
