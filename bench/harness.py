"""What every benchmark shares: the data, the clocks, the load, the tables, RESULTS.md.

* **Data**: :func:`job_data` builds a cell's records and split through the experiment's
  own code (:func:`nlsysid.experiment.prepare_data`, the ``SeedSequence`` streams of
  :data:`nlsysid.experiment.STREAMS`), so a benchmark at seed ``s`` sees the very data a
  sweep job at ``seed=s`` sees; :func:`fit_seed` is that job's ``random_state``.
* **Time**: :func:`clock` (wall and CPU seconds of one call); :class:`Session` (the
  whole run's wall time and the 1-minute load average before and after it).
* **Output**: :func:`md_table` (Markdown rows), :func:`machine` and
  :func:`write_section` (one section of ``bench/RESULTS.md`` with the machine, versions
  and date).

Every benchmark runs from the repository root as ``python -m bench.<name>``.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import math
import os
import platform
import re
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import nlsysid
from nlsysid import protocols
from nlsysid.config import Components
from nlsysid.experiment import JobData, fit_random_state, prepare_data, seed_streams

RESULTS = Path(__file__).with_name("RESULTS.md")
FIGURES = Path(__file__).with_name("figures")
PACKAGES = (
    "numpy",
    "scipy",
    "pysindy",
    "scikit-learn",
    "torch",
    "mlflow",
    "hydra-core",
)


# ---------------------------------------------------------------------------- data


def job_data(
    plant: Any,
    excitation: Any,
    protocol: str | Any = "holdout",
    seed: int = 0,
    noise: Any = None,
) -> JobData:
    """The records and split of one (plant, excitation, protocol, seed, noise) cell.

    ``plant`` and ``protocol`` may be registry names. The records come from the
    experiment's own :func:`~nlsysid.experiment.prepare_data` (no method is needed for
    the data), so they equal those of an ``nlsysid-run`` job with the same choices.
    """
    if isinstance(plant, str):
        plant = nlsysid.plants.get(plant)
    if isinstance(protocol, str):
        protocol = protocols.get(protocol)
    c = Components(plant, excitation, None, protocol, None, noise, int(seed))
    return prepare_data(c)


def split(
    plant: Any, excitation: Any, protocol: str | Any = "holdout", seed: int = 0
) -> protocols.Split:
    """The noise-free split of a cell (:func:`job_data`)."""
    return job_data(plant, excitation, protocol, seed).split


def fit_seed(seed: int) -> int:
    """The ``random_state`` an experiment job at ``seed`` gives its method (stream
    ``fit``)."""
    return fit_random_state(seed_streams(seed)["fit"])


def score_free_run(est: Any, jd: JobData) -> dict[str, Any]:
    """A fitted model's free run on ``jd``'s test record, scored against its noise-free
    twin: ``status`` (ok/diverged), ``rmse`` and ``fit`` (fit %; inf/-inf when diverged;
    with several outputs the aggregates of :data:`nlsysid.metrics.AGGREGATES`) and
    ``complexity``."""
    from nlsysid.metrics import evaluate

    sim = est.simulate(jd.split.test)
    sc = evaluate(
        jd.truth_test.y,
        sim.y,
        jd.split.test_mask,
        n_warmup=int(getattr(est, "n_warmup_", 0)),
    )
    ok = sim.meta.get("status", "ok") == "ok" and math.isfinite(sc["rmse"])
    return {
        "status": "ok" if ok else "diverged",
        "rmse": sc["rmse"] if ok else math.inf,
        "fit": sc["fit_percent"] if ok else -math.inf,
        "complexity": int(est.complexity()),
    }


# ---------------------------------------------------------------------------- time, load


def clock(
    fn: Callable[..., Any], *args: Any, **kwargs: Any
) -> tuple[Any, float, float]:
    """``fn(*args, **kwargs)``, its wall time and its CPU time (all threads) [s]."""
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - w0, time.process_time() - c0


def load() -> float:
    """The machine's 1-minute load average now."""
    return os.getloadavg()[0]


@dataclass
class Session:
    """A whole benchmark run: its start, wall time and the load before and after."""

    t0: float = field(default_factory=time.perf_counter)
    load0: float = field(default_factory=load)
    load1: float = math.nan
    total: float = math.nan

    def elapsed(self) -> float:
        """Wall seconds since the start."""
        return time.perf_counter() - self.t0

    def stop(self) -> Session:
        """Read the end: total wall seconds and the load average."""
        self.total, self.load1 = self.elapsed(), load()
        return self


# ---------------------------------------------------------------------------- output


def md_table(head: Sequence[str], rows: Iterable[str | Sequence[Any]]) -> list[str]:
    """A Markdown table: the header, its rule, then the rows (a row is a ready line or
    its cells)."""
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        lines.append(r if isinstance(r, str) else "| " + " | ".join(map(str, r)) + " |")
    return lines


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
    """Replace (or append) the section ``name`` of RESULTS.md.

    Each benchmark owns one section, delimited by ``<!-- BEGIN name -->`` /
    ``<!-- END name -->``; a rerun replaces only its own section.
    """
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
