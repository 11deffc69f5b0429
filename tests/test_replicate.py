"""Replication: tracked runs -> Tables 4-6, Figs. 2-13, REPORT.md (nlsysid.replication,
nlsysid-replicate).

The default suite builds a small MLflow store through the engine's ``run_one`` (one plant,
tiny method settings, quick horizons) and checks every table and figure file and the
report's verdicts; the slow test runs the real quick sweep (``replication/sweep.py``).
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pytest
import yaml

from nlsysid.plants import PAPER_PLANTS
from nlsysid.replication import claims, formatting, labels, paper, rules, stats
from nlsysid.replication import runs as store_runs
from nlsysid.replication.agreement import table56_verdicts
from nlsysid.replication.inputs import read_inputs

REPO = Path(__file__).resolve().parents[1]
PAPER_TXT = REPO.parent / "shared" / "paper" / "paper.txt"

# tiny but real settings: every method fits, in well under a second on the quick CSTR
TINY = {
    "ksindyc": ["method.n_coarse=3", "method.n_fine=0"],
    "sindyc": ["method.n_coarse=3", "method.n_fine=0"],
    "nl2sq": ["method.max_nfev=3"],
    "n3arx": [
        "method.epochs=3",
        "method.lag_grid=[1]",
        "method.width_grid=[4]",
        "method.patience=2",
    ],
}


# ---------------------------------------------------------------------------- the paper as data


def test_paper_tables_match_the_printed_text():
    """Every number of Tables 4-6 in paper_tables.yaml appears in the paper's text."""
    if not PAPER_TXT.is_file():
        pytest.skip("paper text not on this machine")
    text = PAPER_TXT.read_text()
    t4 = text[text.index("Table 4 Comparison of RMSE") :][:900]
    tabs = paper.tables()
    for exc in ("step", "prbs"):
        for p, by_m in tabs["table4"][exc].items():
            for m, v in by_m.items():
                printed = {f"{v:g}", f"{v}", f"{v:.4f}", f"{v:.5f}"}
                assert any(s in t4 for s in printed) or _sci(v) in t4, (exc, p, m, v)
    for name, header in (
        ("table5", "Table 5 System identification"),
        ("table6", "Table 6 System identification"),
    ):
        block = text[text.index(header) :][:1200]
        for p, row in tabs[name].items():
            assert f"{row['delta0']:g}" in block or str(row["delta0"]) in block, (
                name,
                p,
            )
            assert row["level"].capitalize() in block


def _sci(v: float) -> str:
    m, e = f"{v:e}".split("e")
    return f"{float(m):g}e{int(e)}"


def test_deviations_have_every_field():
    items = yaml.safe_load((REPO / "replication" / "deviations.yaml").read_text())
    ids = [d["id"] for d in items]
    assert len(ids) == len(set(ids)), "deviation ids repeat"
    for d in items:
        assert set(d) >= {"id", "topic", "paper", "ours", "why"}, d.get("id")
        assert all(str(d[k]).strip() for k in ("paper", "ours", "why")), d["id"]


# ---------------------------------------------------------------------------- rules


def test_seed_stats_counts_diverged_and_failed():
    s = stats.seed_stats(
        [1.0, 3.0, math.inf, math.nan], ["ok", "ok", "diverged", "failed"]
    )
    assert (s["n"], s["n_ok"], s["n_diverged"], s["n_failed"]) == (4, 2, 1, 1)
    assert s["mean"] == 2.0 and s["std"] == pytest.approx(math.sqrt(2.0))
    assert s["rank_value"] == math.inf  # a method that ever diverged ranks last
    assert stats.seed_stats([1.0, 2.0])["rank_value"] == 1.5
    assert "1/4 div." in stats.fmt_stat(s) and "1/4 failed" in stats.fmt_stat(s)
    assert (
        stats.fmt_stat(stats.seed_stats([math.inf], ["diverged"]))
        == "1 diverged (of 1)"
    )


def test_best_method_ranks_a_diverging_method_last():
    rows = []
    for seed in (0, 1):
        rows += [
            {
                "method": "ksindyc",
                "seed": seed,
                "test_rmse": 1e-6 if seed == 0 else math.inf,
                "status": "ok" if seed == 0 else "diverged",
            },
            {"method": "nl2sq", "seed": seed, "test_rmse": 1e-3, "status": "ok"},
            {"method": "n3arx", "seed": seed, "test_rmse": 1e-2, "status": "ok"},
            {
                "method": "sindyc",
                "seed": seed,
                "test_rmse": 1e-9,
                "status": "ok",
            },  # not a paper method
        ]
    best, wins = stats.best_method(pd.DataFrame(rows))
    assert best == "nl2sq"
    assert wins == {"ksindyc": 1, "n3arx": 0, "nl2sq": 1}


def test_universal_claims_need_every_cell():
    assert rules.judge_cells([True, True])[0] == "replicated"
    assert rules.judge_cells([True, None])[0] == "not testable"  # one cell unknown
    assert rules.judge_cells([False, None])[0] == "not replicated"
    assert rules.judge_cells([None, None])[0] == "not testable"
    assert rules.judge_cells([True, True, False], n_needed=2)[0] == "replicated"
    assert rules.judge_cells([True, False, False], n_needed=2)[0] == "not replicated"


def test_figure_numbers_follow_the_paper():
    assert labels.FIGURES[("three_tank", "step")] == 2
    assert labels.FIGURES[("cstr", "prbs")] == 5
    assert labels.FIGURES[("distillation", "prbs")] == 11
    assert labels.DELTA0_FIGURES == {"step": 12, "prbs": 13}


def test_latex_escapes_and_keeps_every_row():
    tex = formatting.to_latex(
        pd.DataFrame({"a_b": ["1 ± 2", "50 %"], "Δ0": ["x", "y"]}), "cap", "tab:x"
    )
    assert (
        r"a\_b" in tex and r"$\pm$" in tex and r"50 \%" in tex and r"$\Delta$0" in tex
    )
    assert tex.count(r"\\") == 3


def test_response_figure_has_units_legend_and_number():
    from nlsysid.replication import figures as V

    t = np.linspace(0.0, 10.0, 50)
    y = 1 - np.exp(-t)
    frame = pd.concat(
        [
            pd.DataFrame(
                {
                    "method": "ksindyc",
                    "t": t,
                    "y_true": y,
                    "y_pred": y * 1.01,
                    "status": "ok",
                    "test_rmse": 0.01,
                }
            ),
            pd.DataFrame(
                {
                    "method": "n3arx",
                    "t": t,
                    "y_true": y,
                    "y_pred": np.nan,
                    "status": "diverged",
                    "test_rmse": np.inf,
                }
            ),
        ]
    )
    fig = V.response_figure(
        frame,
        title="Fig. 4: test",
        output_label="T",
        output_unit="K",
        time_unit="min",
        labels=labels.METHOD_LABELS,
    )
    ax = fig.axes[0]
    assert ax.get_xlabel() == "time [min]" and ax.get_ylabel() == "T [K]"
    assert ax.get_title().startswith("Fig. 4")
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend[0].startswith("true") and any("kSINDYc" in s for s in legend)
    assert any("N3ARX" in s and "diverged" in s for s in legend)


def test_rmse_delta0_figure_draws_class_limits_on_a_log_axis():
    from nlsysid.replication import figures as V

    pts = pd.DataFrame(
        {
            "plant": ["cstr", "cstr", "bioreactor"],
            "method": ["ksindyc", "nl2sq", "ksindyc"],
            "delta0": [0.5, 0.5, 0.1],
            "rmse": [1e-3, np.inf, 1e-5],
            "rmse_std": [1e-4, 0.0, 0.0],
        }
    )
    fig = V.rmse_delta0_figure(pts, title="Fig. 12: x")
    ax = fig.axes[0]
    assert ax.get_yscale() == "log" and "Δ0" in ax.get_xlabel()
    xs = sorted(
        line.get_xdata()[0] for line in ax.get_lines() if line.get_linestyle() == "--"
    )
    assert xs == [0.3, 0.7]


# ---------------------------------------------------------------------------- a small real store


def _job(
    root: Path,
    plant: str,
    exc: str,
    method: str,
    protocol: str,
    extra: tuple[str, ...] = (),
) -> None:
    from hydra.utils import instantiate

    from nlsysid.config import compose
    from nlsysid.experiment import run_one

    cfg = compose(
        [
            f"plant={plant}",
            f"excitation={exc}",
            f"method={method}",
            f"protocol={protocol}",
            "seed=0",
            "quick=true",
            f"paths.log_dir={root}",
            f"task_name={protocol}_quick",
            "artifacts.figure=false",
            "plant.horizon=0.6",
            *TINY[method],
            *extra,
        ]
    )
    run_one(cfg, instantiate(cfg.tracking))


#: the methods the store runs under the realistic protocol (two: the suite's time)
REALISTIC_METHODS = ("ksindyc", "nl2sq")
#: the store's runs: 2 excitations x (4 methods x 2 protocols + 2 realistic) + 2
N_RUNS = 22


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> str:
    """CSTR × {step, PRBS} × the four methods × {paper, holdout}, seed 0, the same
    cells of kSINDYc and NL2SQ under the realistic protocol (30 dB), plus one data-size
    and one noise point, through the engine's run_one into SQLite."""
    root = tmp_path_factory.mktemp("store")
    for exc in ("step", "prbs"):
        for m in TINY:
            for pr in ("paper", "holdout"):
                _job(root, "cstr", exc, m, pr)
        for m in REALISTIC_METHODS:
            _job(root, "cstr", exc, m, "realistic")
    _job(
        root,
        "cstr",
        "prbs",
        "ksindyc",
        "holdout",
        ("protocol.train_fraction=0.5", "task_name=data_size_quick"),
    )
    _job(
        root,
        "cstr",
        "prbs",
        "ksindyc",
        "holdout",
        ("noise=snr30", "task_name=noise_quick"),
    )
    return f"sqlite:///{root}/mlflow.db"


@pytest.fixture(scope="module")
def built(store: str, tmp_path_factory: pytest.TempPathFactory) -> Path:
    from nlsysid.cli.replicate import main

    out = tmp_path_factory.mktemp("replication")
    assert main(["--tracking-uri", store, "--out", str(out), "--quick"]) == 0
    return out


def test_load_runs_reads_the_schema(store: str):
    runs = store_runs.load_runs(store, quick=True)
    assert len(runs) == N_RUNS
    assert set(runs["protocol"]) == set(labels.PROTOCOLS)
    # a realistic run's SNR is the one its records got (the protocol's, tag noise_snr_db)
    real = runs[runs["protocol"] == "realistic"]
    assert set(real["noise_snr"]) == {30.0} and set(real["method"]) == {
        *REALISTIC_METHODS
    }
    assert set(runs["method"]) == set(TINY)
    # in job order, whatever order the jobs finished in (a mean over seeds then sums
    # in one order in every rerun)
    in_key_order = runs.sort_values(list(store_runs.KEY), na_position="last")
    assert list(in_key_order.index) == list(runs.index)
    assert runs["config_key"].notna().all() and runs["code_version"].notna().all()
    # the step starts at the first sample: a constant training input (order 0)
    order = runs.groupby("excitation")["data_excitation_order"]
    assert order.max()["step"] == 0 and order.min()["prbs"] > 0
    assert set(runs["train_fraction"]) == {0.7, 1.0, 0.5}
    assert sorted(set(runs["noise_snr"]), key=float) == [30.0, math.inf]
    assert store_runs.load_runs(
        store, quick=False
    ).empty  # the quick flag separates the modes
    pred = store_runs.load_predictions(runs.iloc[0], store)
    assert {"t", "u", "y_true", "y_pred", "test"} <= set(pred.columns) and pred[
        "test"
    ].dtype == bool


TABLE_FILES = (
    "table4",
    "table4_holdout",
    "table4_realistic",
    "table5",
    "table6",
    "canm_search",
    "ksindyc_vs_sindyc",
    "data_size",
    "noise",
    "timing",
)


def test_every_table_is_written_in_three_formats(built: Path):
    td = built / "tables"
    for stem in TABLE_FILES:
        for ext in (".csv", ".md", ".tex"):
            assert (td / f"{stem}{ext}").stat().st_size > 0, f"{stem}{ext}"
        assert (td / f"{stem}.tex").read_text().startswith(r"\begin{table}")
    for stem in ("runs", "canm_cells", "canm_search_full"):
        assert (td / f"{stem}.csv").stat().st_size > 0


def test_table4_schema_and_paper_values(built: Path):
    t = pd.read_csv(built / "tables" / "table4.csv")
    assert list(t.columns[:4]) == ["protocol", "plant", "excitation", "method"]
    assert {
        "n",
        "n_ok",
        "n_diverged",
        "n_failed",
        "mean",
        "std",
        "rank_value",
        "paper_rmse",
        "ratio",
    } <= set(t.columns)
    assert set(t["method"]) == {"ksindyc", "n3arx", "nl2sq", "sindyc"}
    for r in t.itertuples():
        want = paper.rmse(r.plant, r.excitation, r.method)
        assert (math.isnan(r.paper_rmse) and want is None) or r.paper_rmse == want
    md = (built / "tables" / "table4.md").read_text()
    assert "kSINDYc ours" in md and "kSINDYc paper" in md and "SINDYc ours" in md
    # the realistic runs land in the realistic table only
    r = pd.read_csv(built / "tables" / "table4_realistic.csv")
    assert set(r["protocol"]) == {"realistic"} and set(r["method"]) == {
        *REALISTIC_METHODS
    }
    h = pd.read_csv(built / "tables" / "table4_holdout.csv")
    assert set(h["method"]) == set(TINY) and (h["n"] == 1).all()
    assert "u_nom" in md and "u_prbs" in md


def test_tables56_mark_every_cell(built: Path):
    for n, exc in ((5, "step"), (6, "prbs")):
        t = pd.read_csv(built / "tables" / f"table{n}.csv")
        assert list(t["plant"]) == list(PAPER_PLANTS)  # Δ0 for every plant, runs or not
        for col in (
            "op_agree",
            "delta0_agree",
            "level_agree",
            "best_agree",
            "best_agree_holdout",
            "best_agree_realistic",
        ):
            assert col in t.columns
        r = t[t["plant"] == "cstr"].iloc[0]
        assert r["delta0_paper"] == paper.tables()[f"table{n}"]["cstr"]["delta0"]
        assert r["best_paper_protocol"] in ("ksindyc", "n3arx", "nl2sq")
        md = (built / "tables" / f"table{n}.md").read_text()
        assert re.search(r"\b(agree|disagree)\b", md)


def test_ablation_tables_compare_on_the_same_seeds(built: Path):
    ds = pd.read_csv(built / "tables" / "data_size.csv")
    assert set(ds["train_fraction"]) == {0.5, 1.0} and set(ds["method"]) == {"ksindyc"}
    nz = pd.read_csv(built / "tables" / "noise.csv")
    assert set(nz["noise_snr"]) == {30.0, math.inf}
    assert set(nz["protocol"]) == {"holdout"}  # the realistic runs are no ablation


FIGURE_STEMS = (
    "fig04_cstr_step",
    "fig05_cstr_prbs",
    "fig12_rmse_delta0_step",
    "fig13_rmse_delta0_prbs",
    "fig12_rmse_delta0_step_holdout",
    "fig13_rmse_delta0_prbs_realistic",
    "canm_search",
    "data_size_holdout",
    "noise_holdout",
)


def test_figures_are_readable_images(built: Path):
    fd = built / "figures"
    for stem in FIGURE_STEMS:
        png, pdf = fd / f"{stem}.png", fd / f"{stem}.pdf"
        assert pdf.stat().st_size > 0 and pdf.read_bytes()[:4] == b"%PDF", stem
        img = mpimg.imread(png)
        assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 300, stem
        assert np.ptp(img[..., :3]) > 0.5, f"{stem} is blank"


def test_report_has_a_verdict_for_every_claim_and_cell(built: Path):
    text = (built / "REPORT.md").read_text()
    assert "QUICK MODE" in text
    for claim in claims.CLAIMS:
        v = claim(read_inputs(built))
        assert v.claim in text
        assert set(v.verdicts) == set(labels.PROTOCOLS)
        assert set(v.verdicts.values()) <= set(rules.VERDICTS)
    cells = table56_verdicts(read_inputs(built).table56)
    assert len(cells) == 2 * 5 * 4  # Tables 5 and 6: 5 rows of 4 cells
    for col in ("verdict (paper protocol)", "verdict (holdout)", "verdict (realistic)"):
        assert set(cells[col]) <= set(rules.VERDICTS)
    assert "### realistic protocol (records measured at 30 dB SNR)" in text
    assert "| paper protocol   | holdout" in text and "| realistic " in text
    assert "## Deviations from the paper" in text and "he_sign" in text
    assert "Remark 1" in text and "Remark 2" in text and "Remark 3" in text
    assert re.search(
        rf"\*\*Excitation\.\*\* In \d+ of {N_RUNS} runs .*excitation: step\)", text
    )
    head = json.loads((built / "metrics.json").read_text())
    assert head["quick"] is True and head["runs"] == N_RUNS
    for pr in labels.PROTOCOLS:
        assert {
            "op_agree",
            "delta0_agree",
            "level_agree",
            "best_agree",
            "claims_replicated",
        } <= set(head[pr])


def test_report_stage_alone_rebuilds_from_tables(built: Path, tmp_path: Path):
    from nlsysid.cli.replicate import main

    metrics = tmp_path / "m.json"
    assert (
        main(["report", "--out", str(built), "--metrics", str(metrics), "--quick"]) == 0
    )
    assert json.loads(metrics.read_text())["runs"] == N_RUNS


def test_cli_says_when_there_is_no_store(tmp_path: Path):
    from nlsysid.cli.replicate import main

    absent = tmp_path / "absent.db"
    with pytest.raises(SystemExit, match="no MLflow store"):
        main(
            ["tables", "--tracking-uri", f"sqlite:///{absent}", "--out", str(tmp_path)]
        )
    assert not absent.exists()  # reading never creates (and migrates) a store


def test_cli_says_when_the_store_has_no_runs_of_the_mode(store: str, tmp_path: Path):
    from nlsysid.cli.replicate import main

    with pytest.raises(SystemExit, match="no full runs"):
        main(["tables", "--tracking-uri", store, "--out", str(tmp_path)])


# ---------------------------------------------------------------------------- the real quick sweep


@pytest.mark.slow
def test_quick_pipeline_end_to_end(tmp_path: Path):
    """replication/sweep.py in quick mode (the engine's experiments, one seed) and
    nlsysid-replicate: every paper table and Figs. 2-13 exist."""
    params = tmp_path / "params.yaml"
    params.write_text(
        yaml.safe_dump(
            {
                "replication": {
                    "quick": True,
                    "seeds": [0],
                    "ablation_seeds": [0],
                    "experiments": ["paper", "holdout"],
                    "n_jobs": 2,
                    "store": str(tmp_path / "store"),
                    "run_figures": False,
                }
            }
        )
    )
    subprocess.run(
        [
            sys.executable,
            str(REPO / "replication" / "sweep.py"),
            "--params",
            str(params),
        ],
        check=True,
        cwd=REPO,
    )
    from nlsysid.cli.replicate import main

    out = tmp_path / "out"
    assert (
        main(
            [
                "--tracking-uri",
                f"sqlite:///{tmp_path}/store/mlflow.db",
                "--out",
                str(out),
                "--quick",
            ]
        )
        == 0
    )
    for n in range(2, 12):
        assert list((out / "figures").glob(f"fig{n:02d}_*.png")), n
    for n in (12, 13):
        assert list((out / "figures").glob(f"fig{n}_*.png")), n
    t5 = pd.read_csv(out / "tables" / "table5.csv")
    assert len(t5) == 5
