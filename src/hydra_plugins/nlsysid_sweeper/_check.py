"""The whole-sweep check: every job composed (once per selection of configs) and built
by :func:`nlsysid.config.build` before any starts."""

import copy
import logging
import pickle
from collections.abc import Iterator, Sequence
from typing import Any

from omegaconf import DictConfig, OmegaConf

from hydra_plugins.nlsysid_sweeper._fork_server import _warm_imports

log = logging.getLogger("hydra_plugins.nlsysid_sweeper.nlsysid_sweeper")


def _value_overrides(
    overrides: Sequence[str], config_loader: Any
) -> tuple[tuple[str, ...], dict[str, Any]] | None:
    """``(signature, values)``: the overrides that select configs (groups, ``hydra``
    keys, additions and deletions) and the plain ``key=value`` changes, parsed as Hydra
    parses them. None if an override cannot be split this way."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.core.override_parser.types import OverrideType

    try:
        parsed = OverridesParser.create().parse_overrides(list(overrides))
    except Exception:
        return None
    repo = getattr(config_loader, "repository", None)
    signature, values = [], {}
    for text, ov in zip(overrides, parsed, strict=True):
        key = ov.key_or_group
        plain = (
            ov.type == OverrideType.CHANGE
            and ov.package is None
            and not key.startswith("hydra")
            and repo is not None
            and not repo.group_exists(key)
        )
        if plain:
            try:
                values[key] = ov.value()
            except Exception:
                plain = False
        if not plain:
            signature.append(text)
    signature.append("|" + ",".join(sorted(values)))
    return tuple(signature), values


def compose_jobs(
    jobs: Sequence[tuple[int, Sequence[str]]],
    config_loader: Any,
    master: DictConfig,
    snapshots: dict[int, bytes] | None = None,
) -> Iterator[tuple[int, DictConfig]]:
    """``(index, config)`` of every job, as Hydra's launchers compose it
    (``config_loader.load_sweep_config``), composing once per signature: a job whose
    selection overrides match an earlier job's gets a copy of that config with its own
    plain values set (Hydra, too, sets them after composing).

    ``snapshots``, if given, receives ``{index: pickle}`` of every config composed from
    scratch, as composed (before the caller uses it); a derived copy gets none, as its
    ``hydra`` node still records the other job's overrides."""
    composed: dict[tuple[str, ...], DictConfig] = {}
    for idx, overrides in jobs:
        split = _value_overrides(overrides, config_loader)
        cfg = None
        if split is not None and split[0] in composed:
            cfg = copy.deepcopy(composed[split[0]])
            try:
                for key, value in split[1].items():
                    OmegaConf.update(cfg, key, value, merge=False)
            except Exception:  # let Hydra compose it and say what is wrong
                cfg = None
        if cfg is None:
            cfg = config_loader.load_sweep_config(master, list(overrides))
            if split is not None:
                composed[split[0]] = cfg
            if snapshots is not None:
                try:
                    snapshots[idx] = pickle.dumps(cfg, protocol=pickle.HIGHEST_PROTOCOL)
                except Exception as exc:  # the launcher composes this job itself
                    log.debug("no snapshot of job %d: %s", idx, exc)
        yield idx, cfg


def check_jobs(
    jobs: Sequence[tuple[int, Sequence[str]]],
    config_loader: Any,
    master: DictConfig,
    singleton_state: dict[Any, Any] | None = None,
    snapshots: dict[int, bytes] | None = None,
) -> tuple[int, str] | None:
    """Compose and build every job; ``(index, message)`` of the first bad one, or None.

    Runs in this process or in a joblib worker (``singleton_state`` restores Hydra's
    global state there, as Hydra's joblib launcher does for a job). Composition errors
    (an unknown group option) propagate as Hydra's own exceptions. ``snapshots``: see
    :func:`compose_jobs`.
    """
    from hydra.core.hydra_config import HydraConfig
    from hydra.core.singleton import Singleton
    from hydra.core.utils import setup_globals

    from nlsysid.config import ConfigError, build

    if singleton_state is not None:
        setup_globals()
        Singleton.set_state(singleton_state)
        _warm_imports()
    for idx, cfg in compose_jobs(jobs, config_loader, master, snapshots):
        HydraConfig.instance().set_config(cfg)
        task = OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"])
        try:
            build(task)
        except ConfigError as exc:
            return idx, str(exc)
    return None
