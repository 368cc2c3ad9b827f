"""API keys: one organisation per key; only the SHA-256 of a key is stored."""

from __future__ import annotations

import hashlib
import secrets
from typing import Any

from sqlalchemy import func, insert, select, update

from app.db import tables
from app.db.connection import transaction
from app.errors import NotFound

#: every key starts with this, so a leaked key is recognisable in logs and secret scanners
KEY_PREFIX = "onv_"
#: characters of a key stored in clear (``api_keys.prefix``) to tell keys apart in listings
SHOWN_PREFIX_CHARS = 12


def key_sha256(key: str) -> str:
    """Hex SHA-256 of an API key: the only form in which a key is stored."""
    return hashlib.sha256(key.encode()).hexdigest()


def create_api_key(url: str, organisation: str, label: str | None = None) -> str:
    """Create an API key for ``organisation`` and return it in clear; this is the only time it is known.

    Raises
    ------
    ValueError
        If ``organisation`` is empty.
    """
    if not organisation.strip():
        raise ValueError("organisation must not be empty")
    key = KEY_PREFIX + secrets.token_urlsafe(32)
    with transaction(url) as connection:
        connection.execute(
            insert(tables.api_keys).values(
                organisation=organisation,
                prefix=key[:SHOWN_PREFIX_CHARS],
                key_sha256=key_sha256(key),
                label=label,
            )
        )
    return key


def organisation_for_key(url: str, key: str) -> str | None:
    """The organisation of an unrevoked key, None for an unknown or revoked one."""
    return organisation_for_key_sha256(url, key_sha256(key))


def organisation_for_key_sha256(url: str, sha256: str) -> str | None:
    """:func:`organisation_for_key` by the key's hash."""
    keys = tables.api_keys
    query = select(keys.c.organisation).where(keys.c.key_sha256 == sha256, keys.c.revoked_at.is_(None))
    with transaction(url) as connection:
        return connection.execute(query).scalar_one_or_none()


def list_api_keys(url: str, organisation: str | None = None) -> list[dict[str, Any]]:
    """Prefix, organisation, label and dates of every key (never the key or its hash)."""
    keys = tables.api_keys
    query = select(keys.c.prefix, keys.c.organisation, keys.c.label, keys.c.created_at, keys.c.revoked_at)
    if organisation is not None:
        query = query.where(keys.c.organisation == organisation)
    with transaction(url) as connection:
        return [dict(row) for row in connection.execute(query.order_by(keys.c.id)).mappings()]


def revoke_api_key(url: str, prefix: str) -> None:
    """Revoke the key whose shown prefix is ``prefix``.

    Raises
    ------
    NotFound
        No unrevoked key has this prefix.
    """
    keys = tables.api_keys
    statement = (
        update(keys).where(keys.c.prefix == prefix, keys.c.revoked_at.is_(None)).values(revoked_at=func.now())
    )
    with transaction(url) as connection:
        if connection.execute(statement).rowcount == 0:
            raise NotFound(f"no active API key with prefix {prefix!r}")
