"""Which database octonav talks to: explicit URL > ``$DATABASE_URL`` > the embedded cluster.

psycopg 3 everywhere: SQLAlchemy gets ``postgresql+psycopg://``, psycopg itself the plain libpq form.
"""

from __future__ import annotations

import os

from app.db.embedded import ensure_cluster

DATABASE_URL_ENV = "DATABASE_URL"

_LIBPQ_SCHEMES = ("postgresql://", "postgres://")


def psycopg_url(url: str) -> str:
    """The libpq form (``postgresql://``) of a PostgreSQL URL given in any common spelling.

    >>> psycopg_url("postgresql+psycopg://u@h/db")
    'postgresql://u@h/db'
    """
    scheme, sep, rest = url.partition("://")
    if not sep or scheme.split("+")[0] not in ("postgresql", "postgres"):
        return url  # a libpq keyword/value string ("host=... dbname=...") or a service name
    return f"postgresql://{rest}"


def sqlalchemy_url(url: str) -> str:
    """The SQLAlchemy form (``postgresql+psycopg://``) that selects the psycopg 3 driver.

    >>> sqlalchemy_url("postgres://u@h/db")
    'postgresql+psycopg://u@h/db'
    """
    plain = psycopg_url(url)
    if not plain.startswith(_LIBPQ_SCHEMES):
        raise ValueError(f"not a PostgreSQL URL: {url!r}")
    return "postgresql+psycopg://" + plain.partition("://")[2]


def database_url(explicit: str | None = None) -> str:
    """The libpq URL to use: ``explicit`` > ``$DATABASE_URL`` > the embedded cluster (started if needed).

    Raises
    ------
    DatabaseUnavailable
        If neither URL is given and the embedded cluster cannot be set up.
    """
    if explicit:
        return psycopg_url(explicit)
    if from_env := os.environ.get(DATABASE_URL_ENV):
        return psycopg_url(from_env)
    return ensure_cluster()
