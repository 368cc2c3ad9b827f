"""A building's partitions, loaded and indexed on connections of their own and swapped in by one transaction.

A building's leaves and graph live in partitions of their own: ``leaves_<id>`` (itself split by
``occupied`` into ``leaves_<id>_full`` and ``leaves_<id>_empty``), ``graph_nodes_<id>`` and
``graph_edges_<id>`` (migration 0007). A save loads each new partition into a staging table
``<partition>_stage_<unix time>_<token>``:

1. :func:`stage` creates the table (a short transaction of its own, so the parent is not locked while the rows
   load), then TRUNCATEs it and COPYs its rows with FREEZE in a second transaction: with
   ``wal_level=minimal`` a table created or truncated in the loading transaction skips WAL, and frozen rows
   spare the index builds and every later reader from setting hint bits (which would write the table again).
   The index builds start on other connections as soon as it commits (CREATE INDEX locks allow each other),
   while the other tables of the building still load.
2. :func:`swap_in`, inside the building's transaction, turns the unique index into the primary key, detaches
   the old partition and renames it ``<partition>_retired_<unix time>_<token>`` (:func:`retire`), renames the
   new one and attaches it. Readers see the old building or the new one, never part of it; only the DETACH
   and ATTACH lock the parent, until the commit right after.
3. The old partition is dropped after the commit: deleting its files takes a while (0.3-0.4 s for 250 MB),
   and a DROP inside the transaction would hold the parent's lock, and every reader of every building, that
   long.

Nothing reads a staging or retired table. A staging table left by a save that died is dropped by a later
save once :data:`STAGING_MAX_AGE_S` old, a retired one at once (:func:`drop_stale`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from concurrent.futures import Executor, Future
from dataclasses import dataclass, field
from typing import Any

import psycopg
from psycopg import sql
from sqlalchemy import text

from app.db.connection import driver_cursor, transaction
from app.db.copy import CopyColumn, copy_binary

SCHEMA = "octonav"
STAGING_MARK = "_stage_"
"""Staging tables are ``<partition>_stage_<unix time>_<token>`` (saves before migration 0007 named theirs
``leaves_stage_<building id>_<unix time>_<token>``; both end in ``_<unix time>_<token>``)."""
RETIRED_MARK = "_retired_"
"""A partition replaced by a save is ``<partition>_retired_<unix time>_<token>`` until it is dropped."""
STAGING_MAX_AGE_S = 86_400
"""A staging table older than this is left over from a save that died (a save takes minutes at most) and
is dropped by the next save. [Units: s]"""
INDEX_SESSION = (
    "SET LOCAL maintenance_work_mem = '256MB'",
    # the builds of a save already run side by side, one per connection, on every core; parallel workers
    # would only add processes that wait for each other (2-core machine: 4.6 s instead of 3.7 s per key)
    "SET LOCAL max_parallel_maintenance_workers = 0",
)
"""Session of each index build: the sort of a 1.7 M-row key fits in memory."""
_FLUSH_AFTER = "2MB"
"""``backend_flush_after`` of a load (its largest value)."""
_STATISTICS_TARGET = 10
"""ANALYZE samples 300 x this many rows: enough for constant columns and a correlation, and 0.05 s for
1.7 M leaves where the default 100 takes 0.6 s. [Limit: >= 1]"""


@dataclass(frozen=True)
class Partition:
    """One partition of a building's rows to load: where it goes, its rows and its indexes."""

    like: str
    """The partitioned table at the top (``leaves``, ``graph_nodes``): columns, defaults and CHECKs."""
    parent: str
    """The table it is attached to (``leaves_<id>`` or ``graph_nodes``)."""
    name: str
    """Its name once attached (``leaves_<id>_full``, ``graph_nodes_<id>``)."""
    values: Mapping[str, Any]
    """The columns every row shares and their values; the last is the parent's partition key. A CHECK
    says so, so ATTACH needs no validation scan."""
    batches: Sequence[Sequence[CopyColumn]]
    """Its rows (:func:`app.db.copy.copy_binary` batches; none: no rows)."""
    primary_key: Sequence[str]
    indexes: Mapping[str, sql.Composable] = field(default_factory=dict)
    """Other indexes: name suffix -> what follows ``ON <table>`` (``USING brin (geom ...)``)."""
    analyze: Sequence[str] = ()
    """Columns ANALYZE reads besides those of ``values``: a BRIN is costed by its column's correlation
    with the row order, and without it the planner never picks one."""

    @property
    def bound(self) -> sql.Composable:
        """``FOR VALUES IN (...)`` of its partition key."""
        return sql.SQL("FOR VALUES IN ({})").format(sql.Literal(list(self.values.values())[-1]))


@dataclass
class Staged:
    """A partition loaded and committed under its staging name, its index builds running or done."""

    partition: Partition
    now_s: int
    token: str
    builds: list[Future[None]] = field(default_factory=list)

    @property
    def stamp(self) -> str:
        """``<unix time>_<token>`` of the save: its staging and retired tables end in it."""
        return f"{self.now_s}_{self.token}"

    @property
    def table(self) -> str:
        return f"{self.partition.name}{STAGING_MARK}{self.stamp}"

    @property
    def pkey(self) -> str:
        # names carry the token: the old partition keeps its index names until it is dropped
        return f"{self.partition.name}_{self.token}_pkey"

    def wait(self) -> None:
        """Block until every index build has ended; raise the first one's error."""
        for build in self.builds:
            build.result()


def _identifier(name: str) -> sql.Identifier:
    return sql.Identifier(SCHEMA, name)


def execute(url: str, *statements: sql.Composed | str) -> None:
    """Run ``statements`` in one transaction of their own (a connection of the pool)."""
    with transaction(url) as connection, driver_cursor(connection) as cursor:
        for statement in statements:
            cursor.execute(statement)


def drop(url: str, names: Sequence[str]) -> None:
    """Drop the tables ``names`` (with their partitions), each in a transaction of its own."""
    for name in names:
        execute(url, sql.SQL("DROP TABLE IF EXISTS {}").format(_identifier(name)))


def _containing(mark: str) -> str:
    """LIKE pattern of the names that contain ``mark``."""
    return "%" + mark.replace("_", r"\_") + "%"


def drop_stale(url: str, now_s: int) -> None:
    """Drop staging tables of saves that died (older than :data:`STAGING_MAX_AGE_S`) and retired ones.

    Only tables at the top go (a retired ``leaves_<id>`` takes its partitions along).
    """
    with transaction(url) as connection:
        names = connection.execute(
            text(
                "SELECT c.relname FROM pg_class AS c WHERE c.relnamespace = CAST(:schema AS regnamespace) "
                "AND c.relkind IN ('r', 'p') AND NOT c.relispartition "
                "AND (c.relname LIKE :staging OR c.relname LIKE :retired)"
            ),
            {"schema": SCHEMA, "staging": _containing(STAGING_MARK), "retired": _containing(RETIRED_MARK)},
        ).scalars().all()
    stale = []
    for name in names:
        if RETIRED_MARK in name:
            stale.append(name)
            continue
        parts = name.rsplit(STAGING_MARK, 1)[1].split("_")
        if len(parts) >= 2 and parts[-2].isdigit() and now_s - int(parts[-2]) > STAGING_MAX_AGE_S:
            stale.append(name)
    drop(url, stale)


def stage(url: str, partition: Partition, *, now_s: int, token: str, pool: Executor) -> Staged:
    """Load ``partition`` into a new staging table, commit, and start its index builds on ``pool``."""
    staged = Staged(partition, now_s, token)
    table = _identifier(staged.table)
    check = sql.SQL(" AND ").join(
        sql.SQL("{} = {}").format(sql.Identifier(column), sql.Literal(value))
        for column, value in partition.values.items()
    )
    check_name = sql.Identifier(f"{partition.name}_{token}_check")
    execute(
        url,
        sql.SQL(
            "CREATE TABLE {} (LIKE {} INCLUDING DEFAULTS INCLUDING CONSTRAINTS, CONSTRAINT {} CHECK ({}))"
        ).format(table, _identifier(partition.like), check_name, check),
    )
    try:
        with transaction(url) as connection, driver_cursor(connection) as cursor:
            # the backend starts writing the table out while it loads, so the commit's fsync has little left
            # (0.6 -> 0.3 s for 1.7 M leaves on a 2-core machine)
            cursor.execute(f"SET LOCAL backend_flush_after = '{_FLUSH_AFTER}'")
            cursor.execute(sql.SQL("TRUNCATE {}").format(table))
            if partition.batches:
                copy_binary(cursor, staged.table, partition.batches, freeze=True)
        # statistics right away, not when autovacuum comes: that every row shares the values (so the primary
        # key does not look selective) and the correlations the BRIN is costed by. After the load's commit,
        # so autovacuum counts its rows as analyzed and does not ANALYZE the table again.
        columns = sql.SQL(", ").join(map(sql.Identifier, [*partition.values, *partition.analyze]))
        execute(
            url,
            f"SET LOCAL default_statistics_target = {_STATISTICS_TARGET}",
            sql.SQL("ANALYZE {} ({})").format(table, columns),
        )
    except BaseException:
        drop(url, [staged.table])
        raise
    builds = [
        sql.SQL("CREATE UNIQUE INDEX {} ON {} ({})").format(
            sql.Identifier(staged.pkey), table, sql.SQL(", ").join(map(sql.Identifier, partition.primary_key))
        ),
        *(
            sql.SQL("CREATE INDEX {} ON {} {}").format(
                sql.Identifier(f"{partition.name}_{token}_{suffix}"), table, method
            )
            for suffix, method in partition.indexes.items()
        ),
    ]
    staged.builds = [pool.submit(execute, url, *INDEX_SESSION, build) for build in builds]
    return staged


def retire(cursor: psycopg.Cursor[Any], parent: str, name: str, stamp: str) -> list[str]:
    """Detach the partition ``name`` of ``parent``, if it exists, and rename it and its own partitions to
    ``<name>_retired_<stamp>``, inside the building's transaction; returns what to drop after the commit.

    Replacing the old version is a DETACH, and a DROP afterwards, instead of a DELETE of millions of rows.
    """
    qualified = f"{SCHEMA}.{name}"  # the names are plain lower-case identifiers
    exists = cursor.execute("SELECT to_regclass(%s) IS NOT NULL", (qualified,)).fetchone()
    if exists is None or not exists[0]:
        return []
    children = cursor.execute(
        "SELECT c.relname FROM pg_inherits AS i JOIN pg_class AS c ON c.oid = i.inhrelid "
        "WHERE i.inhparent = %s::regclass",
        (qualified,),
    ).fetchall()
    detach = sql.SQL("ALTER TABLE {} DETACH PARTITION {}")
    cursor.execute(detach.format(_identifier(parent), _identifier(name)))
    for (table,) in [(name,), *children]:
        cursor.execute(
            sql.SQL("ALTER TABLE {} RENAME TO {}").format(
                _identifier(table), sql.Identifier(f"{table}{RETIRED_MARK}{stamp}")
            )
        )
    return [f"{name}{RETIRED_MARK}{stamp}"]


def swap_in(cursor: psycopg.Cursor[Any], staged: Staged) -> list[str]:
    """Replace the partition by the staged table, inside the building's transaction (``cursor``'s); returns
    the retired tables to drop after the commit (:func:`retire`)."""
    staged.wait()
    partition, table = staged.partition, _identifier(staged.table)
    cursor.execute(
        sql.SQL("ALTER TABLE {} ADD CONSTRAINT {} PRIMARY KEY USING INDEX {}").format(
            table, sql.Identifier(staged.pkey), sql.Identifier(staged.pkey)
        )
    )
    retired = retire(cursor, partition.parent, partition.name, staged.stamp)
    cursor.execute(sql.SQL("ALTER TABLE {} RENAME TO {}").format(table, sql.Identifier(partition.name)))
    cursor.execute(
        sql.SQL("ALTER TABLE {} ATTACH PARTITION {} {}").format(
            _identifier(partition.parent), _identifier(partition.name), partition.bound
        )
    )
    return retired


def discard(url: str, stagings: Sequence[Future[Staged]]) -> None:
    """Drop the staging tables of a save that failed, once their loads and index builds have ended.

    A load that failed has dropped its own table; after a successful swap the staging names no longer
    exist.
    """
    for staging in stagings:
        if staging.exception() is not None:
            continue
        staged = staging.result()
        for build in staged.builds:
            build.exception()
        drop(url, [staged.table])
