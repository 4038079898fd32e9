"""Writing result files so that a reader never sees half of one."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np


def save_npz_atomic(path, arrays: dict, *, compressed: bool = False) -> None:
    """Write ``arrays`` to ``path`` (.npz) through a temporary file in the same folder, renamed at the end."""
    path = Path(path)
    handle, temporary = tempfile.mkstemp(suffix=".npz.part", dir=path.parent)
    os.close(handle)
    try:
        with open(temporary, "wb") as file:
            (np.savez_compressed if compressed else np.savez)(file, **arrays)
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.remove(temporary)
