"""What one stage reads of another stage's records, as protocols (the stages' own dataclasses satisfy them).

Below the stages: a stage that reads a storey types it with :class:`StoreyLike` instead of importing the
storey stage.
"""

from __future__ import annotations

from typing import Protocol


class StoreyLike(Protocol):
    """A storey or landing as the wall, walked-space and graph stages read it (``app.enrich.storeys.Storey``
    satisfies it); heights in the local frame."""

    @property
    def number(self) -> int: ...

    @property
    def floor_z_m(self) -> float: ...

    @property
    def ceiling_z_m(self) -> float: ...

    @property
    def landing(self) -> bool: ...
