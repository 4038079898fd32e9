"""Writing result files so that a reader never sees half of one, and the array files the caches use."""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

ARRAYS_MAGIC = b"ASSIMARR"  # then the JSON document's length (uint64, little-endian), the document, the data
_ALIGN = 64  # bytes: the data and every array in it start on a multiple of this


def _write_atomic(path, suffix: str, write) -> None:
    """``write(file)`` into a temporary file in ``path``'s folder, renamed to ``path`` at the end."""
    path = Path(path)
    handle, temporary = tempfile.mkstemp(suffix=suffix, dir=path.parent)
    os.close(handle)
    try:
        with open(temporary, "wb") as file:
            write(file)
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.remove(temporary)


def save_npz_atomic(path, arrays: dict, *, compressed: bool = False) -> None:
    """Write ``arrays`` to ``path`` (.npz) through a temporary file in the same folder, renamed at the end."""
    _write_atomic(path, ".npz.part", lambda file: (np.savez_compressed if compressed else np.savez)(file, **arrays))


def _padded(size: int) -> int:
    return -(-size // _ALIGN) * _ALIGN


def save_arrays_atomic(path, header: dict, arrays: dict) -> None:
    """Write a JSON-able ``header`` and named numeric ``arrays`` to one file, atomically (as
    :func:`save_npz_atomic`), for :func:`load_arrays`.

    Layout: :data:`ARRAYS_MAGIC`, the length of a JSON document (``{"header": ..., "arrays":
    [[name, dtype, shape, offset], ...]}``, padded with spaces so that the data starts on a
    multiple of 64 bytes), then each array's bytes in C order, each starting on a multiple of 64
    bytes. Unlike an .npz (a zip), reading it is one read and no checksum: the whole file is
    copied into memory once and every array is a view of that copy.
    """
    arrays = {name: np.asarray(value, order="C") for name, value in arrays.items()}
    table, offset = [], 0
    for name, value in arrays.items():
        if value.dtype.kind not in "biuf":
            raise TypeError(f"array '{name}' is not numeric ({value.dtype})")
        table.append([name, value.dtype.str, list(value.shape), offset])
        offset += _padded(value.nbytes)
    document = json.dumps({"header": header, "arrays": table}).encode()
    start = _padded(len(ARRAYS_MAGIC) + 8 + len(document))
    document = document.ljust(start - len(ARRAYS_MAGIC) - 8)

    def write(file) -> None:
        file.write(ARRAYS_MAGIC + np.uint64(len(document)).astype("<u8").tobytes() + document)
        for value in arrays.values():
            file.write(value.tobytes())
            file.write(b"\0" * (_padded(value.nbytes) - value.nbytes))

    _write_atomic(path, ".part", write)


def read_header(path) -> dict:
    """The header of a file written by :func:`save_arrays_atomic`, reading nothing else (its arrays
    are not checked: :func:`load_arrays` does that). ``ValueError`` if it is not one; ``OSError``
    if it cannot be read."""
    head = len(ARRAYS_MAGIC) + 8
    with open(path, "rb") as file:
        start = file.read(head)
        if len(start) < head or start[:len(ARRAYS_MAGIC)] != ARRAYS_MAGIC:
            raise ValueError(f"{path}: not an arrays file")
        length = int(np.frombuffer(start, "<u8", 1, len(ARRAYS_MAGIC))[0])
        document = file.read(length)
    try:
        return json.loads(document.decode())["header"]
    except (KeyError, TypeError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: unreadable table ({error})") from None


def load_arrays(path) -> tuple:
    """``(header, {name: array})`` of a file written by :func:`save_arrays_atomic`; the arrays are
    writable views of one copy of the file. A file that is not one, or whose size is not what its
    table says (cut short, or longer), raises ``ValueError``; one that cannot be read, ``OSError``."""
    with open(path, "rb") as file:
        data = np.empty(os.fstat(file.fileno()).st_size, np.uint8)  # not zeroed: the read fills it
        if file.readinto(data) != len(data):
            raise ValueError(f"{path}: changed while being read")
    head = len(ARRAYS_MAGIC) + 8
    if len(data) < head or data[:len(ARRAYS_MAGIC)].tobytes() != ARRAYS_MAGIC:
        raise ValueError(f"{path}: not an arrays file")
    length = int(data[len(ARRAYS_MAGIC):head].view("<u8")[0])
    if length > len(data) - head:
        raise ValueError(f"{path}: cut short")
    try:
        document = json.loads(data[head:head + length].tobytes().decode())
        header, table = document["header"], document["arrays"]
        start, arrays = head + length, {}
        for name, dtype, shape, offset in table:
            dtype, shape, at = np.dtype(dtype), tuple(int(n) for n in shape), start + int(offset)
            size = int(np.prod(shape)) * dtype.itemsize
            if dtype.kind not in "biuf" or min(shape, default=0) < 0 or at < start or at + size > len(data):
                raise ValueError(f"{path}: array '{name}' lies outside the file")
            arrays[str(name)] = data[at:at + size].view(dtype).reshape(shape)
        end = start + sum(_padded(a.nbytes) for a in arrays.values())
    except (KeyError, TypeError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: unreadable table ({error})") from None
    if end != len(data):
        raise ValueError(f"{path}: {len(data)} bytes where its table says {end}")
    return header, arrays
