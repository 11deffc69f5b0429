"""Tables as text: cells with 4 significant figures, Markdown, booktabs LaTeX, and the
three files (CSV, Markdown, LaTeX) of every written table."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from nlsysid.replication.stats import fmt_num

_TEX_ESCAPE = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "±": r"$\pm$",
    "Δ": r"$\Delta$",
    "→": r"$\to$",
    "—": "--",
    "°": r"$^\circ$",
    "∞": r"$\infty$",
}


def _tex(s: Any) -> str:
    return "".join(_TEX_ESCAPE.get(ch, ch) for ch in str(s))


def to_latex(frame: pd.DataFrame, caption: str = "", label: str = "") -> str:
    """A booktabs ``table`` of ``frame`` as it is (cells already formatted)."""
    cols = list(frame.columns)
    lines = [
        r"\begin{table}[ht]",
        r"\centering\small",
        rf"\caption{{{_tex(caption)}}}" if caption else "",
        rf"\label{{{label}}}" if label else "",
        r"\begin{tabular}{" + "l" * max(1, len(cols)) + "}",
        r"\toprule",
        " & ".join(_tex(c) for c in cols) + r" \\",
        r"\midrule",
    ]
    lines += [
        " & ".join(_tex(cell_text(v)) for v in row) + r" \\"
        for row in frame.itertuples(index=False)
    ]
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}", ""]
    return "\n".join(line for line in lines if line)


def cell_text(v: Any) -> str:
    """One table cell as text: floats with 4 significant figures, None as a dash."""
    if isinstance(v, bool | np.bool_):
        return str(bool(v))
    if isinstance(v, float | np.floating):
        return fmt_num(float(v))
    if v is None or v is pd.NA:
        return "—"
    return str(v)


def formatted(frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` with every cell as text (:func:`cell_text`)."""
    return frame.map(cell_text) if len(frame) else frame


def markdown(frame: pd.DataFrame | None) -> str:
    """``frame`` as a Markdown table (cells as :func:`cell_text`); ``_no data_`` if empty."""
    if frame is None or frame.empty:
        return "_no data_\n"
    return formatted(frame).to_markdown(index=False) + "\n"


def write_table(
    frame: pd.DataFrame,
    out_dir: Path,
    stem: str,
    *,
    wide: pd.DataFrame | None = None,
    caption: str = "",
) -> list[Path]:
    """``<stem>.csv`` (``frame``, full precision), ``<stem>.md`` and ``<stem>.tex``
    (``wide`` if given, else ``frame``; 4 significant figures)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    show = formatted(frame if wide is None else wide)
    paths = [out_dir / f"{stem}{ext}" for ext in (".csv", ".md", ".tex")]
    frame.to_csv(paths[0], index=False)
    body = (
        show.to_markdown(index=False)
        if len(show)
        else "_no tracked runs for this table_"
    )
    paths[1].write_text((f"**{caption}**\n\n" if caption else "") + body + "\n")
    paths[2].write_text(to_latex(show, caption, f"tab:{stem}"))
    return paths
