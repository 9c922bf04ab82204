"""Results files: round trips, refusal to overwrite, atomic replacement."""

from __future__ import annotations

import numpy as np
import pytest

from aerobat.io import OutputExistsError, Signal, atomic_output, read_h5, write_h5


def test_write_h5_round_trips_signals_units_and_attributes(tmp_path):
    signals = {
        "crank": Signal(np.linspace(0.0, 1.0, 5), "rad", "input crank angle"),
        "joints/j4": Signal(np.arange(10.0).reshape(5, 2), "m", "a joint"),
    }
    attrs = {"design": "ks7", "fdc_names": ["a", "b"], "fdc_a_m": 0.006, "points": 5}
    path = write_h5(tmp_path / "sub" / "r.h5", signals, attrs)
    back, back_attrs = read_h5(path)
    assert set(back) == set(signals)
    for name, sig in signals.items():
        np.testing.assert_array_equal(back[name].data, sig.data)
        assert back[name].units == sig.units
        assert back[name].description == sig.description
    assert back_attrs == attrs


def test_write_h5_refuses_an_existing_file_unless_asked(tmp_path):
    path = tmp_path / "r.h5"
    path.write_bytes(b"keep me")
    with pytest.raises(OutputExistsError) as err:
        write_h5(path, {"x": Signal(np.zeros(2), "m")}, {})
    assert err.value.path == path
    assert path.read_bytes() == b"keep me"
    write_h5(path, {"x": Signal(np.zeros(2), "m")}, {}, overwrite=True)
    assert read_h5(path)[0]["x"].units == "m"


def test_atomic_output_keeps_the_old_file_and_no_temporary_when_the_writer_fails(tmp_path):
    path = tmp_path / "f.txt"
    path.write_text("old")
    with pytest.raises(RuntimeError), atomic_output(path) as tmp:
        tmp.write_text("half")
        raise RuntimeError("writer crashed")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["f.txt"]


def test_atomic_output_writes_beside_the_target_then_replaces_it(tmp_path):
    path = tmp_path / "f.txt"
    with atomic_output(path) as tmp:
        assert tmp.parent == path.parent and tmp != path
        tmp.write_text("new")
        assert not path.exists()
    assert path.read_text() == "new"
