"""Request body caps and deadlines, enforced while the body streams in (before any handler holds it).

FastAPI's own ``max_body_size`` answers a breach with a plain-text body; this middleware raises an
``HTTPException(413)`` from ``receive`` instead, so the one error handler writes the usual JSON error. A
``Content-Length`` over the cap is refused at the first read, before a byte of the body is accepted; a
body without one (chunked) is counted as it arrives.

The same ``receive`` times the body: a client that sends nothing for ``idle_s`` or, after ``grace_s``,
averages less than ``min_rate`` bytes per second (a trickle of a byte a second holds a connection and a
spooled file for hours) gets ``408`` and its connection is closed.
"""

from __future__ import annotations

import asyncio
import time

from starlette.datastructures import Headers
from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send


class BodyLimit:
    """ASGI middleware: at most ``upload_bytes`` for ``POST`` to ``upload_path``, ``default_bytes`` else;
    each part of the body within ``idle_s`` of the last, at least ``min_rate`` bytes/s after ``grace_s``."""

    def __init__(
        self,
        app: ASGIApp,
        *,
        default_bytes: int,
        upload_path: str,
        upload_bytes: int,
        idle_s: float,
        min_rate: float,
        grace_s: float,
    ) -> None:
        self.app = app
        self.default_bytes, self.upload_path, self.upload_bytes = default_bytes, upload_path, upload_bytes
        self.idle_s, self.min_rate, self.grace_s = idle_s, min_rate, grace_s

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        upload = scope["method"] == "POST" and scope["path"].rstrip("/") == self.upload_path
        limit = self.upload_bytes if upload else self.default_bytes
        declared = Headers(scope=scope).get("content-length")
        too_long = declared is not None and declared.isdigit() and int(declared) > limit
        received, began = 0, time.monotonic()

        def too_large() -> HTTPException:
            return HTTPException(413, f"request body exceeds the limit of {limit} bytes")

        def too_slow(why: str) -> HTTPException:
            return HTTPException(408, f"request body too slow: {why}", headers={"Connection": "close"})

        async def limited_receive() -> Message:
            nonlocal received
            if too_long:
                raise too_large()
            try:
                message = await asyncio.wait_for(receive(), timeout=self.idle_s)
            except TimeoutError:
                raise too_slow(f"nothing arrived for {self.idle_s:g} s") from None
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    raise too_large()
                elapsed = time.monotonic() - began
                if message.get("more_body") and elapsed > self.grace_s and received < self.min_rate * elapsed:
                    raise too_slow(f"{received} bytes in {elapsed:.0f} s, below {self.min_rate:g} bytes/s")
            return message

        await self.app(scope, limited_receive, send)
