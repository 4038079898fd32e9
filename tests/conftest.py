import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

# tools/testenv.py sets this in the Blender versions between the oldest and the newest of the
# matrix: there only the tests of Blender's own API run (actions and slots, the importer, Rigify,
# the panel, the installed extension); the `ends` tests run in the oldest and the newest.
MATRIX_PART = os.environ.get("ASSIMILATE_MATRIX_PART", "whole")


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "ends: a test of the engine or the command line's own checks, run through Blender: "
        "it runs in the oldest and the newest Blender of the matrix (tools/testenv.py), not in those between")


def pytest_collection_modifyitems(config, items):
    if MATRIX_PART != "middle":
        return
    skip = pytest.mark.skip(reason="an `ends` test: runs in the oldest and the newest Blender of the matrix")
    for item in items:
        if item.get_closest_marker("ends"):
            item.add_marker(skip)


_EXIT_STATUS = [0]


def pytest_sessionfinish(session, exitstatus):
    _EXIT_STATUS[0] = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    """End a process that imported bpy without running its C++ static destructors: once Rigify has
    been enabled (and disabled again), the bpy module of Blender 4.2 crashes there and 4.5's hangs
    for ever (its delayed file-close thread), after every test has passed. The report and the
    junit file are written by then."""
    if "bpy" in sys.modules:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_EXIT_STATUS[0])
