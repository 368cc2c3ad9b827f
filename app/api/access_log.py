"""Keep credentials out of uvicorn's access log: ``api_key=`` and ``token=`` query values are redacted."""

from __future__ import annotations

import logging
import re

ACCESS_LOGGER = "uvicorn.access"
#: query parameters whose values never reach a log line
SECRET_PARAMETERS = ("api_key", "token")
_SECRET_VALUE = re.compile(rf"([?&](?:{'|'.join(SECRET_PARAMETERS)})=)[^&\s\"]*", re.IGNORECASE)


def redact(text: str) -> str:
    """``text`` with the value of every secret query parameter replaced.

    >>> redact("/v1/buildings/3/view?api_key=onv_abc&x=1")
    '/v1/buildings/3/view?api_key=[redacted]&x=1'
    """
    return _SECRET_VALUE.sub(r"\1[redacted]", text)


class RedactCredentials(logging.Filter):
    """Rewrites the request line of uvicorn's access records (its arguments: client, method, path with
    query, HTTP version, status)."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.args, tuple):
            record.args = tuple(redact(arg) if isinstance(arg, str) else arg for arg in record.args)
        elif isinstance(record.msg, str):
            record.msg = redact(record.msg)
        return True


def redact_credentials_in_access_log() -> None:
    """Install :class:`RedactCredentials` on the access logger (once per process)."""
    logger = logging.getLogger(ACCESS_LOGGER)
    if not any(isinstance(f, RedactCredentials) for f in logger.filters):
        logger.addFilter(RedactCredentials())
