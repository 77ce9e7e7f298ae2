# SPDX-License-Identifier: Apache-2.0
"""Shared fixtures of the Python tests (run by ctest: tests/CMakeLists.txt sets LSKIT_CLI,
LSKIT_SOURCE_DIR and PYTHONPATH=build/python)."""

import os
import subprocess
from pathlib import Path

import pytest

SOURCE_DIR = Path(os.environ.get("LSKIT_SOURCE_DIR", Path(__file__).resolve().parents[2]))
CLI = os.environ.get("LSKIT_CLI", str(SOURCE_DIR / "build" / "bin" / "lskit"))

def run_cli(*args, check=True):
    r = subprocess.run([CLI, *map(str, args)], capture_output=True, text=True)
    if check and r.returncode != 0:
        raise AssertionError("lskit %s failed (%d): %s" % (" ".join(map(str, args)), r.returncode, r.stderr))
    return r


@pytest.fixture
def scenes():
    return SOURCE_DIR / "data" / "scenes"


@pytest.fixture
def schema():
    import json
    return json.loads((SOURCE_DIR / "data" / "scene.schema.json").read_text())
