"""Ruff's pyflakes checks (pyproject.toml) find nothing in the package, the tests and the tools:
no unused import or variable, no undefined name, no redefinition."""
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
CHECKED = ("assimilate", "tests", "tools")


def test_ruff_finds_nothing_in_the_package_the_tests_and_the_tools():
    if importlib.util.find_spec("ruff") is None:
        pytest.skip("ruff is not installed in this environment (tools/requirements/lint.txt: "
                    "python3 tools/testenv.py ensure engine)")
    result = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "--output-format", "concise",
                             *CHECKED], cwd=REPO, capture_output=True, text=True)
    if result.returncode != 0:
        pytest.fail("ruff check found:\n" + result.stdout + result.stderr, pytrace=False)
