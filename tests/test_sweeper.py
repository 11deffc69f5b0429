"""The project's Hydra sweeper (hydra_plugins.nlsysid_sweeper): job order, the shared
composition of jobs that differ only in plain values, and the check's snapshots that the
launchers start jobs from."""

from __future__ import annotations

import pickle
import sys

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import OmegaConf

from hydra_plugins.nlsysid_sweeper.nlsysid_sweeper import (
    Precomposed,
    _value_overrides,
    check_jobs,
    compose_jobs,
    job_context,
    order_jobs,
)
from nlsysid.config import conf_dir


def test_jobs_are_ordered_by_rank_and_otherwise_keep_their_order():
    jobs = [
        ["plant=a", "method=sindyc"],
        ["plant=a", "method=n3arx"],
        ["plant=b", "method=arx"],
        ["plant=b", "method=sindyc"],
        ["plant=b", "method=n3arx"],
        ["plant=c"],
    ]
    out = order_jobs(jobs, {"method": ["n3arx", "nl2sq", "ksindyc", "sindyc"]})
    assert out == [
        ["plant=a", "method=n3arx"],
        ["plant=b", "method=n3arx"],
        ["plant=a", "method=sindyc"],
        ["plant=b", "method=sindyc"],
        ["plant=b", "method=arx"],  # not ranked: after the ranked ones, in order
        ["plant=c"],
    ]
    assert order_jobs(jobs, {}) == jobs


@pytest.fixture(scope="module")
def hydra_app():
    GlobalHydra.instance().clear()
    with initialize_config_dir(
        version_base="1.3", config_dir=str(conf_dir()), job_name="test_sweeper"
    ):
        master = compose(
            "config",
            overrides=["quick=true", "tracking=none"],
            return_hydra_config=True,
        )
        yield GlobalHydra.instance().config_loader(), master
    GlobalHydra.instance().clear()


def _task(cfg):
    HydraConfig.instance().set_config(cfg)
    return OmegaConf.to_container(
        OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"]), resolve=True
    )


def test_shared_composition_equals_composing_each_job(hydra_app):
    loader, master = hydra_app
    jobs = [
        ["plant=cstr", "method=arx", "seed=0", "protocol.train_fraction=0.5"],
        ["plant=cstr", "method=arx", "seed=2", "protocol.train_fraction=0.3"],
        ["plant=bioreactor", "method=arx", "seed=1", "protocol.train_fraction=0.5"],
        ["plant=cstr", "method=arx", "seed=1", "run_name=x"],  # other value keys
    ]
    sig = [_value_overrides(j, loader) for j in jobs]
    assert sig[0][0] == sig[1][0] != sig[2][0]  # seed, fraction: plain values
    assert sig[0][1] == {"seed": 0, "protocol.train_fraction": 0.5}
    assert sig[3][0] != sig[0][0]  # another set of value keys: composed anew
    shared = dict(compose_jobs(list(enumerate(jobs)), loader, master))
    for i, job in enumerate(jobs):
        direct = loader.load_sweep_config(master, job)
        assert _task(shared[i]) == _task(direct), job


def test_a_bad_value_in_a_shared_composition_is_reported(hydra_app):
    loader, master = hydra_app
    jobs = [
        ["plant=cstr", "method=arx", "seed=0"],
        ["plant=cstr", "method=arx", "seed=-1"],
    ]
    bad = check_jobs(list(enumerate(jobs)), loader, master)
    assert bad is not None and bad[0] == 1 and "seed" in bad[1]
    assert check_jobs([(0, jobs[0])], loader, master) is None


def test_snapshots_are_of_composed_jobs_only_and_equal_hydras_composition(hydra_app):
    loader, master = hydra_app
    jobs = [
        ["plant=cstr", "method=arx", "seed=0"],
        ["plant=cstr", "method=arx", "seed=1"],  # derived from job 0's composition
        ["plant=bioreactor", "method=arx", "seed=0"],
    ]
    snapshots: dict[int, bytes] = {}
    assert (
        check_jobs(list(enumerate(jobs)), loader, master, snapshots=snapshots) is None
    )
    assert set(snapshots) == {0, 2}
    for i in snapshots:
        snap = pickle.loads(snapshots[i])
        direct = loader.load_sweep_config(master, jobs[i])
        # the whole config, Hydra's node included, and writable as a launcher needs it
        # (the check's HydraConfig.set_config made its own copy's hydra node read-only)
        assert OmegaConf.to_yaml(snap) == OmegaConf.to_yaml(direct), jobs[i]
        assert not OmegaConf.is_readonly(snap.hydra)
        assert OmegaConf.get_type(snap, "hydra") is OmegaConf.get_type(direct, "hydra")
    # why the derived job gets none: its copy records job 0's overrides
    derived = dict(compose_jobs(list(enumerate(jobs[:2])), loader, master))[1]
    assert "seed=0" in derived.hydra.overrides.task


class _Loader:
    """A config loader that records what it composes."""

    def __init__(self) -> None:
        self.composed: list[list[str]] = []
        self.repository = "repo"

    def load_sweep_config(self, master, overrides):
        self.composed.append(list(overrides))
        return OmegaConf.create({"composed": True})


def test_precomposed_hands_out_each_snapshot_once_then_composes():
    inner = _Loader()
    snap = pickle.dumps(OmegaConf.create({"composed": False}))
    loader = Precomposed(inner, {("a=1", "b=2"): snap})
    master = OmegaConf.create()
    assert loader.load_sweep_config(master, ["a=1", "b=2"]).composed is False
    assert inner.composed == []
    assert loader.load_sweep_config(master, ["a=1", "b=2"]).composed is True
    assert loader.load_sweep_config(master, ["a=2"]).composed is True
    assert inner.composed == [["a=1", "b=2"], ["a=2"]]
    assert loader.repository == "repo"  # anything else is the loader's
    # joblib pickles it into every task (Hydra's plugin scan may have re-imported the
    # module since this file imported it: pickle finds the class by name)
    current = sys.modules[Precomposed.__module__].Precomposed
    again = pickle.loads(pickle.dumps(current(inner, {("a=1",): snap})))
    assert again.load_sweep_config(master, ["a=1"]).composed is False
    with pytest.raises(AttributeError):
        again.missing_attribute


def test_a_snapshot_gets_the_masters_resolver_cache_at_launch():
    # Hydra's load_sweep_config copies the master's cache (the sweep's ${now:...}
    # values) into every job's config: a snapshot gets it as it is at launch
    inner = _Loader()
    snap = pickle.dumps(OmegaConf.create({"composed": False}))
    master = OmegaConf.create({"a": 1})
    OmegaConf.set_cache(master, {"now": {"('%H',)": "launch time"}})
    cfg = Precomposed(inner, {("a=1",): snap}).load_sweep_config(master, ["a=1"])
    assert OmegaConf.get_cache(cfg) == {"now": {"('%H',)": "launch time"}}


def test_each_joblib_task_carries_only_its_own_snapshot():
    from hydra.types import HydraContext

    context = HydraContext(config_loader=_Loader(), callbacks="callbacks")
    snapshots = {("plant=a",): b"A", ("plant=b",): b"B"}
    a = job_context(context, ["plant=a"], snapshots)
    c = job_context(context, ["plant=c"], snapshots)
    assert a.config_loader.snapshots == {("plant=a",): b"A"}
    assert c.config_loader.snapshots == {}
    assert (
        a.callbacks == "callbacks" and a.config_loader.loader is context.config_loader
    )


_FORK_PROBE = """
import json, os, sys
from joblib import Parallel, delayed
from joblib._parallel_backends import LokyBackend
from joblib.externals.loky.backend import context
from hydra_plugins.nlsysid_sweeper.nlsysid_sweeper import (
    PRELOAD, restore_start_method, start_fork_server,
)


def probe():
    return [m for m in PRELOAD if m in sys.modules], os.environ.get("OMP_NUM_THREADS")


if __name__ == "__main__":
    before = os.environ.get("OMP_NUM_THREADS")
    expected = LokyBackend()._prepare_worker_env(n_jobs=2)["OMP_NUM_THREADS"]
    previous = start_fork_server(2)
    method = context.get_start_method()
    unchanged = os.environ.get("OMP_NUM_THREADS") == before
    results = Parallel(n_jobs=2)(delayed(probe)() for _ in range(2))
    restore_start_method(previous)
    print(json.dumps({"method": method, "unchanged": unchanged, "expected": expected,
                      "results": results, "after": context.get_start_method()}))
"""


def test_fork_server_workers_start_with_the_imports_and_loky_thread_limits(tmp_path):
    import json
    import subprocess
    import sys

    script = tmp_path / "probe.py"
    script.write_text(_FORK_PROBE)
    out = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr[-2000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["method"] == "forkserver" and got["after"] is None
    assert got["unchanged"]  # the limits go to the server, not to this process
    from hydra_plugins.nlsysid_sweeper.nlsysid_sweeper import PRELOAD

    for modules, omp in got["results"]:
        # imported before the task ran: forked from the preloaded server
        assert set(modules) == set(PRELOAD)
        assert omp == got["expected"]
