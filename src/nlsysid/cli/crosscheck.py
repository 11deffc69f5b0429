"""``nlsysid-crosscheck``: our CSTR simulator against an independent simulation.

Simulates the CSTR (paper Eqs. 36-38) under the coolant flow of DaISy data set 98-002
(J. Espinosa's simulation of the Morningred CSTR, ``shared/data/daisy_cstr``) from its
first state, with the classic ``E/R = 1.0e4 K`` the record was made with and with the
project's default (9980 K), and writes into ``--out`` (default
``replication/crosscheck``): ``daisy_cstr.md`` (the table), ``daisy_cstr.json`` (the
numbers) and ``daisy_cstr.png`` (the states and the error). See
:mod:`nlsysid.crosscheck`.

Examples
--------
::

    nlsysid-crosscheck                               # ../shared/data -> replication/crosscheck
    nlsysid-crosscheck --data-dir /path/to/shared/data --out /tmp/cc
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from nlsysid import crosscheck, io


def default_out() -> Path:
    """``<repo>/replication/crosscheck`` (or ``./replication/crosscheck``)."""
    return io.replication_dir("crosscheck")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for tests and documentation)."""
    p = argparse.ArgumentParser(
        prog="nlsysid-crosscheck",
        description=(
            "Our CSTR simulator against DaISy 98-002, an independent simulation of the "
            "same plant: fit per state with the classic and with our E/R."
        ),
    )
    p.add_argument(
        "--data-dir",
        type=Path,
        default=None,
        help=f"shared data folder or the .dat itself [${io.SHARED_DATA_ENV} or "
        "<repo>/../shared/data]",
    )
    p.add_argument(
        "--out", type=Path, default=None, help="output folder [replication/crosscheck]"
    )
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the check and write its outputs; returns the exit status (1: no data)."""
    args = build_parser().parse_args(argv)
    try:
        record = io.read_daisy_cstr(io.daisy_cstr_file(args.data_dir))
    except (io.DataUnavailableError, io.DataFormatError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    checks = crosscheck.daisy_cstr_checks(record)
    out = args.out if args.out is not None else default_out()
    out.mkdir(parents=True, exist_ok=True)
    table = crosscheck.results_markdown(record, checks)
    (out / "daisy_cstr.md").write_text(
        "# CSTR simulator against DaISy 98-002 (an independent simulation)\n\n" + table
    )
    numbers = {
        "record": {
            "source": record.meta.get("source"),
            "samples": int(record.t.size),
            "fit_goal_percent": crosscheck.FIT_GOAL,
        },
        "checks": [c.numbers() for c in checks],
    }
    (out / "daisy_cstr.json").write_text(
        json.dumps(numbers, indent=2, allow_nan=False) + "\n"
    )
    fig = crosscheck.plot_checks(record, checks)
    fig.savefig(out / "daisy_cstr.png", dpi=120)
    print(table)
    for name in ("daisy_cstr.md", "daisy_cstr.json", "daisy_cstr.png"):
        print(f"wrote {out / name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
