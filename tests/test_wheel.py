"""The package as a user installs it: a built wheel (not an editable install) in a fresh
virtual environment, its commands run from an empty directory.

The new environment gets the dependencies from the one running the tests through a
``.pth`` file naming its site-packages: a folder added that way has its own ``.pth`` files
left unprocessed, so the editable install there is not seen and ``nlsysid`` resolves to
the wheel (asserted). The wheel is built from a copy of the sources, so the build's
scratch folders stay out of the checkout.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("setuptools")

REPO = Path(__file__).resolve().parents[1]
TIMEOUT = 300


def _run(cmd: list[str], cwd: Path, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(
        cmd, cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT, **kw
    )


def _sources(dest: Path) -> Path:
    """The files a wheel is built from, copied (links kept: ``src/nlsysid/conf`` and
    ``src/nlsysid/_replication`` point into ``conf/`` and ``replication/``)."""
    skip = shutil.ignore_patterns("__pycache__", "*.egg-info", "*.pyc")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / name, dest / name)
    shutil.copytree(REPO / "src", dest / "src", symlinks=True, ignore=skip)
    shutil.copytree(REPO / "conf", dest / "conf", ignore=skip)
    (dest / "replication").mkdir()
    for name in ("paper_tables.yaml", "deviations.yaml"):
        shutil.copy2(REPO / "replication" / name, dest / "replication" / name)
    # a developer's own settings must stay out of the wheel
    (dest / "conf" / "local" / "default.yaml").write_text("seed: 7\n")
    return dest


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """``(wheel, venv, env, results)``: the wheel, the environment it is installed in,
    the environment variables to run it with, and the commands' results."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = _sources(tmp_path_factory.mktemp("sources"))
    build = _run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            ".",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp / "dist"),
        ],
        src,
    )
    assert build.returncode == 0, build.stderr[-3000:]
    (wheel,) = (tmp / "dist").glob("nlsysid-*.whl")
    venv = tmp / "venv"
    made = _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp)
    assert made.returncode == 0, made.stderr[-3000:]
    python = venv / "bin" / "python"
    purelib = _run(
        [
            str(python),
            "-c",
            "import sysconfig; print(sysconfig.get_paths()['purelib'])",
        ],
        tmp,
    ).stdout.strip()
    ours = {sysconfig.get_paths()[k] for k in ("purelib", "platlib")}
    Path(purelib, "_nlsysid_test_deps.pth").write_text("\n".join(sorted(ours)) + "\n")
    pip = [sys.executable, "-m", "pip", "--python", str(python), "install"]
    inst = _run([*pip, "--no-deps", "-q", str(wheel)], tmp)
    assert inst.returncode == 0, inst.stderr[-3000:]

    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["MPLBACKEND"] = "Agg"
    return wheel, venv, env, tmp_path_factory.mktemp("empty")


@pytest.fixture(scope="module")
def ran(installed):
    """``{command: (exit status, output)}`` of the commands run from the empty folder,
    at once (most of their time is imports, not computing)."""
    _, venv, env, empty = installed
    commands = {
        "run": [str(venv / "bin" / "nlsysid-run"), "quick=true", "tracking=none"],
        "canm": [str(venv / "bin" / "nlsysid-canm")],
    }
    procs = {
        k: subprocess.Popen(
            cmd, cwd=empty, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT
        )
        for k, cmd in commands.items()
    }
    results = {}
    for k, proc in procs.items():
        out, _ = proc.communicate(timeout=TIMEOUT)
        results[k] = (proc.returncode, out.decode(errors="replace"))
    return results


def test_the_wheel_carries_the_config_tree_and_the_paper_tables(installed):
    wheel = installed[0]
    names = set(zipfile.ZipFile(wheel).namelist())
    conf = {
        f"nlsysid/conf/{p.relative_to(REPO / 'conf').as_posix()}"
        for p in (REPO / "conf").rglob("*.yaml")
        if p.parent.name != "local"
    }
    assert "nlsysid/conf/config.yaml" in conf
    assert conf <= names, sorted(conf - names)
    assert {
        "nlsysid/_replication/paper_tables.yaml",
        "nlsysid/_replication/deviations.yaml",
        "nlsysid/replication/report_template.md",
        "nlsysid/replication/claims.yaml",
        "hydra_plugins/nlsysid_sweeper/nlsysid_sweeper.py",
    } <= names
    assert not [n for n in names if n.startswith("nlsysid/conf/local/")]


def test_the_installed_package_is_the_wheel_and_finds_its_files(installed):
    _, venv, env, empty = installed
    probe = (
        "import json, nlsysid, hydra_plugins.nlsysid_sweeper.nlsysid_sweeper as s\n"
        "from nlsysid import resources\n"
        "from nlsysid.experiment import code_version\n"
        "print(json.dumps([nlsysid.__file__, s.__file__, str(resources.conf_dir()),\n"
        "    str(resources.paper_tables_file()), str(resources.checkout_root()),\n"
        "    code_version(), nlsysid.__version__]))"
    )
    out = _run([str(venv / "bin" / "python"), "-c", probe], empty, env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    import json

    pkg, sweeper, conf, tables, root, version, pkg_version = json.loads(out.stdout)
    for path in (pkg, sweeper, conf, tables):
        assert Path(path).resolve().is_relative_to(venv.resolve()), path
    assert Path(tables).is_file()
    # no checkout: the provenance is the package version
    assert root == "None" and version == pkg_version


def test_nlsysid_run_works_from_an_empty_directory(ran):
    code, out = ran["run"]
    assert code == 0, out[-3000:]
    assert "cstr-prbs-ksindyc-s0: ok, test RMSE" in out


def test_nlsysid_canm_works_from_an_empty_directory(ran):
    code, out = ran["canm"]
    assert code == 0, out[-3000:]
    assert "three_tank       step" in out


def test_nlsysid_canm_prints_the_paper_values_from_the_wheel(ran):
    code, out = ran["canm"]
    # Table 5's printed three-tank value beside ours
    assert code == 0 and "0.1123" in out, out[-3000:]


@pytest.fixture(scope="module")
def store(installed, tmp_path_factory):
    """``(folder, run)``: a tracking store made by ``nlsysid-run`` (sqlite, the default)
    in an empty folder, with a user's own config folder joined through
    ``hydra.searchpath``."""
    _, venv, env, _ = installed
    user = tmp_path_factory.mktemp("user_conf")
    (user / "experiment").mkdir()
    (user / "experiment" / "mine.yaml").write_text(
        "# @package _global_\ntags: [from_user_conf]\n"
    )
    empty = tmp_path_factory.mktemp("store")
    run = _run(
        [
            str(venv / "bin" / "nlsysid-run"),
            "quick=true",
            "method=arx",
            f"hydra.searchpath=[file://{user}]",
            "experiment=mine",
        ],
        empty,
        env=env,
    )
    return empty, run


# the store's schema migration alone takes most of a minute
@pytest.mark.slow
def test_a_store_is_made_with_a_user_config_folder_on_the_searchpath(store):
    empty, run = store
    out = run.stdout + run.stderr
    assert run.returncode == 0, out[-3000:]
    assert "cstr-prbs-arx-s0: ok" in out
    assert (empty / "logs" / "mlflow.db").is_file()


@pytest.mark.slow
def test_nlsysid_replicate_report_works_on_that_store(installed, store):
    _, venv, env, _ = installed
    empty, _ = store
    report = _run(
        [
            str(venv / "bin" / "nlsysid-replicate"),
            "report",
            "--tracking-uri",
            f"sqlite:///{empty / 'logs' / 'mlflow.db'}",
        ],
        empty,
        env=env,
    )
    assert report.returncode == 0, (report.stdout + report.stderr)[-3000:]
    assert (empty / "replication" / "REPORT.md").is_file()
    assert not list(venv.rglob("REPORT.md"))  # nothing written into the environment
