"""Two reruns compared: RMSEs bit for bit and within the tolerance, and the verdicts."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
import pytest

from nlsysid.replication import rerun

REPORT = """# Report

## Verdicts at a glance

| claim | source | paper protocol | holdout |
|---|---|---|---|
| Remark 1: N3ARX has the longest computation time | Remark 1 | not replicated | replicated |
| Remark 3: kSINDYc is computationally attractive | Remark 3 | not replicated | not replicated |

Tables 5-6, one verdict per row:

| table | process | row verdict (paper) | row verdict (holdout) |
|---|---|---|---|
| Table 5 | CSTR | not replicated | replicated |

## How verdicts are decided
"""


def runs(rmse=(0.5, math.inf, 0.25), status=("ok", "diverged", "ok")) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "quick": False,
            "plant": ["cstr", "cstr", "three_tank"],
            "excitation": "prbs",
            "method": ["sindyc", "ksindyc", "nl2sq"],
            "protocol": "holdout",
            "seed": 0,
            "train_fraction": 1.0,
            "noise_snr": [30.0, 30.0, math.inf],
            "mismatch": float("nan"),  # as read back from runs.csv
            "status": list(status),
            "test_rmse": list(rmse),
        }
    )


def folder(tmp: Path, name: str, frame: pd.DataFrame, report: str = REPORT) -> Path:
    d = tmp / name
    (d / "tables").mkdir(parents=True)
    frame.to_csv(d / "tables" / "runs.csv", index=False)
    (d / "REPORT.md").write_text(report)
    return d


def test_a_rerun_equal_bit_for_bit_passes(tmp_path, capsys):
    a, b = folder(tmp_path, "a", runs()), folder(tmp_path, "b", runs())
    assert rerun.main([str(a), str(b)]) == 0
    out = capsys.readouterr().out
    assert "identical: 3" in out and "verdicts that differ: 0" in out


def test_last_bits_within_the_tolerance_pass_and_beyond_it_fail(tmp_path):
    near = runs(rmse=(0.5 * (1 + 5e-4), math.inf, 0.25))
    jobs = rerun.compare_runs(runs(), near)
    assert sorted(jobs["class"]) == ["identical", "identical", "within tolerance"]
    far = runs(rmse=(0.5 * (1 + 1e-2), math.inf, 0.25))
    a, b = folder(tmp_path, "a", runs()), folder(tmp_path, "b", far)
    assert rerun.main([str(a), str(b)]) == 1


def test_a_status_change_or_a_missing_job_is_a_difference():
    flipped = runs(status=("ok", "ok", "ok"))
    assert "status differs" in set(rerun.compare_runs(runs(), flipped)["class"])
    short = runs().iloc[:2]
    assert set(rerun.compare_runs(runs(), short)["class"]) >= {"only in A"}


def test_a_verdict_that_moved_is_named(tmp_path):
    moved = REPORT.replace(
        "| Remark 1 | not replicated | replicated |",
        "| Remark 1 | not replicated | not replicated |",
    )
    d = rerun.compare_verdicts(REPORT, moved)
    assert d.to_dict("records") == [
        {
            "row": "Remark 1: N3ARX has the longest computation time / Remark 1",
            "column": "holdout",
            "A": "replicated",
            "B": "not replicated",
        }
    ]
    a, b = folder(tmp_path, "a", runs()), folder(tmp_path, "b", runs(), moved)
    assert rerun.main([str(a), str(b)]) == 1


def test_a_folder_without_its_runs_is_refused_in_one_line(tmp_path):
    a = folder(tmp_path, "a", runs())
    with pytest.raises(SystemExit):
        rerun.main([str(a), str(tmp_path / "nothing")])


def test_the_committed_report_has_a_glance_table():
    report = Path(__file__).parents[1] / "replication" / "REPORT.md"
    v = rerun.glance_verdicts(report.read_text())
    assert v["row"].nunique() >= 10 and "holdout" in set(v["column"])


def test_every_table_of_the_glance_section_is_compared():
    moved = REPORT.replace(
        "| Table 5 | CSTR | not replicated | replicated |",
        "| Table 5 | CSTR | not replicated | not replicated |",
    )
    d = rerun.compare_verdicts(REPORT, moved)
    assert list(d["row"]) == ["Table 5 / CSTR"]
    assert list(d["column"]) == ["row verdict (holdout)"]
