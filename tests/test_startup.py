"""Start-up of the command line: the heavy libraries of later stages are not imported before reading begins.

``octonav process`` imports :mod:`app.cli` and then :mod:`app.pipeline` before its first stage; scipy,
skimage, the database and service libraries and laspy cost about 1.3 s there. The test checks the set of
modules imported (from ``python -X importtime``), not a time, so it does not flake on a loaded machine.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

#: top-level packages that no command may import at start-up (each is imported by the stage that uses it)
HEAVY_MODULES = (
    "scipy",
    "skimage",
    "sqlalchemy",
    "psycopg",
    "fastapi",
    "starlette",
    "uvicorn",
    "procrastinate",
    "pyproj",
    "laspy",
    "lazrs",
    "numba",
    "lxml",
    "plotly",
    "matplotlib",
    "trimesh",
    "shapely",
    "httpx",
)

ROOT = Path(__file__).resolve().parents[1]


def imported_modules(*args: str) -> set[str]:
    """Top-level names of the modules a fresh interpreter imports running ``python -X importtime ARGS``."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    run = subprocess.run(
        [sys.executable, "-X", "importtime", *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=120,
        check=False,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    names = set()
    for line in run.stderr.splitlines():
        if line.startswith("import time:") and "|" in line:
            name = line.rsplit("|", 1)[1].strip()
            names.add(name.split(".")[0])
    assert "app" in names, "importtime printed no app module"
    return names


@pytest.mark.parametrize(
    "args",
    [
        ("-c", "import app.cli, app.pipeline"),
        ("-m", "app.cli", "--help"),
        ("-m", "app.cli", "process", "--help"),
    ],
    ids=["import-pipeline", "help", "process-help"],
)
def test_start_up_imports_no_heavy_library(args: tuple[str, ...]) -> None:
    heavy = imported_modules(*args) & set(HEAVY_MODULES)
    assert not heavy, f"imported at start-up: {sorted(heavy)}"


@pytest.mark.slow  # a fresh interpreter imports scipy and the storeys stage
def test_the_check_sees_a_heavy_import() -> None:
    # the parser finds what a stage module imports, so the test above can fail
    assert "scipy" in imported_modules("-c", "import app.enrich.storeys")


@pytest.mark.slow  # a fresh interpreter imports every later stage
def test_later_stage_modules_import_in_the_background() -> None:
    code = (
        "import sys, app.pipeline as p; t = p.import_later_stages(); t.join(120); "
        "missing = [m for m in p.LATER_STAGE_MODULES if m not in sys.modules]; "
        "assert not missing, missing"
    )
    assert "scipy" in imported_modules("-c", code)
