"""REPORT.md: the verdicts, tables and figures of the replication in one page.

The page is ``report_template.md`` (package data: the prose and the section layout) with
its placeholders filled from the written tables (:mod:`~nlsysid.replication.inputs`),
the claims (:mod:`~nlsysid.replication.claims`), the Tables 5-6 verdicts
(:mod:`~nlsysid.replication.agreement`), the studies' committed results and
``deviations.yaml``. Nothing here fits or tunes anything.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from functools import cache
from importlib.resources import files
from pathlib import Path
from string import Template
from typing import Any

import numpy as np
import pandas as pd
import yaml

from nlsysid.replication.agreement import (
    CELL_NAMES,
    OP_RTOL,
    table56_rows,
    table56_verdicts,
)
from nlsysid.replication.claims import CLAIMS
from nlsysid.replication.formatting import markdown
from nlsysid.replication.inputs import Inputs
from nlsysid.replication.labels import (
    NOISY_PROTOCOLS,
    PROTOCOLS,
    protocol_suffix,
    protocol_title,
    snr_label,
)
from nlsysid.replication.mimo import section as mimo_section
from nlsysid.replication.regimes import regime_section
from nlsysid.replication.rerun import RTOL as RERUN_RTOL
from nlsysid.replication.rules import FIT_OK, VERDICTS, Verdict
from nlsysid.replication.stats import default_snr, fmt_stat, main_runs
from nlsysid.replication.tables import (
    ablation_wide,
    fraction_label,
    table4_wide,
    table56_wide,
)
from nlsysid.resources import deviations_file

#: the page's layout and prose (package data beside this module)
TEMPLATE = "report_template.md"
QUICK_BANNER = (
    "> **QUICK MODE**: short horizons and one seed. These numbers check that the "
    "pipeline runs; they are not the replication.\n"
)


def deviations(path: Path | None = None) -> pd.DataFrame:
    """``replication/deviations.yaml`` (package data, or ``path``) as a frame (id, topic,
    paper, ours, why)."""
    path = deviations_file() if path is None else path
    if not path.is_file():
        return pd.DataFrame()
    items = yaml.safe_load(path.read_text()) or []
    return pd.DataFrame(items, columns=["id", "topic", "paper", "ours", "why"])


def study_section(folder: Path, missing: str) -> str:
    """A study's committed results (``replication/<folder>``): its Markdown tables
    (headings demoted), else its JSON files rendered as tables; its figures; links to
    its JSON. ``missing`` is said when the study has written nothing."""
    files = sorted(folder.glob("*.json")) if folder.is_dir() else []
    tables = sorted(folder.glob("*.md")) if folder.is_dir() else []
    if not files and not tables:
        return f"_{missing} (replication/{folder.name}/)._\n"
    parts = []
    for table in tables:
        parts.append(
            re.sub(
                r"^(#+) ",
                lambda m: "#" * (len(m.group(1)) + 2) + " ",
                table.read_text(),
                flags=re.M,
            )
        )
    if not tables:
        for f in files:
            try:
                data = json.loads(f.read_text())
            except json.JSONDecodeError as err:
                parts.append(f"`{f.name}`: unreadable ({err})\n")
                continue
            parts.append(f"From `{folder.name}/{f.name}`:\n")
            parts.append(_json_tables(data))
    for png in sorted(folder.glob("*.png")):
        parts.append(f"![{png.stem}]({folder.name}/{png.name})\n")
    if files:
        parts.append(
            "Numbers: "
            + ", ".join(f"[`{f.name}`]({folder.name}/{f.name})" for f in files)
            + "\n"
        )
    return "\n".join(parts)


def cascaded_tanks_section(folder: Path) -> str:
    """The Cascaded Tanks study (measured data), when it has written its results."""
    return study_section(folder, "The Cascaded Tanks study has not written its results")


def crosscheck_section(folder: Path) -> str:
    """The simulator cross-check against DaISy 98-002 (``nlsysid-crosscheck``)."""
    return study_section(
        folder, "The simulator cross-check (`nlsysid-crosscheck`) has not run"
    )


def _json_tables(data: Any) -> str:
    if isinstance(data, list) and data and all(isinstance(x, dict) for x in data):
        return markdown(pd.json_normalize(data))
    if isinstance(data, dict):
        scalars = {k: v for k, v in data.items() if not isinstance(v, dict | list)}
        out = (
            [
                markdown(
                    pd.DataFrame([{"key": k, "value": v} for k, v in scalars.items()])
                )
            ]
            if scalars
            else []
        )
        for k, v in data.items():
            if isinstance(v, dict | list):
                out.append(f"*{k}*\n\n" + _json_tables(v))
        return "\n".join(out)
    if isinstance(data, list):
        return "```\n" + json.dumps(data, indent=1)[:4000] + "\n```\n"
    return f"`{data}`\n"


def headline(
    inp: Inputs,
    verdicts: Sequence[Verdict],
    cells: pd.DataFrame,
    rows: pd.DataFrame,
    quick: bool,
) -> dict[str, Any]:
    """The numbers ``dvc metrics show`` prints."""
    runs = inp.runs
    out: dict[str, Any] = {
        "quick": bool(quick),
        "runs": len(runs),
        "runs_diverged": int((runs["status"] == "diverged").sum()) if len(runs) else 0,
        "runs_failed": int((runs["status"] == "failed").sum()) if len(runs) else 0,
    }
    for pr in PROTOCOLS:
        col = f"verdict ({protocol_title(pr)})"
        d: dict[str, Any] = {}
        for key, name in CELL_NAMES:
            sub = cells[cells["cell"] == name] if len(cells) else cells
            d[key] = (
                int((sub[col] == "replicated").sum()) if col in sub and len(sub) else 0
            )
        d["cells"] = int(len(cells) // max(1, len(CELL_NAMES))) if len(cells) else 0
        d["rows_replicated"] = (
            int((rows[f"row verdict ({pr})"] == "replicated").sum())
            if f"row verdict ({pr})" in rows
            else 0
        )
        for name in VERDICTS:
            d[f"claims_{name.replace(' ', '_')}"] = sum(
                v.verdicts.get(pr) == name for v in verdicts
            )
        t4 = inp.table4.get(pr, pd.DataFrame())
        if len(t4):
            r = t4["ratio"].to_numpy(dtype=float)
            r = r[np.isfinite(r) & (r > 0)]
            d["table4_median_abs_log10_ratio"] = (
                float(np.median(np.abs(np.log10(r)))) if r.size else None
            )
        out[pr] = d
    return out


def render(
    inp: Inputs, *, store: str, quick: bool, out: Path
) -> tuple[str, dict[str, Any]]:
    """REPORT.md's text (``report_template.md`` filled in) and the headline metrics.

    ``out`` is the replication folder: the Cascaded Tanks and cross-check results are
    read from ``out/cascaded_tanks`` and ``out/crosscheck``; a section whose inputs are
    absent says so.
    """
    verdicts = [c(inp) for c in CLAIMS]
    cells = table56_verdicts(inp.table56)
    rows = table56_rows(inp.table56)
    runs = inp.runs
    text = _template().substitute(
        quick_banner=QUICK_BANNER + "\n" if quick else "",
        provenance="\n".join(_provenance(runs, store)),
        glance=markdown(_glance(verdicts)),
        table56_rows=markdown(rows),
        fit_ok=f"{FIT_OK:g}",
        op_rtol=f"{OP_RTOL:.0%}",
        excitation_note=_excitation_note(runs),
        tables56="\n".join(_tables56(inp.table56)),
        table56_cells=markdown(cells),
        claims="\n".join(_claims(verdicts)),
        table4="\n".join(_table4(inp.table4, runs)),
        figures=_figures_md(inp.figures, out),
        canm_search=markdown(_search_view(inp.extras["canm_search"])),
        regime_search=regime_section(inp.extras["regime_search"]),
        rerun_rtol=f"{RERUN_RTOL:g}",
        ksindyc_vs_sindyc=markdown(_kvs_view(inp.extras["ksindyc_vs_sindyc"])),
        data_size=markdown(
            ablation_wide(inp.extras["data_size"], "train_fraction", fraction_label)
        ),
        noise=markdown(ablation_wide(inp.extras["noise"], "noise_snr", snr_label)),
        timing=markdown(inp.extras["timing"]),
        mismatch=markdown(inp.extras["mismatch"]),
        mimo=mimo_section(inp.extras["mimo"], inp.extras["mimo_delta0"]),
        cascaded_tanks=cascaded_tanks_section(out / "cascaded_tanks"),
        crosscheck=crosscheck_section(out / "crosscheck"),
        deviations=markdown(deviations()),
    )
    return text, headline(inp, verdicts, cells, rows, quick)


@cache
def _template() -> Template:
    return Template(
        files("nlsysid.replication").joinpath(TEMPLATE).read_text(encoding="utf-8")
    )


def _provenance(runs: pd.DataFrame, store: str) -> list[str]:
    lines = [f"* Store: `{store}`; {len(runs)} runs " + _run_counts(runs)]
    if len(runs):
        cv = sorted(set(runs["code_version"].dropna().astype(str)))
        lines.append(
            f"* Code version(s) of the runs: {', '.join(f'`{c}`' for c in cv) or 'unknown'}"
        )
        lines.append(
            "* Seeds: "
            + "; ".join(f"{protocol_title(pr)} {_seeds(runs, pr)}" for pr in PROTOCOLS)
        )
    return lines


def _glance(verdicts: Sequence[Verdict]) -> pd.DataFrame:
    return pd.DataFrame(
        [
            {
                "claim": v.claim,
                "source": v.source,
                **{protocol_title(pr): v.verdicts.get(pr, "—") for pr in PROTOCOLS},
            }
            for v in verdicts
        ]
    )


def _tables56(table56: dict[str, pd.DataFrame]) -> list[str]:
    parts = []
    for exc, n in (("step", 5), ("prbs", 6)):
        parts.append(
            f"### Table {n} (u_{'nom' if exc == 'step' else 'prbs'}): ours beside the paper's\n"
        )
        t = table56[exc]
        parts.append(markdown(table56_wide(t)) if len(t) else "_no data_\n")
    return parts


def _claims(verdicts: Sequence[Verdict]) -> list[str]:
    parts = []
    for i, v in enumerate(verdicts, 1):
        parts.append(f"### {i}. {v.claim} ({v.source})\n")
        parts.append(f"*Rule:* {v.rule}\n")
        for pr in PROTOCOLS:
            parts.append(
                f"* **{pr} protocol: {v.verdicts.get(pr, '—')}** — {v.why.get(pr, '')}"
            )
        parts.append("")
        if v.evidence is not None and len(v.evidence):
            parts.append(markdown(v.evidence))
    return parts


def _table4(table4: dict[str, pd.DataFrame], runs: pd.DataFrame) -> list[str]:
    parts = []
    for pr in PROTOCOLS:
        t = table4[pr]
        parts.append(f"### {pr} protocol{_noise_text(runs, pr)}\n")
        parts.append(markdown(table4_wide(t)) if len(t) else "_no data_\n")
    return parts


def _noise_text(runs: pd.DataFrame, pr: str) -> str:
    """`` (measured at 30 dB SNR)`` for a protocol with its own noise, else nothing."""
    if pr not in NOISY_PROTOCOLS or runs.empty:
        return ""
    snr = default_snr(runs, pr)
    return "" if not np.isfinite(snr) else f" (records measured at {snr:g} dB SNR)"


def _run_counts(runs: pd.DataFrame) -> str:
    if runs.empty:
        return ""
    c = runs.groupby(["experiment", "status"]).size().unstack(fill_value=0)
    return (
        "("
        + "; ".join(
            f"{e}: " + ", ".join(f"{k} {s}" for s, k in r.items() if k)
            for e, r in c.iterrows()
        )
        + ")."
    )


def _excitation_note(runs: pd.DataFrame) -> str:
    """Which training records have a constant input (excitation order 0), from the runs."""
    col = "data_excitation_order"
    if runs.empty or col not in runs or runs[col].isna().all():
        return ""
    known = runs.dropna(subset=[col])
    flat = known[known[col] == 0]
    if flat.empty:
        return (
            f"* **Excitation.** The training input of every run with a recorded order "
            f"({len(known)}) is persistently exciting (order >= "
            f"{int(known[col].min())}, `data/excitation_order`).\n"
        )
    kinds = sorted(set(flat["excitation"].astype(str)))
    why = (
        " The paper's step starts at the first sample, so its records never change "
        "the input."
        if "step" in kinds
        else ""
    )
    return (
        f"* **Excitation.** In {len(flat)} of {len(known)} runs the training input is "
        f"constant (excitation order 0, `data/excitation_order`; excitation: "
        f"{', '.join(kinds)}).{why} A black-box model (kSINDYc, SINDYc, "
        "N3ARX, ARX) cannot learn from such a record how the output depends on the "
        "input, so under the holdout and realistic protocols, whose test step goes to "
        "another level, "
        "its prediction is an extrapolation the data do not support; NL2SQ carries "
        "that dependence in the plant's balances. Under the paper protocol the test "
        "samples share the training input.\n"
    )


def _seeds(runs: pd.DataFrame, pr: str) -> str:
    s = (
        sorted({int(v) for v in main_runs(runs, pr)["seed"].dropna()})
        if len(runs)
        else []
    )
    return ", ".join(map(str, s)) or "none"


def _figures_md(figs: list[Path], out: Path) -> str:
    """The paper's figures first (Figs. 2-13, by number), then the extra ones."""
    if not figs:
        return "_no figures_\n"

    def key(f: Path) -> tuple[int, str]:
        m = re.match(r"fig(\d+)_", f.name)
        return (int(m.group(1)) if m else 99, f.name)

    lines = []
    for f in sorted(figs, key=key):
        m = re.match(r"fig(\d+)_", f.name)
        cap = f"Paper Fig. {int(m.group(1))}" if m else "Beyond the paper"
        cap += next(
            (
                f" ({pr} protocol)"
                for pr in PROTOCOLS
                if protocol_suffix(pr) and f.stem.endswith(protocol_suffix(pr))
            ),
            "",
        )
        lines.append(
            f"**{cap}: `{f.stem}`** ([PDF](figures/{f.stem}.pdf))\n\n![{f.stem}](figures/{f.name})\n"
        )
    return "\n".join(lines)


def _search_view(s: pd.DataFrame) -> pd.DataFrame:
    if s.empty:
        return s
    cols = [
        "plant",
        "excitation",
        "paper_delta0",
        "paper_level",
        "default_delta0",
        "default_level",
        "n_readings",
        "n_value_match",
        "n_class_match",
        "closest_reading",
        "closest_delta0",
    ]
    return s[[c for c in cols if c in s.columns]]


def _kvs_view(k: pd.DataFrame) -> pd.DataFrame:
    if k.empty:
        return k
    rows = []
    for _, r in k.iterrows():
        rows.append(
            {
                "protocol": r["protocol"],
                "plant": r["plant"],
                "excitation": r["excitation"],
                "kSINDYc terms": f"{r['ksindyc_terms']:.3g}",
                "SINDYc terms": f"{r['sindyc_terms']:.3g}",
                "kSINDYc RMSE": fmt_stat(
                    {
                        "n": r["ksindyc_n"],
                        "n_ok": r["ksindyc_n"] - r["ksindyc_n_bad"],
                        "n_diverged": r["ksindyc_n_bad"],
                        "mean": r["ksindyc_rmse"],
                        "std": r["ksindyc_rmse_std"],
                    }
                ),
                "SINDYc RMSE": fmt_stat(
                    {
                        "n": r["sindyc_n"],
                        "n_ok": r["sindyc_n"] - r["sindyc_n_bad"],
                        "n_diverged": r["sindyc_n_bad"],
                        "mean": r["sindyc_rmse"],
                        "std": r["sindyc_rmse_std"],
                    }
                ),
                "kSINDYc fit s": f"{r['ksindyc_fit_s']:.3g}",
                "SINDYc fit s": f"{r['sindyc_fit_s']:.3g}",
            }
        )
    return pd.DataFrame(rows)
