"""Write one benchmark's section of ``bench/RESULTS.md`` (machine, versions, date included).

Each benchmark script owns one section, delimited by ``<!-- BEGIN name -->`` /
``<!-- END name -->``; re-running a script replaces only its own section.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import os
import platform
import re
from importlib import metadata
from pathlib import Path

RESULTS = Path(__file__).with_name("RESULTS.md")
PACKAGES = (
    "numpy",
    "scipy",
    "pysindy",
    "scikit-learn",
    "torch",
    "mlflow",
    "hydra-core",
)


def machine() -> str:
    """One line: CPU count, platform, Python and the key package versions."""
    vers = []
    for p in PACKAGES:
        with contextlib.suppress(metadata.PackageNotFoundError):
            vers.append(f"{p} {metadata.version(p)}")
    cpu = platform.processor() or platform.machine()
    return (
        f"{os.cpu_count()} cores ({cpu}), {platform.system()} {platform.release()}, "
        f"Python {platform.python_version()}; " + ", ".join(vers)
    )


def write_section(name: str, title: str, body: str, command: str) -> None:
    """Replace (or append) the section ``name`` of RESULTS.md."""
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    block = (
        f"<!-- BEGIN {name} -->\n## {title}\n\n"
        f"Measured {stamp} on {machine()}.\n"
        f"Command: `{command}`\n\n{body.rstrip()}\n<!-- END {name} -->"
    )
    text = RESULTS.read_text() if RESULTS.exists() else "# Benchmark results\n\n"
    pat = re.compile(
        rf"<!-- BEGIN {re.escape(name)} -->.*?<!-- END {re.escape(name)} -->", re.S
    )
    text = (
        pat.sub(lambda _m: block, text)
        if pat.search(text)
        else text.rstrip() + "\n\n" + block + "\n"
    )
    RESULTS.write_text(text)
