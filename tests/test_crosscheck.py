"""The simulator cross-check (nlsysid.crosscheck, nlsysid-crosscheck): the DaISy 98-002
reader's errors, the scoring on records our own simulator made, and our CSTR against the
shared DaISy record (skipped when the shared data are absent)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from nlsysid import crosscheck, io, plants
from nlsysid.cli import crosscheck as cli
from nlsysid.replication.report import crosscheck_section
from nlsysid.simulate import simulate

ROWS = [
    "   1.0e-01\t   1.01e+02\t   1.0e-01\t   4.3854e+02\t",
    "   2.0e-01\t   1.01e+02\t   9.96e-02\t   4.3873e+02\t",
    "   3.0e-01\t   1.01e+02\t   9.89e-02\t   4.3898e+02\t",
]


def write(tmp_path, rows):
    p = tmp_path / "cstr.dat"
    p.write_text("\n".join(rows) + "\n")
    return p


@pytest.fixture(scope="module")
def daisy():
    """The shared DaISy 98-002 record; skip when it is absent."""
    try:
        path = io.daisy_cstr_file()
    except io.DataUnavailableError as err:
        pytest.skip(f"shared DaISy CSTR data absent: {err}")
    return io.read_daisy_cstr(path)


def test_reader_returns_states_output_and_input(tmp_path):
    rec = io.read_daisy_cstr(write(tmp_path, ["", *ROWS, ""]))  # blank lines skipped
    assert rec.t.tolist() == [0.1, 0.2, 0.3]
    assert rec.u.shape == (3, 1) and rec.x.shape == (3, 2) and rec.y.shape == (3, 1)
    assert (
        rec.x[0].tolist() == [0.1, 438.54]
        and rec.y[:, 0].tolist() == rec.x[:, 1].tolist()
    )


@pytest.mark.parametrize(
    ("row", "message"),
    [
        ("   4.0e-01\t   1.01e+02\t   9.8e-02", "line 4: 3 fields, expected 4"),
        ("   4.0e-01\t   1.01e+02\t   abc\t   438.9", "line 4: not a number"),
        ("   4.0e-01\t   1.01e+02\t   nan\t   438.9", "line 4: Ca is not finite"),
        ("   4.5e-01\t   1.01e+02\t   9.8e-02\t   438.9", "line 4, column 'time'"),
        ("   2.5e-01\t   1.01e+02\t   9.8e-02\t   438.9", "line 4, column 'time'"),
    ],
)
def test_reader_names_the_bad_line(tmp_path, row, message):
    with pytest.raises(io.DataFormatError, match=message):
        io.read_daisy_cstr(write(tmp_path, [*ROWS, row]))


def test_missing_data_is_reported_with_where_it_was_looked_for(tmp_path, capsys):
    with pytest.raises(io.DataUnavailableError, match=str(tmp_path)):
        io.daisy_cstr_file(tmp_path)
    assert cli.main(["--data-dir", str(tmp_path), "--out", str(tmp_path / "o")]) == 1
    assert "DaISy CSTR data not found" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()  # nothing written


def own_record(plant, seed=0, n=400):
    """A record our own simulator made: the CSTR under a random staircase input."""
    rng = np.random.default_rng(seed)
    t = 0.1 * np.arange(n)
    u = np.repeat(rng.uniform(95.0, 108.0, n // 10), 10)[:, None]
    return simulate(plant, t, u, plant.x0)


def test_a_simulator_reproduces_its_own_record_and_not_a_changed_plant():
    plant = plants.get("cstr")
    rec = own_record(plant)
    same = crosscheck.check_simulator(plant, rec)
    assert same.status == "ok" and same.reproduces
    assert min(same.fit_percent.values()) > 99.99
    assert set(same.fit_percent) == {"Ca", "T"}
    other = crosscheck.check_simulator(plant.replace(hA=0.8 * plant.hA), rec)
    assert not other.reproduces
    assert other.fit_percent["T"] < same.fit_percent["T"]
    assert other.rmse["T"] > same.rmse["T"]


def test_a_record_without_the_plants_states_is_refused():
    plant = plants.get("cstr")
    rec = own_record(plant, n=40)
    three = plants.get("three_tank")
    with pytest.raises(ValueError, match="3 states"):
        crosscheck.check_simulator(three, rec)


def test_our_cstr_reproduces_the_daisy_record_with_the_classic_activation(daisy):
    classic, ours = crosscheck.daisy_cstr_checks(daisy)
    assert classic.params == {"E_over_R": crosscheck.CLASSIC_E_OVER_R}
    assert ours.params == {"E_over_R": plants.get("cstr").E_over_R}
    # the record's own tolerance: a faithful simulator reaches about 98 %
    assert classic.reproduces, classic.fit_percent
    # and the activation temperature is what separates the two (deviation cstr_E_over_R)
    assert all(ours.fit_percent[n] < classic.fit_percent[n] for n in ("Ca", "T"))


def test_the_command_writes_what_the_report_shows(daisy, tmp_path):
    out = tmp_path / "crosscheck"
    assert "has not run" in crosscheck_section(out)
    assert cli.main(["--data-dir", daisy.meta["file"], "--out", str(out)]) == 0
    numbers = json.loads((out / "daisy_cstr.json").read_text())
    assert numbers["record"]["samples"] == daisy.t.size
    assert [c["reproduces"] for c in numbers["checks"]] == [True, False]
    section = crosscheck_section(out)
    assert "| classic E/R = 10000 K" in section
    assert "(crosscheck/daisy_cstr.png)" in section
    assert "[`daisy_cstr.json`](crosscheck/daisy_cstr.json)" in section
