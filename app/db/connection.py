"""Engines and transactions: the one place that opens database connections."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from functools import lru_cache
from typing import Any

import psycopg
from sqlalchemy import Connection, Engine, create_engine
from sqlalchemy.exc import InterfaceError, OperationalError

from app.db.settings import sqlalchemy_url
from app.errors import DatabaseUnavailable


@lru_cache(maxsize=8)
def engine_for(url: str) -> Engine:
    """The (cached) SQLAlchemy engine of ``url``, on psycopg 3."""
    return create_engine(sqlalchemy_url(url), pool_pre_ping=True)


@contextmanager
def transaction(url: str) -> Iterator[Connection]:
    """One transaction on ``url``; a connection failure becomes :class:`DatabaseUnavailable`."""
    try:
        with engine_for(url).begin() as connection:
            yield connection
    except (OperationalError, InterfaceError) as exc:  # unreachable, or the server went away mid-way
        raise DatabaseUnavailable(f"database unavailable: {exc.orig}") from exc


def driver_cursor(connection: Connection) -> psycopg.Cursor[Any]:
    """A psycopg cursor inside ``connection``'s transaction (for COPY and statements composed with
    :mod:`psycopg.sql`)."""
    driver = connection.connection.driver_connection
    assert driver is not None
    return driver.cursor()
