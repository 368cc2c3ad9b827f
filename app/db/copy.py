"""Binary COPY built with numpy structured arrays (no per-row Python), and the leaves' COPY columns.

PostgreSQL's binary COPY format is a header, then per row an int16 field count followed by, per field, an
int32 byte length (-1 for NULL) and the value in the type's binary send format (big-endian), then an int16
-1 trailer. When every field of a row has a fixed width, a batch of rows is one numpy structured array whose
``tobytes()`` is exactly the wire format. Rows whose NULLs differ have different layouts, so rows are grouped
by their NULL pattern (at most ``2**nullable_columns`` groups, usually one or two).

PostGIS' binary receive format is EWKB; a 2-point LineString Z is fixed-width (57 bytes), which is why
``leaves.geom`` stores the leaf box as its min->max diagonal.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import psycopg
from psycopg import sql

from app.constants import NO_STOREY, LeafClass
from app.frame import OctreeFrame
from app.octree.morton import node_bounds
from app.octree.types import Octree

COPY_HEADER = b"PGCOPY\n\xff\r\n\x00" + (0).to_bytes(4, "big") + (0).to_bytes(4, "big")
COPY_TRAILER = (-1).to_bytes(2, "big", signed=True)
DEFAULT_CHUNK_ROWS = 65_536
"""Rows encoded per write; bounds the encoder's memory to a few MB."""

_EWKB_LINESTRING_Z = 0x80000002  # LineString type with the EWKB "has Z" flag; no SRID flag: SRID 0
EWKB_LINE_DTYPE = np.dtype([("byte_order", "u1"), ("type", "<u4"), ("n_points", "<u4"), ("xyz", "<f8", (6,))])
"""Little-endian EWKB of a 2-point LineString Z (the byte-order flag says which; the server accepts both)."""

BOOL = np.dtype("u1")
INT2, INT4, INT8 = np.dtype(">i2"), np.dtype(">i4"), np.dtype(">i8")
FLOAT4, FLOAT8 = np.dtype(">f4"), np.dtype(">f8")


@dataclass(frozen=True)
class CopyColumn:
    """One column of a binary COPY.

    ``values`` is (n,) or (n, k) in the column's binary send format (big-endian dtypes above, or a
    structured dtype such as :data:`EWKB_LINE_DTYPE`); each row's bytes are the field. ``null`` is an
    optional (n,) bool mask of SQL NULLs (the values there are ignored).
    """

    name: str
    values: np.ndarray
    null: np.ndarray | None = None

    @property
    def field_bytes(self) -> int:
        return int(self.values.dtype.itemsize * np.prod(self.values.shape[1:], dtype=np.int64))


def ewkb_diagonals(mins: np.ndarray, maxs: np.ndarray) -> np.ndarray:
    """EWKB LineString Z from each box's minimum to its maximum corner.

    Parameters
    ----------
    mins, maxs : (n, 3) float
        Box corners.

    Returns
    -------
    (n,) EWKB_LINE_DTYPE

    Examples
    --------
    >>> ewkb_diagonals(np.zeros((1, 3)), np.ones((1, 3))).tobytes()[:9].hex()
    '010200008002000000'
    """
    lines = np.empty(mins.shape[0], dtype=EWKB_LINE_DTYPE)
    lines["byte_order"] = 1
    lines["type"] = _EWKB_LINESTRING_Z
    lines["n_points"] = 2
    lines["xyz"][:, :3] = mins
    lines["xyz"][:, 3:] = maxs
    return lines


def _row_dtype(columns: Sequence[CopyColumn], null_pattern: int) -> np.dtype:
    fields: list[tuple[str, object] | tuple[str, object, tuple[int, ...]]] = [("n_fields", INT2)]
    for index, column in enumerate(columns):
        fields.append((f"len{index}", INT4))
        if not null_pattern >> index & 1:
            fields.append((f"val{index}", column.values.dtype, column.values.shape[1:]))
    return np.dtype(fields)  # type: ignore[call-overload]


def encode_rows(columns: Sequence[CopyColumn], start: int, stop: int) -> bytes:
    """Binary COPY rows ``start:stop`` of ``columns`` (no header or trailer)."""
    nullable = [index for index, column in enumerate(columns) if column.null is not None]
    pattern = np.zeros(stop - start, dtype=np.int64)
    for index in nullable:
        null = columns[index].null
        assert null is not None
        pattern |= null[start:stop].astype(np.int64) << index
    patterns = np.flatnonzero(np.bincount(pattern)).tolist()  # patterns are small ints: faster than unique
    parts = []
    for null_pattern in patterns:
        # one pattern (the usual case): a slice, so no gather copy of every column
        rows_in_group = (
            slice(start, stop) if len(patterns) == 1 else np.flatnonzero(pattern == null_pattern) + start
        )
        n_rows = stop - start if isinstance(rows_in_group, slice) else rows_in_group.shape[0]
        rows = np.empty(n_rows, dtype=_row_dtype(columns, null_pattern))
        rows["n_fields"] = len(columns)
        for index, column in enumerate(columns):
            is_null = null_pattern >> index & 1
            rows[f"len{index}"] = -1 if is_null else column.field_bytes
            if not is_null:
                rows[f"val{index}"] = column.values[rows_in_group]
        parts.append(rows.tobytes())
    return b"".join(parts)


def _chunks(columns: Sequence[CopyColumn], chunk_rows: int) -> Iterator[bytes]:
    n_rows = columns[0].values.shape[0] if columns else 0
    for start in range(0, n_rows, chunk_rows):
        yield encode_rows(columns, start, min(start + chunk_rows, n_rows))


def copy_binary(
    cursor: psycopg.Cursor[object],
    table: str,
    batches: Sequence[Sequence[CopyColumn]],
    *,
    schema: str = "octonav",
    chunk_rows: int = DEFAULT_CHUNK_ROWS,
    freeze: bool = False,
) -> int:
    """COPY every batch (same column names, in the same order) into ``schema.table`` in one statement.

    ``freeze`` writes the rows frozen (COPY FREEZE: the table must have been created or truncated in the
    same transaction). Returns the number of rows written. Raises ``ValueError`` if the batches' columns
    differ or a column's length differs from the others'.
    """
    names = [column.name for column in batches[0]]
    n_rows = 0
    for batch in batches:
        if [column.name for column in batch] != names:
            raise ValueError(f"COPY batches must share columns {names}, got {[c.name for c in batch]}")
        lengths = {column.name: column.values.shape[0] for column in batch}
        if len(set(lengths.values())) > 1:
            raise ValueError(f"COPY columns of {table} differ in length: {lengths}")
        n_rows += next(iter(lengths.values()), 0)
    statement = sql.SQL("COPY {} ({}) FROM STDIN (FORMAT BINARY{})").format(
        sql.Identifier(schema, table),
        sql.SQL(", ").join(map(sql.Identifier, names)),
        sql.SQL(", FREEZE" if freeze else ""),
    )
    with cursor.copy(statement) as copy:
        copy.write(COPY_HEADER)
        for batch in batches:
            for chunk in _chunks(batch, chunk_rows):
                copy.write(chunk)
        copy.write(COPY_TRAILER)
    return n_rows


def _leaf_columns(
    building_id: int,
    codes: np.ndarray,
    levels: np.ndarray,
    frame: OctreeFrame,
    *,
    occupied: bool,
    point_count: np.ndarray,
    leaf_class: np.ndarray,
    storey: np.ndarray | None,
    normals: np.ndarray | None,
) -> list[CopyColumn]:
    """COPY columns of one kind of leaf; full and empty leaves share names and order (one COPY)."""
    n = codes.shape[0]
    mins, maxs = node_bounds(codes, levels, frame)
    no_normal = np.ones(n, dtype=bool) if normals is None else ~np.isfinite(normals).all(axis=1)
    normals = np.zeros((n, 3)) if normals is None else normals
    return [
        CopyColumn("building_id", np.full(n, building_id, dtype=INT8)),
        CopyColumn("level", levels.astype(INT2)),
        CopyColumn("code", codes.astype(INT8)),
        CopyColumn("occupied", np.full(n, occupied, dtype=BOOL)),
        CopyColumn("point_count", point_count.astype(INT4)),
        CopyColumn("class", leaf_class.astype(INT2)),
        CopyColumn(
            "storey",
            (np.zeros(n) if storey is None else storey).astype(INT2),
            null=np.ones(n, dtype=bool) if storey is None else storey == NO_STOREY,
        ),
        *(
            CopyColumn(name, normals[:, axis].astype(FLOAT4), null=no_normal)
            for axis, name in enumerate(("nx", "ny", "nz"))
        ),
        CopyColumn("geom", ewkb_diagonals(mins, maxs)),
    ]


def leaf_batches(
    building_id: int,
    octree: Octree,
    *,
    leaf_class: np.ndarray | None = None,
    leaf_storey: np.ndarray | None = None,
    leaf_normals: np.ndarray | None = None,
) -> list[list[CopyColumn]]:
    """COPY batches of a building's full leaves (occupied) and empty leaves, for :func:`copy_binary`.

    Storey ``NO_STOREY`` (-1) and normals with a NaN become NULL; empty leaves are class 1 with 0 points.

    Raises
    ------
    ValueError
        If a full leaf holds more points than ``leaves.point_count`` (int4) can count.
    """
    full, empty, frame = octree.full, octree.empty, octree.frame
    n_full, n_empty = len(full), len(empty)
    if n_full and int(full.counts.max()) > np.iinfo(np.int32).max:
        raise ValueError("a leaf holds more than 2**31 - 1 points; leaves.point_count is an int4")
    unclassified = np.full(n_full, LeafClass.UNCLASSIFIED)
    return [
        _leaf_columns(
            building_id,
            full.codes,
            np.full(n_full, frame.depth),
            frame,
            occupied=True,
            point_count=full.counts,
            leaf_class=unclassified if leaf_class is None else leaf_class,
            storey=leaf_storey,
            normals=leaf_normals,
        ),
        _leaf_columns(
            building_id,
            empty.codes,
            empty.levels,
            frame,
            occupied=False,
            point_count=np.zeros(n_empty),
            leaf_class=np.full(n_empty, LeafClass.UNCLASSIFIED),
            storey=None,
            normals=None,
        ),
    ]
