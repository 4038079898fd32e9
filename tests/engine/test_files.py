"""The arrays files the library's cache is written in: round trip, and what is refused."""
import numpy as np
import pytest

from assimilate.engine.files import load_arrays, read_header, save_arrays_atomic


def arrays():
    rng = np.random.default_rng(0)
    return {"reals": rng.normal(size=(4, 7, 3)), "ints": np.arange(5, dtype=np.int64),
            "flags": np.array([True, False, True]), "small": rng.normal(size=3).astype(np.float32),
            "one": np.float64(2.5), "planes": np.moveaxis(rng.normal(size=(3, 5, 2)), 0, -1)}  # not C-contiguous


def test_arrays_and_header_come_back_bit_for_bit_and_writable(tmp_path):
    path = tmp_path / "a.features"
    header = {"version": 3, "name": "walk", "slope": [0.5, -0.25], "meta": {"scheme": "cmu"}}
    save_arrays_atomic(path, header, arrays())
    got_header, got = load_arrays(path)
    assert got_header == header
    assert list(got) == list(arrays())
    for name, expected in arrays().items():
        assert got[name].dtype == expected.dtype and got[name].shape == expected.shape, name
        np.testing.assert_array_equal(got[name], expected, err_msg=name)
        assert got[name].flags.writeable and got[name].flags.aligned, name
    assert path.stat().st_size % 64 == 0 and not list(tmp_path.glob("*.part"))


@pytest.mark.parametrize("damage", [
    lambda data: data[: len(data) // 2],          # cut short
    lambda data: data[:12],                       # inside the length field
    lambda data: data + b"\0" * 64,              # longer than its table says
    lambda data: b"PK\x03\x04" + data[4:],        # not one (a zip's magic)
    lambda data: data[:24] + b"x" + data[25:],   # its table is not JSON
    lambda data: b"",
    lambda data: data[:-70] + bytes([data[-70] ^ 1]) + data[-69:],  # one bit of an array: still well formed
], ids=["half", "length", "longer", "magic", "table", "empty", "bit"])
def test_a_damaged_file_is_refused_with_a_value_error(tmp_path, damage):
    path = tmp_path / "a.features"
    save_arrays_atomic(path, {"version": 3}, arrays())
    path.write_bytes(damage(path.read_bytes()))
    with pytest.raises(ValueError):
        load_arrays(path)


def test_only_numeric_arrays_are_written_and_nothing_is_left_behind(tmp_path):
    path = tmp_path / "a.features"
    with pytest.raises(TypeError, match="not numeric"):
        save_arrays_atomic(path, {}, {"names": np.array(["a", "b"])})
    assert not list(tmp_path.iterdir())
    with pytest.raises(OSError):
        load_arrays(tmp_path / "missing.features")


def test_a_flipped_bit_is_caught_by_the_checksum_and_nothing_else(tmp_path):
    path = tmp_path / "a.features"
    save_arrays_atomic(path, {"version": 3}, arrays())
    data = bytearray(path.read_bytes())
    data[-70] ^= 1  # inside the last array: its size and table stay right
    path.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="checksum"):
        load_arrays(path)


def test_a_written_file_has_the_users_umask_mode(tmp_path):
    import os
    import stat

    mask = os.umask(0o022)
    try:
        save_arrays_atomic(tmp_path / "a.features", {}, arrays())
    finally:
        os.umask(mask)
    assert stat.S_IMODE((tmp_path / "a.features").stat().st_mode) == 0o644  # not mkstemp's 0600


def test_the_header_alone_is_read_without_the_arrays(tmp_path):
    path = tmp_path / "a.features"
    save_arrays_atomic(path, {"version": 3, "stamp": [10, 20]}, arrays())
    assert read_header(path) == {"version": 3, "stamp": [10, 20]}
    data = path.read_bytes()
    path.write_bytes(data[:24 + int(np.frombuffer(data[8:16], "<u8")[0])])  # the arrays cut off, the header kept
    assert read_header(path)["stamp"] == [10, 20]
    with pytest.raises(ValueError):
        load_arrays(path)
    path.write_bytes(b"PK\x03\x04" + bytes(40))
    with pytest.raises(ValueError):
        read_header(path)
