"""The arrays files the motion library's cache is written in: a JSON header and numeric arrays in
one file, read in one go, checked by a checksum."""
from __future__ import annotations

import json
import os
import zlib

import numpy as np

from .outputs import write_atomic

ARRAYS_MAGIC = b"ASSIMAR2"  # then the JSON document's length and a CRC-32 (uint64 each, little-endian), ...
_ALIGN = 64  # bytes: the data and every array in it start on a multiple of this
_HEAD = len(ARRAYS_MAGIC) + 16  # the magic word, the JSON document's length and the checksum


def _padded(size: int) -> int:
    return -(-size // _ALIGN) * _ALIGN


def save_arrays_atomic(path, header: dict, arrays: dict) -> None:
    """Write a JSON-able ``header`` and named numeric ``arrays`` to one file, atomically
    (:func:`outputs.write_atomic`), for :func:`load_arrays`.

    Layout: :data:`ARRAYS_MAGIC`, the length of a JSON document (``{"header": ..., "arrays":
    [[name, dtype, shape, offset], ...]}``, padded with spaces so that the data starts on a
    multiple of 64 bytes), the CRC-32 of everything after it, the document, then each array's
    bytes in C order, each starting on a multiple of 64 bytes. Unlike an .npz (a zip), reading it
    is one read and one checksum: the whole file is copied into memory once and every array is a
    view of that copy.
    """
    arrays = {name: np.asarray(value, order="C") for name, value in arrays.items()}
    table, offset = [], 0
    for name, value in arrays.items():
        if value.dtype.kind not in "biuf":
            raise TypeError(f"array '{name}' is not numeric ({value.dtype})")
        table.append([name, value.dtype.str, list(value.shape), offset])
        offset += _padded(value.nbytes)
    document = json.dumps({"header": header, "arrays": table}, allow_nan=False).encode()
    document = document.ljust(_padded(_HEAD + len(document)) - _HEAD)
    blocks = [document]
    for value in arrays.values():
        blocks += [value.tobytes(), b"\0" * (_padded(value.nbytes) - value.nbytes)]
    checksum = 0
    for block in blocks:
        checksum = zlib.crc32(block, checksum)

    def write(file) -> None:
        file.write(ARRAYS_MAGIC + len(document).to_bytes(8, "little") + checksum.to_bytes(8, "little"))
        for block in blocks:
            file.write(block)

    write_atomic(path, write)


def _document_length(start: bytes, path) -> tuple:
    """``(the JSON document's length, the checksum)``, from a file's first :data:`_HEAD` bytes
    (``ValueError`` if the file is not an arrays file)."""
    if len(start) < _HEAD or start[:len(ARRAYS_MAGIC)] != ARRAYS_MAGIC:
        raise ValueError(f"{path}: not an arrays file")
    at = len(ARRAYS_MAGIC)
    return int.from_bytes(start[at:at + 8], "little"), int.from_bytes(start[at + 8:_HEAD], "little")


def _document(raw: bytes, path) -> tuple:
    """``(header, table)`` of a file's JSON document (``ValueError`` if it is not one)."""
    try:
        document = json.loads(raw.decode())
        return document["header"], list(document["arrays"])
    except (KeyError, TypeError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: unreadable table ({error})") from None


def read_header(path) -> dict:
    """The header of a file written by :func:`save_arrays_atomic`, reading nothing else (its arrays
    are not checked: :func:`load_arrays` does that). ``ValueError`` if it is not one; ``OSError``
    if it cannot be read."""
    with open(path, "rb") as file:
        length, _ = _document_length(file.read(_HEAD), path)
        return _document(file.read(length), path)[0]


def load_arrays(path) -> tuple:
    """``(header, {name: array})`` of a file written by :func:`save_arrays_atomic`; the arrays are
    writable views of one copy of the file. A file that is not one, whose checksum does not match
    (damaged, however well formed) or whose size is not what its table says (cut short, or
    longer), raises ``ValueError``; one that cannot be read, ``OSError``."""
    with open(path, "rb") as file:
        data = np.empty(os.fstat(file.fileno()).st_size, np.uint8)  # not zeroed: the read fills it
        if file.readinto(data) != len(data):
            raise ValueError(f"{path}: changed while being read")
    length, checksum = _document_length(data[:_HEAD].tobytes(), path)
    if length > len(data) - _HEAD:
        raise ValueError(f"{path}: cut short")
    if zlib.crc32(data[_HEAD:]) != checksum:
        raise ValueError(f"{path}: its checksum does not match its contents (damaged)")
    header, table = _document(data[_HEAD:_HEAD + length].tobytes(), path)
    start, arrays = _HEAD + length, {}
    try:
        for name, dtype, shape, offset in table:
            dtype, shape, at = np.dtype(dtype), tuple(int(n) for n in shape), start + int(offset)
            size = int(np.prod(shape)) * dtype.itemsize
            if dtype.kind not in "biuf" or min(shape, default=0) < 0 or at < start or at + size > len(data):
                raise ValueError(f"{path}: array '{name}' lies outside the file")
            arrays[str(name)] = data[at:at + size].view(dtype).reshape(shape)
    except TypeError as error:  # a table row that is not [name, dtype, shape, offset]
        raise ValueError(f"{path}: unreadable table ({error})") from None
    end = start + sum(_padded(a.nbytes) for a in arrays.values())
    if end != len(data):
        raise ValueError(f"{path}: {len(data)} bytes where its table says {end}")
    return header, arrays
