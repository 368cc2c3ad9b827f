"""Time limits for clients that connect and then send nothing, or send their request a byte at a time.

uvicorn closes idle keep-alive connections (``timeout_keep_alive``) and caps a request's unparsed headers
(``h11_max_incomplete_event_size``), but waits for a new connection's first request, and for the rest of
a request's headers, without limit. :class:`HeaderDeadlineProtocol` adds that limit to uvicorn's HTTP
protocol: the request line and headers must be complete ``header_timeout_s`` after the connection opened
(or after the previous response), else the connection is closed. The body is timed by
:class:`app.api.limits.BodyLimit` (an idle limit between chunks and a least average rate), which answers
``408``.

In production a reverse proxy in front (``docker-compose.yml``: Caddy) applies the same limits before a
request reaches a server process; these keep a directly exposed server safe too.
"""

from __future__ import annotations

import asyncio
from typing import Any

# httptools (in the [service] extra) reports the end of the headers, which the deadline needs
from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from app.api.settings import ApiSettings

#: largest request line plus headers uvicorn's h11 parser buffers (httptools has its own limit) [bytes]
MAX_INCOMPLETE_HEADER_BYTES = 16 * 1024


class HeaderDeadlineProtocol(HttpToolsProtocol):
    """uvicorn's HTTP protocol with a deadline on each request's line and headers."""

    #: from the environment at import, so every ``--workers`` process (each imports this anew) has it
    header_timeout_s = ApiSettings.from_environment().header_timeout_s
    _header_timer: asyncio.TimerHandle | None = None

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._start_header_timer()

    def connection_lost(self, exc: Exception | None) -> None:
        self._stop_header_timer()
        super().connection_lost(exc)

    def on_headers_complete(self) -> None:
        self._stop_header_timer()
        super().on_headers_complete()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        if not self.transport.is_closing():
            self._start_header_timer()  # the next request on this connection gets its own deadline

    def _start_header_timer(self) -> None:
        self._stop_header_timer()
        self._header_timer = self.loop.call_later(self.header_timeout_s, self._headers_too_slow)

    def _stop_header_timer(self) -> None:
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def _headers_too_slow(self) -> None:
        self._header_timer = None
        if not self.transport.is_closing():
            self.transport.close()


def uvicorn_options(settings: ApiSettings | None = None) -> dict[str, Any]:
    """The keyword arguments of ``uvicorn.run``/``uvicorn.Config`` that time slow clients out."""
    settings = settings or ApiSettings.from_environment()
    HeaderDeadlineProtocol.header_timeout_s = settings.header_timeout_s  # a server in this process
    return {
        "http": HeaderDeadlineProtocol,
        "timeout_keep_alive": settings.keep_alive_timeout_s,
        "h11_max_incomplete_event_size": MAX_INCOMPLETE_HEADER_BYTES,
    }
