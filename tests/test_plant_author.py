"""A plant author's first hour (issue 26, part 2): each trap has a clear, early message.

The eight cases of the issue, each reproduced first, and README's "A plant outside the
repository" run exactly as written (its files in a temporary folder, the real commands).
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
from numpy.typing import NDArray

from nlsysid import canm, io, methods, plants
from nlsysid.cli import canm as canm_cli
from nlsysid.identify.base import IdentificationError
from nlsysid.identify.libraries import (
    CollinearColumnsWarning,
    KeyTermLibrary,
    LibraryError,
    dependent_columns,
)
from nlsysid.plants import REGISTRY, KeyTerm, Plant, PlantConfigError, param
from nlsysid.signals import PRBS, Step
from nlsysid.simulate import simulate, simulate_excitation

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def sqrt_h(x: NDArray, u: NDArray, plant: Plant) -> NDArray:
    return np.sqrt(np.maximum(x[:, 0], 0.0))


def total(x: NDArray, u: NDArray, plant: Plant) -> float:
    """A key term that wrongly returns one number for all samples."""
    return float(np.sum(x))


#: the class body of a plant, without its decorator (``exec``'d per case)
BODY = {
    "name": "'test_author_broken'",
    "state_names": "('h',)",
    "state_units": "('m',)",
    "input_names": "('q',)",
    "input_units": "('m^3/s',)",
    "output_states": "(0,)",
    "time_unit": "'s'",
}


def make_plant(decorate: bool = True, drop: str = "", **changes: str) -> type[Plant]:
    """A tank plant class written as an author would, with ``drop`` left out."""
    lines = [
        f"    {k}: ClassVar = {v}" for k, v in {**BODY, **changes}.items() if k != drop
    ]
    lines += [
        "    c: float = param(0.02, unit='-', provenance='chosen')",
        "    x0: tuple = (0.0625,)",
        "    u_init: tuple = (0.0025,)",
        "    u_nom: tuple = (0.003,)",
        "    def rhs(self, t, x, u):",
        "        return -x",
        "    def jacobian(self, x, u):",
        "        return -np.eye(1), np.zeros((1, 1))",
    ]
    deco = "@dataclass(frozen=True, kw_only=True)\n" if decorate else ""
    src = f"{deco}class Broken(Plant):\n" + "\n".join(lines) + "\n"
    ns = {
        "ClassVar": ClassVar,
        "dataclass": dataclass,
        "Plant": Plant,
        "param": param,
        "np": np,
        "KeyTerm": KeyTerm,
        "sqrt_h": sqrt_h,
    }
    exec(src, ns)
    REGISTRY.pop("test_author_broken", None)
    return ns["Broken"]


# ---------------------------------------------------------------------------- 1, 2


def test_1_a_plant_without_dataclass_names_the_cause():
    cls = make_plant(decorate=False)
    with pytest.raises(
        PlantConfigError, match=r"Broken is not a dataclass: decorate it"
    ):
        cls()


def test_1_an_undecorated_subclass_overriding_a_field_is_refused(first_order):
    class Faster(type(first_order)):  # the new dt would be silently ignored
        dt = 0.5

    with pytest.raises(PlantConfigError, match=r"Faster is not a dataclass.*'dt'"):
        Faster()


def test_1_an_undecorated_subclass_with_methods_only_still_works(first_order):
    class Variant(type(first_order)):
        def rhs(self, t, x, u):
            return 2.0 * super().rhs(t, x, u)

    assert Variant(a=0.5).a == 0.5


@pytest.mark.parametrize("attr", ["input_units", "state_units", "time_unit"])
def test_2_a_missing_unit_is_an_error_at_construction(attr):
    cls = make_plant(drop=attr)
    with pytest.raises(PlantConfigError, match=rf"'{attr}' is missing; declare it as"):
        cls()


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"input_units": "()"}, r"input_units must be a tuple of 1 str"),
        ({"state_units": "'m'"}, r"state_units must be a tuple of 1 str"),
        ({"time_unit": "''"}, r"time_unit must be a non-empty str"),
        ({"output_states": "(1,)"}, r"output_states must be .* in 0\.\.0"),
    ],
)
def test_2_ill_sized_declarations_name_the_field_and_what_is_allowed(changes, match):
    with pytest.raises(PlantConfigError, match=match):
        make_plant(**changes)()


def test_2_an_input_out_of_range_reports_its_unit():
    with pytest.raises(plants.InputRangeError, match=r"range \[0, 1\] m\^3/s"):
        make_plant()(u_bounds=(0.0, 1.0)).check_input(np.array([[-1.0]]))


# ---------------------------------------------------------------------------- 3


def test_3_a_plain_function_as_key_term_is_named_at_construction():
    cls = make_plant(key_terms="(sqrt_h,)")
    with pytest.raises(
        PlantConfigError, match=r"key_terms\[0\] \(sqrt_h\) must be a KeyTerm"
    ):
        cls()


def test_3_key_term_overrides_are_checked_when_the_library_is_built():
    x, u, plant = np.full((5, 1), 0.1), np.full((5, 1), 0.003), make_plant()()
    with pytest.raises(LibraryError, match=r"key term 0 \(sqrt_h\) must be a KeyTerm"):
        KeyTermLibrary(plant, key_terms=(sqrt_h,)).fit_xu(x, u)
    with pytest.raises(LibraryError, match=r"'total' must return an array \(N,\)"):
        KeyTermLibrary(plant, key_terms=(KeyTerm("total", total),)).fit_xu(x, u)


def test_3_ksindyc_reports_a_scalar_key_term_by_name(first_order):
    plant = first_order
    data = simulate_excitation(plant, PRBS(), rng=np.random.default_rng(0))
    model = methods.get("ksindyc", plant=plant, key_terms=(KeyTerm("total", total),))
    with pytest.raises(IdentificationError, match=r"ksindyc: key term 'total' must"):
        model.fit(data)


def test_3_key_term_arguments_are_checked():
    with pytest.raises(
        PlantConfigError, match=r"KeyTerm: name must be a non-empty str"
    ):
        KeyTerm(sqrt_h, "sqrt(h)")


# ---------------------------------------------------------------------------- 4


def test_4_delta0_warns_when_the_step_response_has_not_settled(first_order):
    short = first_order.replace(horizon=2.0)  # under two time constants (1/a = 1.25 s)
    with pytest.warns(canm.UnsettledWarning, match=r"lengthen the plant's horizon"):
        assert not canm.delta0(short, Step()).settled
    with warnings.catch_warnings():
        warnings.simplefilter("error", canm.UnsettledWarning)
        assert canm.delta0(first_order, Step()).settled


def test_4_a_paper_plant_that_settles_does_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error", canm.UnsettledWarning)
        assert canm.delta0(plants.get("cstr"), Step()).settled


# ---------------------------------------------------------------------------- 5


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    """README's ``my_tank`` module in a folder outside the package, on the path."""
    (tmp_path / "my_tank.py").write_text(readme_blocks()["plant"])
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "my_tank:MyTank"
    sys.modules.pop("my_tank", None)
    REGISTRY.pop("my_tank", None)


def test_5_canm_cli_takes_a_plant_given_as_module_and_class(user_module, capsys):
    assert canm_cli.main(["--plants", user_module, "--excitations", "step"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"my_tank\s+step\s+[0-9.]+\s+mild\s+stable\s+[0-9.]+ s", out)


def test_5_canm_cli_names_a_plant_it_cannot_load(user_module, capsys):
    with pytest.raises(SystemExit) as exc:
        canm_cli.main(["--plants", "my_tank:Nope"])
    assert exc.value.code == 2
    assert "plant 'my_tank:Nope' cannot be loaded" in capsys.readouterr().err


# ---------------------------------------------------------------------------- 7


@pytest.mark.parametrize("sep", [";", "\t", ","])
def test_7_the_delimiter_is_detected_from_the_header(tmp_path, sep):
    p = tmp_path / "run.csv"
    p.write_text(
        sep.join("tuy") + "\n" + sep.join("012") + "\n" + sep.join("134") + "\n"
    )
    traj = io.read_csv(p, time="t", inputs="u", outputs="y")
    np.testing.assert_array_equal(traj.u[:, 0], [1.0, 3.0])
    assert io.delimited.sniff_delimiter(p, wanted=["t", "u", "y"]) == sep


def test_7_a_wrong_delimiter_is_named_in_the_message(tmp_path):
    p = tmp_path / "run.csv"
    p.write_text("t;u;y\n0;1;2\n1;3;4\n")
    with pytest.raises(
        io.DataFormatError,
        match=r"missing column\(s\) \['u', 'y', 't'\]; the header has \['t;u;y'\] "
        r"\(fields split at ',', the delimiter given; .*pass delimiter=';'\)",
    ):
        io.read_csv(p, time="t", inputs="u", outputs="y", delimiter=",")


# ---------------------------------------------------------------------------- 8


def test_8_binary_prbs_makes_u2_collinear_and_sindyc_warns(first_order):
    plant = first_order.replace(prbs_range=(0.5, 2.0))  # u^2 = 2.5 u - 1
    data = simulate_excitation(plant, PRBS(), rng=np.random.default_rng(0))
    model = methods.get("sindyc", plant=plant, degree=2)
    with pytest.warns(CollinearColumnsWarning, match=r"\['1', 'u', 'u\^2'\]"):
        model.fit(data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CollinearColumnsWarning)
        again = methods.get("sindyc", plant=plant, degree=2).fit(data)
    np.testing.assert_array_equal(again.coef_, model.coef_)  # only a warning


def test_8_ksindyc_warns_where_its_library_has_u2(first_order):
    plant = first_order.replace(prbs_range=(0.5, 2.0))  # u^2 = 2.5 u - 1
    data = simulate_excitation(plant, PRBS(), rng=np.random.default_rng(0))
    model = methods.get("ksindyc", plant=plant, library_terms=("1", "u", "uu", "k"))
    with pytest.warns(CollinearColumnsWarning, match=r"'u\^2'"):
        model.fit(data)


def test_8_a_multilevel_input_does_not_warn(first_order):
    plant = first_order
    rng = np.random.default_rng(1)
    t = np.arange(0.0, 20.05, 0.1)
    levels = rng.uniform(-1.0, 1.0, size=30)
    u = levels[(t // 0.7).astype(int)][:, None]
    data = simulate(plant, t, u)
    with warnings.catch_warnings():
        warnings.simplefilter("error", CollinearColumnsWarning)
        methods.get("sindyc", plant=plant, degree=2).fit(data)


def test_8_dependent_columns_finds_exact_relations_only():
    rng = np.random.default_rng(0)
    u = rng.choice([0.2, 1.5], 400)
    x = rng.normal(size=400)
    theta = np.column_stack([np.ones(400), x, u, x * u, u * u])
    assert dependent_columns(theta) == [0, 2, 4]
    temp = 440.0 + 9.0 * rng.uniform(
        -1, 1, 400
    )  # the CSTR's nearly collinear 1, T, T^2
    assert dependent_columns(np.column_stack([np.ones(400), temp, temp**2])) == []


# ---------------------------------------------------------------------------- 6, README


def readme_blocks() -> dict[str, str]:
    """The fenced blocks of README's "A plant outside the repository", by language."""
    text = (ROOT / "README.md").read_text()
    section = text.split("### A plant outside the repository", 1)[1].split("\n## ", 1)[
        0
    ]
    blocks: dict[str, list[str]] = {}
    for lang, body in re.findall(r"```(\w+)\n(.*?)```", section, flags=re.S):
        blocks.setdefault(lang, []).append(body)
    python = blocks["python"]
    assert len(python) == 2 and len(blocks["yaml"]) == 1 and len(blocks["bash"]) == 1
    return {
        "plant": python[0],
        "use": python[1],
        "yaml": blocks["yaml"][0],
        "bash": blocks["bash"][0],
    }


@pytest.mark.e2e
def test_6_readme_plant_outside_the_repository_from_python_and_hydra(tmp_path):
    """README's files in a folder of their own, then its Python and its commands."""
    b = readme_blocks()
    (tmp_path / "my_tank.py").write_text(b["plant"])
    (tmp_path / "conf" / "plant").mkdir(parents=True)
    (tmp_path / "conf" / "plant" / "my_tank.yaml").write_text(b["yaml"])
    (tmp_path / "use.py").write_text(b["use"])
    path = os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])
    env = {**os.environ, "PYTHONPATH": path, "HYDRA_FULL_ERROR": "1"}

    def run(args: list[str]) -> str:
        proc = subprocess.run(
            args, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300
        )
        assert proc.returncode == 0, (proc.stdout + proc.stderr)[-4000:]
        return proc.stdout + proc.stderr

    out = run([sys.executable, "use.py"])
    assert "dh/dt = 2 q - 0.025 sqrt(h)" in out and "mild" in out
    commands = [
        shlex.split(line.replace("$PWD", str(tmp_path)))
        for line in b["bash"].splitlines()
        if line.startswith("nlsysid-")
    ]
    assert [c[0] for c in commands] == ["nlsysid-run", "nlsysid-canm"]
    out = run([str(BIN / commands[0][0]), *commands[0][1:]])
    assert "my_tank-prbs-ksindyc-s0: ok, test RMSE" in out
    out = run([str(BIN / commands[1][0]), *commands[1][1:]])
    assert re.search(r"my_tank\s+step", out) and re.search(r"my_tank\s+prbs", out)
