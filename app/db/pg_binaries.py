"""Where the PostgreSQL server binaries and the PostGIS extension of the embedded cluster are installed."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

from app.errors import DatabaseUnavailable

PG_MAJOR = 15
BINDIR_ENV = "OCTONAV_PG_BINDIR"
"""Environment variable naming the directory holding initdb, pg_ctl and postgres."""
PG_LIB_DIR = Path("/usr/lib/postgresql")
"""Where Debian installs one ``<major>/bin`` per PostgreSQL version."""
APT_HINT = f"sudo apt-get install -y postgresql-{PG_MAJOR} postgresql-{PG_MAJOR}-postgis-3"


def find_bindir() -> Path:
    """Directory holding ``initdb``, ``pg_ctl`` and ``postgres`` (PostgreSQL 15 preferred).

    Raises
    ------
    DatabaseUnavailable
        If no PostgreSQL server binaries are installed.
    """
    candidates = [Path(os.environ[BINDIR_ENV])] if os.environ.get(BINDIR_ENV) else []
    candidates.append(PG_LIB_DIR / str(PG_MAJOR) / "bin")
    versions = [path for path in PG_LIB_DIR.glob("*/bin") if path.parent.name.isdigit()]
    candidates += sorted(versions, key=lambda path: int(path.parent.name), reverse=True)
    if on_path := shutil.which("initdb"):
        candidates.append(Path(on_path).resolve().parent)
    for bindir in candidates:
        if all((bindir / tool).is_file() for tool in ("initdb", "pg_ctl", "postgres")):
            return bindir
    raise DatabaseUnavailable(
        f"PostgreSQL server binaries (initdb, pg_ctl) not found in /usr/lib/postgresql/*/bin or PATH; "
        f"install them with `{APT_HINT}` (or point {BINDIR_ENV} at them, or set DATABASE_URL)"
    )


def check_postgis(bindir: Path) -> None:
    """Fail early, naming the package, when the PostgreSQL in ``bindir`` has no PostGIS extension.

    Raises
    ------
    DatabaseUnavailable
        If ``pg_config`` reports a share dir without ``extension/postgis.control``.
    """
    pg_config = bindir / "pg_config"
    if not pg_config.is_file():
        return  # cannot locate the share dir; CREATE EXTENSION will say what is missing
    sharedir = subprocess.run([str(pg_config), "--sharedir"], capture_output=True, text=True).stdout.strip()
    if sharedir and not (Path(sharedir) / "extension" / "postgis.control").is_file():
        raise DatabaseUnavailable(
            f"PostGIS is not installed for the PostgreSQL in {bindir} (no {sharedir}/extension/"
            f"postgis.control); install it with `{APT_HINT}` or set DATABASE_URL"
        )
