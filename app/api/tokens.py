"""Short-lived signed view tokens: what a browser page carries instead of an API key.

A token names the SHA-256 of the key that asked for it (the form in which keys are stored), one building
and an expiry, signed with HMAC-SHA256 under the server's secret::

    <base64url(key_sha256 "." building_public_id "." expires_unix)> "." <base64url(hmac)>

It grants what the key grants on that building only, until it expires or the key is revoked (every use
checks the key like a request carrying it). Every API process of one deployment must share the secret:
``$OCTONAV_TOKEN_SECRET``, or else a file ``token.secret`` in the shared data directory made on first use.
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import hmac
import os
import secrets
import time
from dataclasses import dataclass
from pathlib import Path

from app import storage
from app.errors import Unauthorized

SECRET_FILE = "token.secret"
SECRET_BYTES = 32


@dataclass(frozen=True)
class ViewGrant:
    """What a valid token grants: the key (by its hash) and the building."""

    key_sha256: str
    building_id: str
    """Public id of the building."""
    expires_unix: int


def _b64(data: bytes) -> str:
    return base64.urlsafe_b64encode(data).decode().rstrip("=")


def _unb64(text: str) -> bytes:
    return base64.urlsafe_b64decode(text + "=" * (-len(text) % 4))


def load_secret(explicit: str | None) -> bytes:
    """``explicit`` (``$OCTONAV_TOKEN_SECRET``) or the data directory's ``token.secret``, created once
    (mode 0600, by an exclusive create so concurrent processes agree on one)."""
    if explicit:
        return explicit.encode()
    path = storage.data_root() / SECRET_FILE
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        except FileExistsError:
            pass
        else:
            with os.fdopen(descriptor, "w") as out:
                out.write(secrets.token_urlsafe(SECRET_BYTES))
    secret = Path(path).read_text().strip()
    if not secret:  # another process is writing it right now
        time.sleep(0.05)
        secret = Path(path).read_text().strip()
    return secret.encode()


def issue(secret: bytes, key_sha256: str, building_id: str, ttl_s: float) -> tuple[str, int]:
    """A token for the building of public id ``building_id`` under the key of ``key_sha256``; returns it
    and its expiry (unix s)."""
    expires = int(time.time() + ttl_s)
    body = _b64(f"{key_sha256}.{building_id}.{expires}".encode())
    signature = _b64(hmac.new(secret, body.encode(), hashlib.sha256).digest())
    return f"{body}.{signature}", expires


def verify(secret: bytes, token: str) -> ViewGrant:
    """The grant of a valid, unexpired token.

    Raises
    ------
    Unauthorized
        A token that was not signed with ``secret``, is malformed or has expired.
    """
    body, _, signature = token.partition(".")
    expected = _b64(hmac.new(secret, body.encode(), hashlib.sha256).digest())
    if not signature or not hmac.compare_digest(signature.encode(), expected.encode()):
        raise Unauthorized("invalid view token")
    try:
        key_hash, building, expires = _unb64(body).decode().split(".")
        grant = ViewGrant(key_hash, building, int(expires))
    except (binascii.Error, UnicodeDecodeError, ValueError) as exc:
        raise Unauthorized("invalid view token") from exc
    if grant.expires_unix < time.time():
        raise Unauthorized("the view token has expired; open the viewer again")
    return grant
