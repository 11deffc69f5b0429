"""The conf/ tree: every group option and experiment composes and instantiates; group
files stay in sync with the registries; invalid configs fail before any work, naming the
key (style.md B.3, B.7 "contract" tier)."""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import math
import os
import pkgutil
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
from hydra import initialize_config_dir
from hydra.core.hydra_config import HydraConfig
from hydra.errors import ConfigCompositionException
from hydra.utils import get_class, instantiate
from numpy.typing import ArrayLike, NDArray
from omegaconf import OmegaConf

import nlsysid.methods
import nlsysid.plants
from nlsysid.config import CONF_DIR, ConfigError, build, compose, job_key
from nlsysid.identify.base import IdentificationError
from nlsysid.plants import Plant, param

GROUPS = ("plant", "excitation", "method", "protocol", "canm", "noise", "tracking")
OPTIONS = [(g, p.stem) for g in GROUPS for p in sorted((CONF_DIR / g).glob("*.yaml"))]
EXPERIMENTS = sorted(p.stem for p in (CONF_DIR / "experiment").glob("*.yaml"))
LAUNCHERS = ("basic", "joblib", "submitit_local", "submitit_slurm", "slurm")


def package_plants() -> list[str]:
    """The plants the package defines: every module of ``nlsysid.plants`` imported (a
    plant registers on import), test plants left out."""
    for mod in pkgutil.iter_modules(nlsysid.plants.__path__):
        importlib.import_module(f"nlsysid.plants.{mod.name}")
    return sorted(
        n
        for n, c in nlsysid.plants.REGISTRY.items()
        if c.__module__.startswith("nlsysid.")
    )


# ---------------------------------------------------------------------------- composing


@pytest.mark.parametrize("quick", [False, True])
@pytest.mark.parametrize(
    ("group", "option"), OPTIONS, ids=[f"{g}={o}" for g, o in OPTIONS]
)
def test_every_group_option_composes_and_instantiates(group, option, quick):
    cfg = compose([f"{group}={option}", f"quick={quick}"], return_hydra_config=True)
    HydraConfig().set_config(cfg)
    assert cfg.hydra.runtime.choices[group] == option
    c = build(cfg)
    assert c.plant.horizon > 0
    assert instantiate(cfg.tracking) is not None
    if group == "plant":
        assert c.plant.name == option


def test_primary_config_is_one_sensible_job():
    cfg = compose(return_hydra_config=True)
    c = build(cfg)
    assert c.names == {
        "plant": "cstr",
        "excitation": "prbs",
        "method": "ksindyc",
        "protocol": "paper",
    }
    assert cfg.tracking.tracking_uri.startswith("sqlite:///")
    assert cfg.tracking.tracking_uri.endswith("/logs/mlflow.db")
    assert cfg.seed == 0 and cfg.quick is False


def grid(experiment: str) -> list[list[str]]:
    from nlsysid.callbacks import sweep_jobs

    cfg = compose([f"experiment={experiment}"], return_hydra_config=True)
    assert cfg.hydra.sweeper.params, f"experiment {experiment} has no grid"
    assert list(cfg.hydra.overrides.task) == [f"experiment={experiment}"]
    jobs = sweep_jobs(cfg)
    assert jobs and len(jobs) >= 5  # the MIMO grid is its five methods
    return jobs


@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_every_experiment_composes(experiment):
    jobs = grid(experiment)
    for overrides in (jobs[0], jobs[-1]):
        build(compose(overrides))


@pytest.mark.slow
@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_every_job_of_every_grid_composes(experiment):
    # one Hydra initialisation for the whole grid (compose() reuses it)
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF_DIR)):
        jobs = grid(experiment)
        keys = set()
        for overrides in jobs:
            job = compose(overrides)
            build(job)
            keys.add(job_key(job))
    assert len(keys) == len(jobs), "two jobs of one grid share a key"


def test_paper_grid_is_the_papers():
    cfg = compose(["experiment=paper"], return_hydra_config=True)
    p = cfg.hydra.sweeper.params
    assert set(p.plant.split(",")) == set(nlsysid.plants.PAPER_PLANTS)
    assert set(p.excitation.split(",")) == {"step", "prbs"}
    assert set(p.method.split(",")) == {*nlsysid.methods.PAPER_METHODS, "sindyc"}
    assert cfg.protocol._target_.endswith("PaperSplit")


def test_quick_shortens_horizons_and_names_its_experiment():
    full = compose(["experiment=paper"])
    quick = compose(["experiment=paper", "quick=true"])
    assert quick.plant.horizon < full.plant.horizon
    assert quick.task_name == "paper_quick" and full.task_name == "paper"
    assert compose(["experiment=paper_quick"]).plant.horizon == quick.plant.horizon
    assert job_key(quick) != job_key(full)


def test_job_key_ignores_tracking_paths_and_names():
    a = compose(["method=arx"])
    b = compose(
        ["method=arx", "tracking=none", "paths.log_dir=/elsewhere", "task_name=x"]
    )
    assert job_key(a) == job_key(b)
    assert job_key(a) != job_key(compose(["method=arx", "seed=1"]))
    assert job_key(a) != job_key(compose(["method=arx", "plant.dt=0.02"]))


@pytest.mark.parametrize("launcher", LAUNCHERS)
def test_launchers_compose(launcher):
    cfg = compose([f"hydra/launcher={launcher}"], return_hydra_config=True)
    target = cfg.hydra.launcher._target_
    expected = {
        "basic": "BasicLauncher",
        "joblib": "JoblibLauncher",
        "submitit_local": "LocalLauncher",
        "submitit_slurm": "SlurmLauncher",
        "slurm": "SlurmLauncher",
    }[launcher]
    assert target.endswith(expected)


def test_every_operating_datum_is_overridable():
    cfg = compose(
        [
            "plant=three_tank",
            "plant.horizon=500",
            "plant.dt=5",
            "plant.c3=0.005",
            "plant.prbs_range=[0,2e-5]",
        ]
    )
    p = build(cfg).plant
    assert (p.horizon, p.dt, p.c3, p.prbs_range) == (500.0, 5.0, 0.005, (0.0, 2e-5))


# ---------------------------------------------------------------------------- registries


def test_plant_files_are_the_registry():
    assert (
        sorted(p.stem for p in (CONF_DIR / "plant").glob("*.yaml")) == package_plants()
    )


@pytest.mark.parametrize("name", package_plants())
def test_plant_file_mirrors_the_class(name):
    cls = nlsysid.plants.REGISTRY[name]
    node = OmegaConf.load(CONF_DIR / "plant" / f"{name}.yaml")
    assert get_class(node._target_) is cls
    public = f"nlsysid.plants.{cls.__name__}"  # the re-export, where there is one
    assert node._target_ == (
        public
        if hasattr(nlsysid.plants, cls.__name__)
        else f"{cls.__module__}.{cls.__name__}"
    )
    assert node._convert_ == "all"
    cfg = compose([f"plant={name}"])
    fields = {f.name: f.default for f in dataclasses.fields(cls) if f.init}
    values = OmegaConf.to_container(cfg.plant, resolve=True)
    assert set(values) - {"_target_", "_convert_"} == set(fields)
    for k, default in fields.items():
        v = values[k]
        if isinstance(v, list):  # nested: one pair per input
            v = tuple(tuple(e) if isinstance(e, list) else e for e in v)
        assert v == default, (
            f"conf/plant/{name}.yaml: {k} = {v!r}, class default {default!r}"
        )


def test_method_files_are_the_registry():
    assert sorted(p.stem for p in (CONF_DIR / "method").glob("*.yaml")) == (
        nlsysid.methods.names()
    )


@pytest.mark.parametrize("name", nlsysid.methods.names())
def test_method_file_mirrors_the_class(name):
    cls = nlsysid.methods.get_class(name)
    node = OmegaConf.load(CONF_DIR / "method" / f"{name}.yaml")
    assert get_class(node._target_) is cls
    assert node._partial_ is True and node._convert_ == "all"
    cfg = compose([f"method={name}"])
    values = OmegaConf.to_container(cfg.method, resolve=True)
    sig = inspect.signature(cls.__init__).parameters
    for k, v in values.items():
        if k.startswith("_") or k == "random_state":  # set per job from the seed
            continue
        assert k in sig, (
            f"conf/method/{name}.yaml: {k} is no parameter of {cls.__name__}"
        )
        default = sig[k].default
        v = tuple(v) if isinstance(v, list) else v
        default = tuple(default) if isinstance(default, list) else default
        assert v == default, (
            f"conf/method/{name}.yaml: {k} = {v!r}, class default {default!r}"
        )


# ---------------------------------------------------------------------------- invalid configs


def no_terms(x: NDArray, u: NDArray, plant: Bare) -> NDArray:  # pragma: no cover
    return x[:, 0]


@dataclass(frozen=True, kw_only=True)
class Bare(Plant):
    """A plant with neither key terms nor grey-box parameters."""

    name: ClassVar[str] = "test_bare"
    state_names: ClassVar[tuple[str, ...]] = ("x",)
    state_units: ClassVar[tuple[str, ...]] = ("-",)
    input_names: ClassVar[tuple[str, ...]] = ("u",)
    input_units: ClassVar[tuple[str, ...]] = ("-",)
    output_states: ClassVar[tuple[int, ...]] = (0,)
    time_unit: ClassVar[str] = "s"

    a: float = param(1.0, unit="1/s", provenance="chosen", bounds=(0, math.inf))
    x0: tuple[float, ...] = (0.0,)
    u_init: tuple[float, ...] = (0.0,)
    u_nom: tuple[float, ...] = (1.0,)
    prbs_range: tuple[float, float] = (-1.0, 1.0)
    dt: float = 0.1
    horizon: float = 10.0
    prbs_period: float = 1.0

    def rhs(self, t: float, x: NDArray, u: NDArray) -> NDArray:
        return np.array([-self.a * x[0] + u[0]])

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[NDArray, NDArray]:
        return np.array([[-self.a]]), np.array([[1.0]])


# configs name it by import path; out of the registry so registry-wide tests skip it
nlsysid.plants.REGISTRY.pop(Bare.name)


def bare_config(method: str):
    cfg = compose([f"method={method}"])
    cfg.plant = OmegaConf.create(
        {"_target_": f"{__name__}.Bare", "_convert_": "all", "a": 1.0, "dt": 0.1}
    )
    return cfg


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        (["plant.dt=fast"], "plant.dt"),  # wrong type
        (["plant.horizon=[1,2]"], "plant.horizon"),  # wrong type
        (["method=n3arx", "method.epochs=many"], "method.epochs"),  # wrong type
        (
            ["excitation.low=110", "excitation.high=90"],
            "excitation.low",
        ),  # inverted PRBS
        (["excitation.low=120"], "excitation.low"),  # above the plant's high (110)
        (["plant.prbs_range=[110,90]"], "plant.prbs_range"),  # inverted PRBS range
        (["plant.dt=-0.01"], "plant.dt"),  # negative sample time
        (["+plant.flow=3"], "plant.flow"),  # unknown parameter
        (["protocol.train_fraction=1.5"], "protocol.train_fraction"),
        (["noise.snr_db=loud"], "noise.snr_db"),
        (["canm.band=0.9"], "canm.band"),
        (["seed=-1"], "seed"),
        # hyperparameters out of range: caught before any simulation, not at fit
        (["method=n3arx", "method.width=0"], "method.width"),
        (["method=n3arx", "method.width_grid=[0]"], "method.width_grid"),
        (["method=n3arx", "method.eval_every=0"], "method.eval_every"),
        (["method=n3arx", "method.weight_decay=-1"], "method.weight_decay"),
        (["method=n3arx", "method.search=foo"], "method.search"),
        (["method=ksindyc", "method.threshold=-1"], "method.threshold"),
        (["method=ksindyc", "method.bound_factor=-1"], "method.bound_factor"),
        (["method=ksindyc", "method.max_seconds=-1"], "method.max_seconds"),
        (["method=ksindyc", "method.key_terms=[foo]"], "method.key_terms"),
        (["method=ksindyc", "method.library_terms=[q]"], "method.library_terms"),
        (["method=sindyc", "method.degree=0"], "method.degree"),
        (["method=sindyc", "method.parsimony=-1"], "method.parsimony"),
        (["method=sindyc", "method.max_iter=0"], "method.max_iter"),
        (["method=nl2sq", "method.bounds={hA: [1]}"], "method.bounds"),
        (["method=nl2sq", "method.ftol=null"], "method.ftol"),
        (["method=arx", "method.na=0"], "method.na"),
        (["method=nl2sq", "method.params=[foo]"], "method.params"),
        (["method=nl2sq", "method.ftol=-1"], "method.ftol"),
        (["method=nl2sq", "method.max_nfev=0"], "method.max_nfev"),
        (["method=nl2sq", "method.rtol=-1"], "method.rtol"),
        (["method=nl2sq", "method.diff_step=-1"], "method.diff_step"),
        (["method=nl2sq", "method.initial_guess={foo: 1}"], "method.initial_guess"),
        (["method=arx", "method.val_fraction=1.5"], "method.val_fraction"),
        (["method=arx", "method.nk=-1"], "method.nk"),
        (["method=arx", "method.lag_grid=[0]"], "method.lag_grid"),
        (["excitation.kind=mls", "excitation.mls_bits=0"], "excitation.mls_bits"),
        (["excitation=step", "excitation.t_step=-1"], "excitation.t_step"),
    ],
)
def test_invalid_values_fail_naming_the_key(overrides, key):
    with pytest.raises(ConfigError, match="^" + re.escape(key) + r"\b"):
        build(compose(overrides))


LV = ["plant=distillation_lv"]


def test_per_input_overrides_are_accepted():
    c = build(
        compose(
            [
                *LV,
                "plant.prbs_range=[[2.6,2.8],[3.1,3.3]]",
                "plant.prbs_period=[2.0,3.0]",
                "excitation.low=[2.65,3.15]",
                "excitation.clock_period=[1.0,1.5]",
            ]
        )
    )
    assert c.plant.prbs_range == ((2.6, 2.8), (3.1, 3.3))
    assert c.plant.prbs_period == (2.0, 3.0)
    assert c.excitation.low == (2.65, 3.15)  # Hydra's ListConfig stored as a tuple
    assert c.excitation.level_table(c.plant).tolist() == [[2.65, 3.15], [2.8, 3.3]]
    step = build(compose([*LV, "excitation=step", "+excitation.inputs=[V]"])).excitation
    assert step.inputs == ("V",)
    build(compose([*LV, "excitation=step", "excitation.t_step=[1.0,5.0]"]))


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        (["plant.prbs_range=[[2.6,2.8],[3.3,3.1]]"], "plant.prbs_range[1]"),  # inverted
        (["plant.prbs_range=[[2.6,2.8],[3.1]]"], "plant.prbs_range[1]"),  # not a pair
        (["plant.prbs_range=[[2.6,2.8]]"], "plant.prbs_range"),  # one pair for 2 inputs
        (["plant.prbs_range=[[2.6,3.2],[3.1,3.3]]"], "plant.prbs_range"),  # D < 0
        (["plant.u_bounds=[[0,1],[0,4]]"], "excitation"),  # the PRBS leaves L's bound
        (["plant.prbs_period=[2.5,0]"], "plant.prbs_period[1]"),
        (["excitation.high=[2.8,3.0]"], "excitation.high[1]"),  # below V's low 3.079
        (["excitation.low=[2.6,3.1,1]"], "excitation.low"),  # three values, two inputs
        (["excitation.low=[2.6,x]"], "excitation.low[1]"),  # not a number
        (["excitation=step", "+excitation.inputs=[W]"], "excitation.inputs[0]"),
        (["excitation=step", "excitation.u_final=[3.3,3.0]"], "excitation"),  # D < 0
    ],
)
def test_invalid_per_input_values_fail_naming_the_key(overrides, key):
    with pytest.raises(ConfigError, match="^" + re.escape(key) + r"(?![\w\[])") as exc:
        build(compose([*LV, *overrides]))
    assert "\n" not in str(exc.value)


def test_values_scipy_or_yaml_allow_pass():
    """Checks no stricter than the libraries: whole floats as lags (as lag_candidates
    takes them), ftol = 0 or None with trf (scipy needs one tolerance above eps)."""
    from nlsysid.identify.arx import ARX
    from nlsysid.identify.nl2sq import NL2SQ

    ARX(na=2.0, nb=2.0).check_params()
    ARX(lag_grid=(1.0, 2.0)).check_params()
    NL2SQ(method="trf", ftol=0.0).check_params()
    NL2SQ(method="trf", ftol=None).check_params()
    build(compose(["method=nl2sq", "method.method=trf", "method.ftol=0"]))
    with pytest.raises(IdentificationError, match="ftol must be a number >= machine"):
        NL2SQ(ftol=None).check_params()  # lm
    with pytest.raises(IdentificationError, match="at least one of ftol, xtol, gtol"):
        NL2SQ(method="trf", ftol=0.0, xtol=0.0, gtol=None).check_params()


def test_unknown_group_option_fails_naming_the_group():
    with pytest.raises(ConfigCompositionException, match=r"plant/no_such_plant"):
        compose(["plant=no_such_plant"])


@pytest.mark.parametrize("method", ["nl2sq", "ksindyc"])
def test_method_that_cannot_run_on_the_plant_fails(method):
    with pytest.raises(ConfigError, match=rf"^method: {method} .*test_bare"):
        build(bare_config(method))


@pytest.mark.parametrize("method", ["n3arx", "arx", "sindyc"])
def test_methods_without_plant_requirements_accept_a_bare_plant(method):
    build(bare_config(method))


def test_console_command_rejects_a_bad_config_before_any_work(tmp_path):
    """The real command: non-zero exit, the key in the message, no store, no run."""
    exe = Path(sys.executable).with_name("nlsysid-run")
    proc = subprocess.run(
        [str(exe), "plant.dt=-0.01", f"paths.log_dir={tmp_path / 'logs'}"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "HYDRA_FULL_ERROR": "0"},
    )
    assert proc.returncode == 2
    assert "invalid config, no job started: plant.dt" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "logs" / "mlflow.db").exists()
