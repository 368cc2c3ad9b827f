"""What every octonav command shares: exit statuses, one-line errors, the ``--db`` option."""

from __future__ import annotations

import importlib.util
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Annotated, NoReturn

import typer

from app.errors import InvalidConfig, NoRoute, OctonavError

EXIT_BAD_INPUT = 2
EXIT_NO_ROUTE = 3

DbOption = Annotated[
    str | None, typer.Option("--db", help="database URL (default 'auto': DATABASE_URL or the embedded one)")
]


def fail(error: OctonavError) -> NoReturn:
    """Print one clear line on stderr and exit with the documented status (3 no route, 2 bad input)."""
    message = str(error).replace("\n", " ")
    print(f"octonav: error: {message}", file=sys.stderr)
    raise typer.Exit(EXIT_NO_ROUTE if isinstance(error, NoRoute) else EXIT_BAD_INPUT)


@contextmanager
def user_errors() -> Iterator[None]:
    """Turn an OctonavError raised inside the block into :func:`fail`."""
    try:
        yield
    except OctonavError as error:
        fail(error)


def resolve_db(url: str | None) -> str:
    """``--db auto`` (or no ``--db``) means the configured database (DATABASE_URL or the embedded cluster)."""
    from app.db.settings import database_url

    return database_url(None if url in (None, "auto") else url)


def require_extra(extra: str, modules: tuple[str, ...], what: str) -> None:
    """Raise :class:`InvalidConfig` naming ``pip install 'octonav[extra]'`` when one of ``modules`` is missing
    (a command of an optional part is then one line and exit 2, like any bad input)."""
    missing = [m for m in modules if importlib.util.find_spec(m) is None]
    if missing:
        raise InvalidConfig(
            f"{what} need the [{extra}] extra (missing {', '.join(missing)}): pip install 'octonav[{extra}]'"
        )
