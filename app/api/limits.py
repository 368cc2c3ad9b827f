"""Request body caps, enforced while the body streams in (before any handler holds it).

FastAPI's own ``max_body_size`` answers a breach with a plain-text body; this middleware raises an
``HTTPException(413)`` from ``receive`` instead, so the one error handler writes the usual JSON error. A
``Content-Length`` over the cap is refused at the first read, before a byte of the body is accepted; a
body without one (chunked) is counted as it arrives.
"""

from __future__ import annotations

from starlette.datastructures import Headers
from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send


class BodyLimit:
    """ASGI middleware: at most ``upload_bytes`` for ``POST`` to ``upload_path``, ``default_bytes`` else."""

    def __init__(self, app: ASGIApp, *, default_bytes: int, upload_path: str, upload_bytes: int) -> None:
        self.app = app
        self.default_bytes, self.upload_path, self.upload_bytes = default_bytes, upload_path, upload_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        upload = scope["method"] == "POST" and scope["path"].rstrip("/") == self.upload_path
        limit = self.upload_bytes if upload else self.default_bytes
        declared = Headers(scope=scope).get("content-length")
        too_long = declared is not None and declared.isdigit() and int(declared) > limit
        received = 0

        def too_large() -> HTTPException:
            return HTTPException(413, f"request body exceeds the limit of {limit} bytes")

        async def limited_receive() -> Message:
            nonlocal received
            if too_long:
                raise too_large()
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    raise too_large()
            return message

        await self.app(scope, limited_receive, send)
