"""Config helpers: where ``conf/`` lives, composing it, and turning it into a job's objects.

Only this module, :mod:`nlsysid.experiment`, :mod:`nlsysid.callbacks` and the CLI know
about Hydra (design.md, "How data flows"). The library objects a job needs — plant,
excitation, method, protocol, CANM options, noise — are built by :func:`build`, which
checks the *whole* composed config before any simulation and raises :class:`ConfigError`
with the offending key (``plant.dt``, ``excitation.low``, ``method``) in its message:
the top-level keys against :data:`TOP_LEVEL` (no unknown key; ``quick`` is a boolean,
not the string ``"no"``), every group against its class's parameters, and the tracker's
keys against the tracker.

The ``nlsysid.quick`` resolver chooses between a full and a shortened value,
``${nlsysid.quick:<full>,<quick>}``, by the root key ``quick`` (``quick=true`` on the
command line): shorter horizons and fewer epochs for tests and the replication quick mode,
written next to the full value in each group file.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import inspect
import itertools
import json
import math
import re
import types
import typing
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from nlsysid import resources
from nlsysid.identify.constraints import (
    NO_VALIDATION,
    Boolean,
    InstanceOf,
    Interval,
    describe,
    satisfies,
)
from nlsysid.identify.constraints import Sequence as SequenceOf

#: the config tree the package ships (in a checkout: the top-level ``conf/``)
CONF_DIR = resources.conf_path()

#: the groups that define *what* a job computes (logged as params, part of the key)
GROUPS = ("plant", "excitation", "method", "protocol", "canm", "noise")

#: top-level keys that do not change a job's result: left out of the job key
KEY_EXCLUDE = (
    "hydra",
    "tracking",
    "paths",
    "task_name",
    "run_name",
    "tags",
    "artifacts",
    "validate_sweep",
    "max_failures",
)


@dataclass(frozen=True)
class _Text:
    """A non-empty string (a constraint, as those of :mod:`nlsysid.identify.constraints`)."""

    def is_satisfied_by(self, v: Any) -> bool:
        return isinstance(v, str) and bool(v.strip())

    def __str__(self) -> str:
        return "a non-empty string"


#: every top-level key of a job's config (``conf/config.yaml`` documents each) and what
#: it may be; any other key is refused (Hydra's ``+key=...`` would add it silently).
#: The groups are checked against their classes by :func:`build`.
TOP_LEVEL: dict[str, Any] = {
    "task_name": [_Text()],
    "seed": NO_VALIDATION,  # checked by build (its message predates this table)
    "quick": [Boolean()],
    "tags": [SequenceOf(InstanceOf((str,), "a string"), allow_empty=True)],
    "run_name": [None, InstanceOf((str,), "a string")],
    "artifacts": {"predictions": [Boolean()], "figure": [Boolean()]},
    "validate_sweep": [Boolean()],
    "max_failures": [None, Interval("int", 1, None)],
    **dict.fromkeys((*GROUPS, "tracking", "paths", "hydra"), NO_VALIDATION),
}

_HYDRA_KEYS = {"_target_", "_convert_", "_partial_", "_recursive_", "_args_"}


class ConfigError(ValueError):
    """A composed config cannot give a job; the message names the key."""


def conf_dir() -> Path:
    """The absolute path of the package's config tree (:func:`nlsysid.resources.conf_dir`).

    Raises
    ------
    FileNotFoundError
        If the installed package lacks it (a broken install).
    """
    return resources.conf_dir()


# ---------------------------------------------------------------------------- resolvers


def _quick(full: Any, fast: Any, *, _root_: DictConfig) -> Any:
    # only a true boolean: bool("no") is True (build refuses any other value)
    return fast if _root_.get("quick", False) is True else full


def register_resolvers() -> None:
    """Register ``nlsysid.quick`` (idempotent; done on import of this module)."""
    if not OmegaConf.has_resolver("nlsysid.quick"):
        OmegaConf.register_new_resolver("nlsysid.quick", _quick)


register_resolvers()


# ---------------------------------------------------------------------------- compose


def compose(
    overrides: Iterable[str] = (),
    *,
    config_name: str = "config",
    return_hydra_config: bool = False,
) -> DictConfig:
    """Compose ``conf/`` outside a Hydra app (tests, ``nlsysid-table4``, notebooks).

    ``HydraConfig`` is set from the composed config, so ``${hydra:...}`` interpolations
    (``paths.root_dir``, ``run_name``) resolve as they do inside ``nlsysid-run``. The
    ``hydra`` node is dropped unless ``return_hydra_config`` (the task-function view).
    """
    from hydra import compose as _compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.hydra_config import HydraConfig

    if GlobalHydra.instance().is_initialized():
        # inside a running app (a sweep callback): reuse its config loader
        cfg = _compose(config_name, overrides=list(overrides), return_hydra_config=True)
    else:
        with initialize_config_dir(
            version_base="1.3", config_dir=str(conf_dir()), job_name="nlsysid"
        ):
            cfg = _compose(
                config_name, overrides=list(overrides), return_hydra_config=True
            )
    HydraConfig.instance().set_config(cfg)
    if not return_hydra_config:
        cfg = OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"])
    return cfg


# ---------------------------------------------------------------------------- key, params


def resolved(cfg: DictConfig, *, exclude: Sequence[str] = ("hydra",)) -> dict[str, Any]:
    """The config as a plain, resolved dict without the ``exclude`` top-level keys."""
    container = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=False)
    if not isinstance(container, dict):
        raise TypeError(f"expected a DictConfig, got {type(cfg).__name__}")
    return {k: v for k, v in container.items() if k not in exclude}


def job_key(cfg: DictConfig) -> str:
    """Hash of the resolved config without tracking, paths, names and Hydra settings.

    Two jobs with the same key compute the same thing, so a sweep that is run again skips
    a job whose key already has a finished run (design.md decision 10).
    """
    blob = json.dumps(resolved(cfg, exclude=KEY_EXCLUDE), sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def flatten(cfg: DictConfig, groups: Sequence[str] = GROUPS) -> dict[str, str]:
    """``{"plant.dt": "0.01", ...}`` for the chosen groups plus ``seed`` and ``quick``
    (the params of a run; Hydra's ``_target_``-style keys are left out)."""
    plain = resolved(cfg)
    out: dict[str, str] = {}

    def walk(prefix: str, node: Any) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                if k not in _HYDRA_KEYS:
                    walk(f"{prefix}.{k}", v)
        else:
            out[prefix] = (
                json.dumps(node) if isinstance(node, list | dict) else str(node)
            )

    for g in groups:
        if g in plain:
            walk(g, plain[g])  # a group set to null (canm=none) logs as "None"
    for k in ("seed", "quick"):
        if k in plain:
            out[k] = str(plain[k])
    return out


# ---------------------------------------------------------------------------- validation


def check_top_level(cfg: DictConfig) -> None:
    """Refuse a top-level key :data:`TOP_LEVEL` does not know, or a value outside its
    declared constraints (``quick=no`` is not a boolean).

    Raises
    ------
    ConfigError
        ``"quick: must be true or false, got 'no'"``, ``"nosuchkey: unknown top-level
        key ..."``.
    """
    _check_mapping(cfg, TOP_LEVEL, "")


def _check_mapping(node: DictConfig, schema: dict[str, Any], prefix: str) -> None:
    for key in node:
        name = f"{prefix}{key}"
        if key not in schema:
            where = "top-level key" if not prefix else f"key of {prefix[:-1]}"
            raise ConfigError(
                f"{name}: unknown {where} (known: {', '.join(sorted(schema))})"
            )
        allowed = schema[key]
        if allowed == NO_VALIDATION:
            continue
        value = node.get(key)
        if isinstance(allowed, dict):
            if not isinstance(value, DictConfig):
                raise ConfigError(f"{name}: expected a mapping, got {value!r}")
            _check_mapping(value, allowed, f"{name}.")
            continue
        plain = OmegaConf.to_container(value) if OmegaConf.is_config(value) else value
        if not satisfies(plain, allowed):
            raise ConfigError(f"{name}: must be {describe(allowed)}, got {plain!r}")


@dataclass(frozen=True)
class Components:
    """Everything one job needs, built and checked from its config (see :func:`build`)."""

    plant: Any
    excitation: Any
    method: Any  # an unfitted Identifier with the plant injected
    protocol: Any
    canm: Any  # CANMOptions, or None to skip the Δ0 reading
    noise: Any  # ``partial(add_measurement_noise, snr_db=...)`` or None
    seed: int

    @property
    def names(self) -> dict[str, str]:
        """Registry names of the chosen objects (the run's tags)."""
        return {
            "plant": self.plant.name,
            "excitation": self.excitation.name,
            "method": type(self.method).name,
            "protocol": self.protocol.name,
        }


def _target_of(group: str, node: DictConfig) -> Any:
    from hydra.utils import get_object

    target = node.get("_target_")
    if not isinstance(target, str):
        raise ConfigError(
            f"{group}._target_: missing (every {group} config names a class)"
        )
    try:
        return get_object(target)
    except Exception as exc:
        raise ConfigError(
            f"{group}._target_: cannot import {target!r} ({exc})"
        ) from None


def _hints(obj: Any) -> dict[str, Any]:
    """Type hints of ``obj``, resolved one by one (a name imported only under
    ``TYPE_CHECKING`` leaves that one unresolved: ``None``, i.e. not checked)."""
    raw = dict(getattr(obj, "__annotations__", {}))
    if dataclasses.is_dataclass(obj):
        for klass in reversed(obj.__mro__):
            raw.update(getattr(klass, "__annotations__", {}))
    out: dict[str, Any] = {}
    for name, ann in raw.items():
        if isinstance(ann, str):
            owner = next(
                (
                    k
                    for k in getattr(obj, "__mro__", ())
                    if name in getattr(k, "__annotations__", {})
                ),
                obj,
            )
            module = inspect.getmodule(owner)
            try:
                ann = eval(ann, dict(vars(module)) if module else {})
            except Exception:
                ann = None
        out[name] = ann
    return out


def _accepted(target: Any) -> tuple[dict[str, Any], dict[str, Any], bool]:
    """``(annotations, defaults, takes_any_keyword)`` of a dataclass or callable."""
    if dataclasses.is_dataclass(target):
        defaults = {
            f.name: (f.default if f.default is not dataclasses.MISSING else None)
            for f in dataclasses.fields(target)
            if f.init
        }
        return _hints(target), defaults, False
    if inspect.isclass(target) and target.__init__ is object.__init__:
        return {}, {}, False  # no parameters (object's signature takes **kwargs)
    fn = target.__init__ if inspect.isclass(target) else target
    sig = inspect.signature(fn)
    defaults, var_kw = {}, False
    for p in sig.parameters.values():
        if p.name == "self" or p.kind is p.VAR_POSITIONAL:
            continue
        if p.kind is p.VAR_KEYWORD:
            var_kw = True
            continue
        defaults[p.name] = None if p.default is p.empty else p.default
    return _hints(fn), defaults, var_kw


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _conforms(value: Any, hint: Any) -> bool:
    """Loose check of a plain value against a type hint (unknown hints pass)."""
    if hint is Any or hint is None:
        return True
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return any(_conforms(value, a) for a in args)
    if hint is type(None):
        return value is None
    if hint is float:
        return _is_number(value)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is bool:
        return isinstance(value, bool)
    if hint is str:
        return isinstance(value, str)
    if origin in (tuple, list, Sequence) or hint in (tuple, list):
        if not isinstance(value, list | tuple):
            return False
        if origin is tuple and args and args[-1] is not Ellipsis:
            return len(value) == len(args) and all(map(_conforms, value, args))
        return not args or all(_conforms(v, args[0]) for v in value)
    if origin is dict or hint is dict:
        return isinstance(value, dict)
    return True


def _mismatch(key: str, value: Any, hint: Any) -> tuple[str, Any, Any]:
    """``(key or key[i], hint, value)`` of a list that fails ``hint``: the entry that
    breaks the list form of the hint (``tuple[X, ...]``: ``prbs_range=[[0, 1], [2]]`` ->
    ``prbs_range[1]``, expected ``X``); the key itself where no list form fits better."""
    union = typing.get_origin(hint) in (typing.Union, types.UnionType)
    found: tuple[int, Any] | None = None
    for alt in typing.get_args(hint) if union else (hint,):
        args = typing.get_args(alt)
        if not isinstance(value, list | tuple) or typing.get_origin(alt) is not tuple:
            continue
        if len(args) != 2 or args[1] is not Ellipsis:
            continue
        bad = next((i for i, v in enumerate(value) if not _conforms(v, args[0])), 0)
        # an entry past the first fails: the list form is the one meant
        if bad and (found is None or bad > found[0]):
            found = (bad, args[0])
    if found is None:
        return key, hint, value
    return f"{key}[{found[0]}]", found[1], value[found[0]]


def _type_name(hint: Any) -> str:
    if typing.get_args(hint):  # tuple[float, float], not "tuple"
        return str(hint).replace("typing.", "")
    return getattr(hint, "__name__", None) or str(hint).replace("typing.", "")


def _check_keys(group: str, node: DictConfig, target: Any) -> None:
    hints, defaults, var_kw = _accepted(target)
    plain = OmegaConf.to_container(node, resolve=True)
    if not isinstance(plain, dict):
        raise ConfigError(f"{group}: expected a mapping, got {plain!r}")
    name = getattr(target, "__name__", str(target))
    for key, value in plain.items():
        if key in _HYDRA_KEYS:
            continue
        if key not in defaults:
            if var_kw:
                continue
            known = ", ".join(sorted(defaults))
            raise ConfigError(
                f"{group}.{key}: {name} has no parameter {key!r} (known: {known})"
            )
        if key in hints:
            hint = hints[key]  # None: annotated but not resolvable, so not checked
        else:  # no annotation: the default's type
            d = defaults[key]
            hint = (
                float
                if isinstance(d, float)
                else type(d)
                if isinstance(d, bool | int | str)
                else None
            )
        if hint is not None and not _conforms(value, hint):
            where, hint, value = _mismatch(key, value, hint)
            raise ConfigError(
                f"{group}.{where}: expected {_type_name(hint)}, got {value!r} "
                f"({type(value).__name__})"
            )


def _key_in(message: str, node: DictConfig) -> str | None:
    """The config key a library error message names ('cstr: dt must be positive' -> dt),
    with the index it gives ('prbs_range[1] (V) low ...' -> prbs_range[1]): of the keys
    it mentions, one set to a value (not null) first, then the earliest."""
    best: tuple[bool, int, str] | None = None
    for k in node:
        if k in _HYDRA_KEYS:
            continue
        m = re.search(rf"(?<![\w]){re.escape(str(k))}(\[\d+\])?(?![\w])", message)
        if m:
            cand = (node.get(k) is None, m.start(), str(k) + (m.group(1) or ""))
            best = cand if best is None or cand < best else best
    return None if best is None else best[2]


def _instantiate(group: str, node: DictConfig, **kwargs: Any) -> Any:
    from hydra.errors import InstantiationException
    from hydra.utils import instantiate

    target = _target_of(group, node)
    _check_keys(group, node, target)
    try:
        return instantiate(node, **kwargs)
    except (InstantiationException, TypeError, ValueError) as exc:
        cause = exc.__cause__ or exc
        msg = str(cause).strip().splitlines()[0] if str(cause).strip() else repr(cause)
        key = _key_in(msg, node)
        where = f"{group}.{key}" if key else group
        raise ConfigError(f"{where}: {msg}") from cause


def _check_method_plant(method: Any, plant: Any, node: DictConfig) -> None:
    """An invalid hyperparameter, or a method that cannot run on the plant, fails here,
    before any simulation (``node``: the method's config, to name the key)."""
    name = getattr(type(method), "name", type(method).__name__)
    params = getattr(method, "check_params", None)  # Identifier.check_params
    if callable(params):
        try:
            params()
        except (TypeError, ValueError) as exc:
            msg = str(exc).strip().splitlines()[0]
            # "n3arx: width must be ..." -> "method.width: n3arx: width must be ..."
            key = _key_in(msg.split(":", 1)[-1], node)
            raise ConfigError(f"method{'.' + key if key else ''}: {msg}") from exc
    hook = getattr(method, "check_plant", None)  # Identifier.check_plant
    if callable(hook):
        try:
            hook(plant)
        except (TypeError, ValueError) as exc:
            raise ConfigError(
                f"method: {name} cannot run on plant {plant.name}: {exc}"
            ) from exc


def check_protocol_noise(protocol: Any, noise: Any) -> None:
    """Refuse a protocol that measures at its own SNR (``snr_db``, the realistic
    protocol) beside a noise group at another one, rather than override either.

    Raises
    ------
    ConfigError
        Naming ``noise.snr_db`` and the protocol's own SNR.
    """
    own = getattr(protocol, "snr_db", None)
    group = None if noise is None else getattr(noise, "keywords", {}).get("snr_db")
    if own is not None and group is not None and float(group) != float(own):
        raise ConfigError(
            f"noise.snr_db: protocol {protocol.name} measures at its own "
            f"protocol.snr_db={float(own):g}, not {float(group):g}; set "
            f"protocol.snr_db={float(group):g} and noise=none"
        )


def build(cfg: DictConfig) -> Components:
    """Check the whole composed config and build the job's objects (no simulation).

    Raises
    ------
    ConfigError
        Naming the key: an unknown top-level key or one outside its declared constraints
        (:func:`check_top_level`), an unknown parameter, a value of the wrong type, an
        invalid value the library rejects (negative sample time, inverted PRBS range),
        or a method that cannot run on the chosen plant.
    """
    for g in GROUPS:
        if g not in cfg:
            raise ConfigError(f"{g}: missing from the config (choose one: {g}=<name>)")
    check_top_level(cfg)
    if cfg.get("tracking") is not None:  # its store is opened later, by its tracker
        _check_keys("tracking", cfg.tracking, _target_of("tracking", cfg.tracking))
    seed = cfg.get("seed")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed: expected a non-negative integer, got {seed!r}")

    plant = _instantiate("plant", cfg.plant)
    excitation = _instantiate("excitation", cfg.excitation)
    check = getattr(excitation, "check", None)  # Excitation.check: per-input fields
    table = getattr(excitation, "level_table", None)  # (2, n_u): every input's levels
    if callable(check) or callable(table):
        try:
            if callable(check):
                check(plant)
            if callable(table):
                # every combination of the inputs' levels: a PRBS (or steps at different
                # times) reaches each corner, and a joint limit may refuse one
                corners = list(itertools.product(*np.asarray(table(plant)).T))
                plant.check_input(np.array(corners), where="excitation levels")
        except ValueError as exc:
            key = _key_in(str(exc), cfg.excitation)
            raise ConfigError(f"excitation{'.' + key if key else ''}: {exc}") from exc
    protocol = _instantiate("protocol", cfg.protocol)
    canm = None if cfg.canm is None else _instantiate("canm", cfg.canm)
    noise = None if cfg.noise is None else _instantiate("noise", cfg.noise)
    snr = getattr(noise, "keywords", {}).get("snr_db")
    if snr is not None and not (_is_number(snr) and math.isfinite(snr)):
        raise ConfigError(
            f"noise.snr_db: expected a finite number or null, got {snr!r}"
        )
    check_protocol_noise(protocol, noise)
    factory = _instantiate("method", cfg.method)
    if not isinstance(factory, functools.partial):
        raise ConfigError(
            "method: the method config needs `_partial_: true` (plant is injected)"
        )
    try:
        method = factory(plant=plant)
    except TypeError as exc:
        raise ConfigError(f"method: {exc}") from exc
    _check_method_plant(method, plant, cfg.method)
    return Components(plant, excitation, method, protocol, canm, noise, int(seed))
