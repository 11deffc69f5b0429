"""The notebooks: jupytext pairs with stripped outputs, each executed top to bottom.

Each ``notebooks/*.ipynb`` is executed with nbclient on a kernel spec written into a
temporary ``JUPYTER_PATH`` that runs this interpreter (the venv's python), with the
small-settings switch ``NLSYSID_NOTEBOOK_QUICK=1``. The Cascaded Tanks notebook is skipped
(with the reason) when the shared data are absent.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
jupytext = pytest.importorskip("jupytext")

from nlsysid import io  # noqa: E402

NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"
SCRIPTS = sorted(NOTEBOOK_DIR.glob("*.py"))
#: the notebooks that run whole studies: .ci/run runs them apart (-m e2e)
LONG = {"04-cascaded-tanks", "05-mimo"}
KERNEL = "nlsysid-test-python"
#: notebooks that need the shared Cascaded Tanks data
NEEDS_DATA = {"04-cascaded-tanks"}


def test_there_are_notebooks():
    names = {p.stem for p in SCRIPTS}
    assert {
        "01-quickstart",
        "02-canm-explained",
        "03-identify-from-csv",
        "04-cascaded-tanks",
        "05-mimo",
    } <= names


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_pair_is_in_sync_and_stripped(script):
    ipynb = script.with_suffix(".ipynb")
    assert ipynb.is_file(), (
        f"{ipynb.name} missing: run jupytext --to ipynb {script.name}"
    )
    nb = nbformat.read(ipynb, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [], f"{ipynb.name}: stored outputs (strip them)"
            assert cell.execution_count is None, (
                f"{ipynb.name}: execution counts stored"
            )
    paired = jupytext.read(script)
    got = [(c.cell_type, c.source) for c in nb.cells]
    want = [(c.cell_type, c.source) for c in paired.cells]
    assert got == want, f"{ipynb.name} differs from {script.name}: rerun jupytext"


@pytest.fixture(scope="module")
def kernel_name(tmp_path_factory):
    """A kernel spec running this interpreter, found through JUPYTER_PATH."""
    pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    root = tmp_path_factory.mktemp("jupyter")
    spec = root / "kernels" / KERNEL
    spec.mkdir(parents=True)
    (spec / "kernel.json").write_text(
        json.dumps(
            {
                "argv": [
                    sys.executable,
                    "-m",
                    "ipykernel_launcher",
                    "-f",
                    "{connection_file}",
                ],
                "display_name": "nlsysid tests",
                "language": "python",
            }
        )
    )
    old = os.environ.get("JUPYTER_PATH")
    os.environ["JUPYTER_PATH"] = str(root) + (os.pathsep + old if old else "")
    yield KERNEL
    if old is None:
        os.environ.pop("JUPYTER_PATH", None)
    else:
        os.environ["JUPYTER_PATH"] = old


@pytest.mark.notebooks
@pytest.mark.parametrize(
    "script",
    [pytest.param(p, marks=pytest.mark.e2e) if p.stem in LONG else p for p in SCRIPTS],
    ids=lambda p: p.stem,
)
def test_notebook_runs_top_to_bottom(script, kernel_name, tmp_path, monkeypatch):
    from nbclient import NotebookClient

    if script.stem in NEEDS_DATA:
        try:
            io.cascaded_tanks_csv()
        except io.DataUnavailableError as err:
            pytest.skip(f"{script.stem} needs the shared Cascaded Tanks data: {err}")
    monkeypatch.setenv("NLSYSID_NOTEBOOK_QUICK", "1")
    monkeypatch.setenv(io.CACHE_ENV, str(tmp_path / "cache"))
    nb = nbformat.read(script.with_suffix(".ipynb"), as_version=4)
    client = NotebookClient(
        nb,
        kernel_name=kernel_name,
        timeout=600,
        resources={"metadata": {"path": str(tmp_path)}},
    )
    client.execute()
    text = "\n".join(
        o.get("text", "")
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.outputs
        if o.get("output_type") == "stream"
    )
    assert "SKIPPED" not in text
    images = [
        o
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.outputs
        if "image/png" in o.get("data", {})
    ]
    assert images, f"{script.stem} shows no figure"
