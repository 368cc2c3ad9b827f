"""numba compilation of the routing kernels, cached on disk where a cache directory is writable.

``cache=True`` stores the machine code beside the source (``__pycache__``) or in the user's cache directory
and reloads it in later processes (about 0.4 s instead of about 6 s of compiling). A read-only install run by
a user without a writable home has neither; numba then refuses the decorator outright, so the kernels are
compiled in every process instead (``NUMBA_CACHE_DIR`` names a cache directory explicitly).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

from numba import njit

F = TypeVar("F", bound=Callable[..., Any])


def compiled(function: F) -> F:
    """``numba.njit(cache=True, nogil=True)``, without the disk cache where no cache location is writable."""
    try:
        return njit(cache=True, nogil=True)(function)  # type: ignore[return-value]
    except RuntimeError:  # "cannot cache function ...: no locator available"
        return njit(nogil=True)(function)  # type: ignore[return-value]
