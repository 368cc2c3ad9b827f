"""The embedded default: a private PostgreSQL + PostGIS cluster in ``./.pgdata``.

When ``DATABASE_URL`` is not set, octonav runs its own cluster so that ``make demo`` and ``make test`` need
nothing but the Debian packages ``postgresql-15`` and ``postgresql-15-postgis-3``. Layout of the data dir::

    .pgdata/            owned by the cluster owner, mode 0700
      octonav.json      port, user, password, database (the URL is built from it)
      lock              flock() taken while a process starts or stops the cluster
      cluster/          the PostgreSQL data directory (initdb), incl. server.log and octonav.conf

The server listens on 127.0.0.1 only, on a free port chosen at first start and kept across restarts (it
moves only when another program holds it; connections of the last run in TIME_WAIT do not count), with a
random password, and without a Unix socket (socket paths are length-limited and
another user's socket directory may not be writable).

When invoked as root every server binary runs as the ``postgres`` user (``app.db.cluster_owner``), which
must be able to traverse the data dir's parents; when it cannot reach the default ``.pgdata`` (a clone
under ``/root``, say), the cluster lives in ``/var/tmp/octonav-pgdata-<hash>`` and ``.pgdata`` is a
symlink to it.

Command line: ``python -m app.db.embedded start|stop|status|url|destroy``.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import secrets
import shutil
import socket
import sys
from collections.abc import Iterator
from pathlib import Path

import psycopg

from app.db.cluster_owner import SUPERUSER, give_to_owner, owner_can_reach, run_as_owner
from app.db.pg_binaries import check_postgis, find_bindir
from app.db.postmaster import clear_stale_pid, is_running
from app.errors import DatabaseUnavailable

DATABASE_NAME = "octonav"
DATA_DIR_ENV = "OCTONAV_PGDATA"
"""Environment variable overriding the data dir (relative paths are relative to the current directory)."""
START_TIMEOUT_S = 60

# Server settings for a private development cluster. synchronous_commit=off keeps crash safety (only the
# last commits may be lost) but makes small transactions cheap; wal_level=minimal lets COPY skip WAL for
# tables created in the same transaction.
_SERVER_SETTINGS = {
    "listen_addresses": "'127.0.0.1'",
    "unix_socket_directories": "''",
    "synchronous_commit": "off",
    "wal_level": "minimal",
    "max_wal_senders": "0",
    "max_wal_size": "'2GB'",
}


def project_root() -> Path:
    """The source checkout holding this package (editable install), else the current directory."""
    checkout = Path(__file__).resolve().parents[2]
    return checkout if (checkout / "pyproject.toml").is_file() else Path.cwd()


def data_dir(path: str | os.PathLike[str] | None = None) -> Path:
    """Resolve the data dir: ``path`` > ``$OCTONAV_PGDATA`` > ``<project root>/.pgdata`` (real path).

    Raises
    ------
    DatabaseUnavailable
        If running as root and the ``postgres`` user cannot reach an explicitly chosen directory.
    """
    chosen = path if path is not None else os.environ.get(DATA_DIR_ENV)
    if chosen is not None:
        target = Path(chosen).expanduser().absolute()
        if not owner_can_reach(target.parent):
            raise DatabaseUnavailable(
                f"the '{SUPERUSER}' user cannot reach {target.parent} (a parent lacks o+x); choose a "
                f"data dir outside it with {DATA_DIR_ENV}=/var/tmp/octonav-pgdata or set DATABASE_URL"
            )
        return target.resolve()
    default = project_root() / ".pgdata"
    if default.is_symlink() or owner_can_reach(default.parent):
        return default.resolve()
    digest = hashlib.sha1(str(default).encode()).hexdigest()[:12]
    fallback = Path("/var/tmp") / f"octonav-pgdata-{digest}"
    fallback.mkdir(mode=0o700, exist_ok=True)
    default.symlink_to(fallback, target_is_directory=True)
    return fallback


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _port_is_free(port: int) -> bool:
    """Whether PostgreSQL can listen on ``port``: nothing else is bound to it.

    The probe sets ``SO_REUSEADDR`` as the postmaster does, so the connections of the cluster's own last
    run that linger in TIME_WAIT do not count: a restarted cluster keeps its port, and clients that
    remember the URL reconnect to it.
    """
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(("127.0.0.1", port))
        except OSError:
            return False
        return True


@contextlib.contextmanager
def _locked(root: Path) -> Iterator[None]:
    """Serialise start/stop between processes (pytest and ``make db`` may race)."""
    with open(root / "lock", "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _read_state(root: Path) -> dict[str, object]:
    return dict(json.loads((root / "octonav.json").read_text()))


def _write_state(root: Path, state: dict[str, object]) -> None:
    path = root / "octonav.json"
    path.touch(mode=0o600)
    path.write_text(json.dumps(state, indent=2) + "\n")
    give_to_owner(path)


def _write_server_conf(cluster: Path, port: int) -> None:
    settings = {**_SERVER_SETTINGS, "port": str(port)}
    conf = cluster / "octonav.conf"
    conf.write_text("".join(f"{name} = {value}\n" for name, value in settings.items()))
    give_to_owner(conf)


def _initdb(root: Path, bindir: Path) -> None:
    password = secrets.token_urlsafe(24)
    pwfile = root / "initdb.pw"
    pwfile.touch(mode=0o600)
    pwfile.write_text(password + "\n")
    give_to_owner(pwfile)
    try:
        run_as_owner(
            [
                str(bindir / "initdb"),
                "-D",
                str(root / "cluster"),
                "-U",
                SUPERUSER,
                "-A",
                "scram-sha-256",
                f"--pwfile={pwfile}",
                "-E",
                "UTF8",
                "--no-locale",
                "--no-sync",
            ]
        )
    finally:
        pwfile.unlink()
    with open(root / "cluster" / "postgresql.conf", "a") as conf:
        conf.write("\ninclude_if_exists = 'octonav.conf'\n")
    port = _free_port()
    _write_server_conf(root / "cluster", port)
    _write_state(root, {"port": port, "user": SUPERUSER, "password": password, "database": DATABASE_NAME})


def _url(state: dict[str, object], database: str) -> str:
    return f"postgresql://{state['user']}:{state['password']}@127.0.0.1:{state['port']}/{database}"


def _start(root: Path, bindir: Path) -> None:
    state = _read_state(root)
    if not _port_is_free(int(str(state["port"]))):
        state["port"] = _free_port()
        _write_server_conf(root / "cluster", int(str(state["port"])))
        _write_state(root, state)
    log = root / "cluster" / "server.log"
    done = run_as_owner(
        [
            str(bindir / "pg_ctl"),
            "start",
            "-D",
            str(root / "cluster"),
            "-l",
            str(log),
            "-w",
            "-t",
            str(START_TIMEOUT_S),
            "-s",
        ],
        check=False,
    )
    if done.returncode != 0:
        tail = log.read_text(errors="replace").splitlines()[-5:] if log.exists() else []
        raise DatabaseUnavailable(
            f"the embedded PostgreSQL in {root} did not start: {done.stderr.strip()} {' | '.join(tail)}"
        )


def _create_database(state: dict[str, object]) -> None:
    try:
        with psycopg.connect(_url(state, "postgres"), autocommit=True, connect_timeout=10) as conn:
            exists = conn.execute("SELECT 1 FROM pg_database WHERE datname = %s", (DATABASE_NAME,)).fetchone()
            if not exists:
                conn.execute(f'CREATE DATABASE "{DATABASE_NAME}"')
        with psycopg.connect(_url(state, DATABASE_NAME), autocommit=True, connect_timeout=10) as conn:
            conn.execute("CREATE EXTENSION IF NOT EXISTS postgis")
    except psycopg.Error as exc:
        raise DatabaseUnavailable(f"embedded cluster is running but not usable: {exc}") from exc


def ensure_cluster(path: str | os.PathLike[str] | None = None) -> str:
    """Start (creating it first if needed) the embedded cluster and return its ``postgresql://`` URL.

    Idempotent: a running cluster is reused; a stopped one, or one left with a stale ``postmaster.pid`` after
    a crash, is started again. The database ``octonav`` with the ``postgis`` extension exists afterwards.

    Raises
    ------
    DatabaseUnavailable
        If the PostgreSQL or PostGIS packages are missing or the server cannot start.
    """
    bindir = find_bindir()
    check_postgis(bindir)
    root = data_dir(path)
    root.mkdir(mode=0o700, parents=True, exist_ok=True)
    give_to_owner(root)
    with _locked(root):
        if not (root / "cluster" / "PG_VERSION").is_file():
            _initdb(root, bindir)
        if not is_running(root / "cluster"):
            clear_stale_pid(root / "cluster", START_TIMEOUT_S)
            _start(root, bindir)
        state = _read_state(root)
    _create_database(state)
    return _url(state, DATABASE_NAME)


def cluster_url(path: str | os.PathLike[str] | None = None) -> str | None:
    """URL of the embedded cluster if it is running, else None (never starts it)."""
    root = data_dir(path)
    if not (root / "octonav.json").is_file() or not is_running(root / "cluster"):
        return None
    return _url(_read_state(root), DATABASE_NAME)


def stop_cluster(path: str | os.PathLike[str] | None = None) -> bool:
    """Stop the embedded cluster (fast shutdown); return whether it was running."""
    root = data_dir(path)
    if not (root / "cluster" / "PG_VERSION").is_file():
        return False
    bindir = find_bindir()
    with _locked(root):
        if not is_running(root / "cluster"):
            return False
        run_as_owner([str(bindir / "pg_ctl"), "stop", "-D", str(root / "cluster"), "-m", "fast", "-w", "-s"])
    return True


def destroy_cluster(path: str | os.PathLike[str] | None = None) -> None:
    """Stop the cluster and delete its data dir (and the ``.pgdata`` symlink pointing at it)."""
    stop_cluster(path)
    root = data_dir(path)
    shutil.rmtree(root, ignore_errors=True)
    link = project_root() / ".pgdata"
    if path is None and os.environ.get(DATA_DIR_ENV) is None and link.is_symlink():
        link.unlink()


def main(argv: list[str] | None = None) -> int:
    """``python -m app.db.embedded start|stop|status|url|destroy``; prints one line."""
    args = sys.argv[1:] if argv is None else argv
    command = args[0] if args else "start"
    try:
        if command == "start":
            print(ensure_cluster())
        elif command == "url":
            url = cluster_url()
            print(url or "embedded cluster is not running", file=sys.stdout if url else sys.stderr)
            return 0 if url else 1
        elif command == "status":
            print("running" if cluster_url() else "stopped")
        elif command == "stop":
            print("stopped" if stop_cluster() else "was not running")
        elif command == "destroy":
            destroy_cluster()
            print("removed")
        else:
            print(f"unknown command {command!r}; use start, stop, status, url or destroy", file=sys.stderr)
            return 2
    except DatabaseUnavailable as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
