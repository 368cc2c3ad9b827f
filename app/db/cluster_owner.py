"""Who runs the embedded cluster's server binaries: the caller, or the ``postgres`` user when invoked as root.

PostgreSQL refuses to run as root, so as root every server binary runs as ``postgres`` (``runuser``), which
then owns the data dir and must be able to traverse its parents.
"""

from __future__ import annotations

import os
import pwd
import shutil
import subprocess
from pathlib import Path

from app.db.pg_binaries import APT_HINT
from app.errors import DatabaseUnavailable

SUPERUSER = "postgres"


def running_as_root() -> bool:
    """Whether this process runs as root (and so must hand the cluster to ``postgres``)."""
    return os.geteuid() == 0


def _owner_prefix() -> list[str]:
    """Command prefix that runs a server binary as the cluster owner."""
    if not running_as_root():
        return []
    try:
        pwd.getpwnam(SUPERUSER)
    except KeyError:
        raise DatabaseUnavailable(
            f"running as root but there is no '{SUPERUSER}' user to own the embedded cluster; "
            f"install it with `{APT_HINT}` or set DATABASE_URL"
        ) from None
    if shutil.which("runuser"):
        return ["runuser", "-u", SUPERUSER, "--"]
    return ["setpriv", f"--reuid={SUPERUSER}", f"--regid={SUPERUSER}", "--init-groups", "--"]


def owner_can_reach(directory: Path) -> bool:
    """Whether the cluster owner can traverse ``directory`` (or its nearest existing ancestor)."""
    if not running_as_root():
        return True
    while not directory.exists() and directory != directory.parent:
        directory = directory.parent
    return subprocess.run([*_owner_prefix(), "test", "-x", str(directory)], cwd="/").returncode == 0


def run_as_owner(args: list[str], *, check: bool = True) -> subprocess.CompletedProcess[str]:
    """Run a server binary as the cluster owner, capturing its output.

    Raises
    ------
    DatabaseUnavailable
        If ``check`` and the command exits non-zero (the message carries its stderr).
    """
    # cwd=/ because the owner may not be allowed into the caller's working directory
    done = subprocess.run([*_owner_prefix(), *args], cwd="/", capture_output=True, text=True)
    if check and done.returncode != 0:
        raise DatabaseUnavailable(
            f"{Path(args[0]).name} failed (exit {done.returncode}): {(done.stderr or done.stdout).strip()}"
        )
    return done


def give_to_owner(path: Path) -> None:
    """Make the cluster owner own ``path`` (a no-op unless running as root)."""
    if running_as_root():
        entry = pwd.getpwnam(SUPERUSER)
        os.chown(path, entry.pw_uid, entry.pw_gid)
