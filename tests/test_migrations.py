"""Migrations: each revision installs on an empty database and upgrades to head; released SQL is frozen."""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import psycopg
import pytest
from alembic import command
from alembic.script import ScriptDirectory
from graph_scenes import stair_scene
from sqlalchemy.engine import make_url
from test_graph_build import assert_graphs_equal

from app.config import GraphConfig
from app.db.connection import engine_for
from app.db.embedded import ensure_cluster
from app.db.graph_repository import load_graph
from app.db.migrate import MIGRATIONS_DIR, alembic_config, current_revision, head_revision
from app.db.repository import delete_building, save_building
from app.graph.build import build_graph
from app.octree.types import Octree

pytestmark = pytest.mark.db

#: sha256 of every released revision's own SQL; a change to a view or function is a new revision
FROZEN_SQL = {
    "0001/10_functions.sql": "82589855c37cf3210c69ff9b5720c587302c75a2a5148832eea7adcc87685451",
    "0001/20_views.sql": "7f15a4b2b0358febf58131d59b7a2c399e79f5d40004e8da05ea1685b6044ec3",
    "0004/10_functions.sql": "1208606c9a3f4ed16e3253c1f7511442380695bce2121a87ea076a350323ea1e",
    "0004/20_views.sql": "f2ffdbe428cc955483951aeeae6eff9a9c71ea37f8d2bbb3e6bc6f9034476d27",
    "0006/10_frames.sql": "863314c66b542f0ab941bd3422a4f3e0ebddc3fadab525a8937d7895fdd5ff86",
    "0004/30_role.sql": "5f6e1a7f9ebb9ffd456f00849854257abaddd24e3c87356cb226a7cfa7e04073",
    "0007/10_leaves.sql": "a6f262a649a1747b24cab94d0ca0d6349fda73e4094107e2bdfd685493a28e8a",
    "0007/20_graph.sql": "8773402f9121728ef3f66bb69c60005a72f9c283b51f12b10c054aab7ba4c926",
    "0007/30_views.sql": "c1e1564fc29c42aef1d846e5580ad1802a3ecd160a7dbc915f18f152d4f899d7",
}


@contextmanager
def _database(suffix: str) -> Iterator[str]:
    """URL of an empty database of the embedded cluster, dropped afterwards."""
    cluster = ensure_cluster()
    name = f"octonav_migration_{os.getpid()}_{suffix}"
    admin_url = make_url(cluster).set(database="postgres").render_as_string(hide_password=False)
    url = make_url(cluster).set(database=name).render_as_string(hide_password=False)
    with psycopg.connect(admin_url, autocommit=True) as admin:
        admin.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
        admin.execute(f'CREATE DATABASE "{name}"')
    try:
        yield url
    finally:
        engine_for(url).dispose()
        with psycopg.connect(admin_url, autocommit=True) as admin:
            admin.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


def _revisions() -> list[str]:
    script = ScriptDirectory.from_config(alembic_config("postgresql://unused"))
    return [rev.revision for rev in reversed(list(script.walk_revisions()))]


def test_released_sql_is_unchanged() -> None:
    found = {
        str(path.relative_to(MIGRATIONS_DIR / "sql")): hashlib.sha256(path.read_bytes()).hexdigest()
        for path in sorted((MIGRATIONS_DIR / "sql").glob("*/*.sql"))
    }
    assert found == FROZEN_SQL, "a released revision's SQL changed: put the change in a new revision"


@pytest.mark.parametrize("revision", _revisions())
def test_a_fresh_install_at_each_revision_upgrades_to_head(revision: str) -> None:
    with _database(revision) as url:
        command.upgrade(alembic_config(url), revision)
        assert current_revision(url) == revision
        command.upgrade(alembic_config(url), "head")
        assert current_revision(url) == head_revision()
        with psycopg.connect(url) as conn:
            views = {r[0] for r in conn.execute(
                "SELECT table_name FROM information_schema.views WHERE table_schema = 'octonav'"
            )}
        assert {"full_leaves", "building_counts", "leaf_class_names"} <= views


def _layout(conn: psycopg.Connection[Any]) -> dict[str, Any]:
    """Kinds of the leaf and graph tables, the leaves' key, the box indexes and the rows of each table."""
    kinds = dict(conn.execute(
        "SELECT relname, relkind::text FROM pg_class WHERE relnamespace = 'octonav'::regnamespace "
        "AND relname ~ '^(leaves|graph_nodes|graph_edges)(_[0-9]+(_full|_empty)?)?$'"
    ).fetchall())
    return {
        "kinds": kinds,
        "leaves_key": conn.execute(
            "SELECT pg_get_constraintdef(oid) FROM pg_constraint WHERE conname = 'leaves_pkey'"
        ).fetchone(),
        "box_indexes": sorted(r[0] for r in conn.execute(
            "SELECT indexname FROM pg_indexes WHERE schemaname = 'octonav' AND indexname IN "
            "('leaves_geom_gist', 'graph_nodes_geom_idx', 'graph_edges_geom_idx')"
        )),
        "rows": {
            table: conn.execute(f"SELECT building_id, count(*) FROM octonav.{table} GROUP BY 1 ORDER BY 1")
            .fetchall()
            for table in ("leaves", "graph_nodes", "graph_edges", "v_graph_nodes", "v_graph_edges")
        },
    }


def _graph_of_0006(conn: psycopg.Connection[Any], building_id: int, *, partitioned: bool = False) -> None:
    """A building with two leaves and a two-node graph, written the way revision 0006 stored them (the
    graph into partitions of its own when the tables are ``partitioned``)."""
    conn.execute(
        "INSERT INTO octonav.buildings (id, name, source_sha256, point_count, origin_x, origin_y, origin_z,"
        " leaf_size_m, depth) VALUES (%s, 'old', %s, 1, 0, 0, 0, 0.5, 2)",
        (building_id, f"{building_id:064x}"),
    )
    conn.execute(
        f"CREATE TABLE octonav.leaves_{building_id} PARTITION OF octonav.leaves FOR VALUES IN ({building_id})"
    )
    conn.execute(
        "INSERT INTO octonav.leaves (building_id, level, code, occupied, point_count, geom) VALUES"
        " (%(b)s, 2, 0, true, 3, 'LINESTRING Z (0 0 0, 0.5 0.5 0.5)'),"
        " (%(b)s, 1, 1, false, 0, 'LINESTRING Z (1 0 0, 2 1 1)')",
        {"b": building_id},
    )
    for table in ("graph_nodes", "graph_edges") if partitioned else ():
        conn.execute(
            f"CREATE TABLE octonav.{table}_{building_id} PARTITION OF octonav.{table} "
            f"FOR VALUES IN ({building_id})"
        )
    conn.execute(
        "INSERT INTO octonav.graph_nodes VALUES"
        " (%(b)s, 0, 'POINT Z (0 0 0)', 0, 'floor', 1, 2, 0.1, 0),"
        " (%(b)s, 1, 'POINT Z (1 0 0)', 0, 'floor', 1, 2, 0.1, 0)",
        {"b": building_id},
    )
    conn.execute(
        "INSERT INTO octonav.graph_edges VALUES"
        " (%(b)s, 0, 1, 'LINESTRING Z (0 0 0, 1 0 0)', 1, 'floor', 0, 1, 2)",
        {"b": building_id},
    )


def test_an_upgrade_from_0006_moves_each_graph_into_its_partitions_and_keeps_every_row(
    tiny_octree: Octree,
) -> None:
    with _database("from_0006") as url:
        command.upgrade(alembic_config(url), "0006")
        with psycopg.connect(url) as conn:
            for building_id in (1, 2):
                _graph_of_0006(conn, building_id)
            # rows of a building deleted before the graph's delete trigger existed do not move
            conn.execute(
                "INSERT INTO octonav.graph_nodes VALUES (9, 0, 'POINT Z (0 0 0)', 0, 'floor', 1, 2, 0.1, 0)"
            )
            before = _layout(conn)
        command.upgrade(alembic_config(url), "head")
        with psycopg.connect(url) as conn:
            after = _layout(conn)
            analyst = conn.execute(
                "SELECT bool_and(has_table_privilege('octonav_analyst', t, 'SELECT')) FROM unnest(array["
                "'octonav.graph_nodes', 'octonav.graph_edges', 'octonav.v_graph_nodes',"
                " 'octonav.v_graph_edges', 'octonav.v_walkable_area_per_storey']) AS t"
            ).fetchone()
        assert before["box_indexes"] == ["graph_edges_geom_idx", "graph_nodes_geom_idx", "leaves_geom_gist"]
        assert after["box_indexes"] == []
        assert before["leaves_key"] == ("PRIMARY KEY (building_id, level, code)",)
        assert after["leaves_key"] == ("PRIMARY KEY (building_id, occupied, level, code)",)
        assert before["rows"]["graph_nodes"] == [(1, 2), (2, 2), (9, 1)]
        assert after["rows"] == {**before["rows"], "graph_nodes": [(1, 2), (2, 2)]}
        assert after["kinds"] == {
            "leaves": "p", "leaves_1": "r", "leaves_2": "r",
            "graph_nodes": "p", "graph_nodes_1": "r", "graph_nodes_2": "r",
            "graph_edges": "p", "graph_edges_1": "r", "graph_edges_2": "r",
        }  # fmt: skip
        assert analyst == (True,)
        # a building of 0006 is saved again into split partitions, and deleted with all of them
        again = save_building(
            url, name="again", organisation="default", source_sha256=f"{1:064x}", point_count=9,
            origin_xyz=(0.0, 0.0, 0.0), rotation_deg=0.0, octree=tiny_octree,
        )  # fmt: skip
        assert again == 1
        delete_building(url, 2)
        with psycopg.connect(url) as conn:
            layout = _layout(conn)
        assert layout["kinds"] == {
            "leaves": "p", "leaves_1": "p", "leaves_1_full": "r", "leaves_1_empty": "r",
            "graph_nodes": "p", "graph_nodes_1": "r", "graph_edges": "p", "graph_edges_1": "r",
        }  # fmt: skip
        assert layout["rows"]["leaves"] == [(1, 22)] and layout["rows"]["graph_edges"] == [(1, 1)]


def test_a_downgrade_to_0006_puts_its_tables_back_with_their_rows() -> None:
    with _database("to_0006") as url:
        command.upgrade(alembic_config(url), "head")
        with psycopg.connect(url) as conn:
            _graph_of_0006(conn, 100, partitioned=True)  # its leaves stay one table, as 0006 left them
        octree, leaf_class, storeys, flight = stair_scene("-y")
        graph = build_graph(octree, leaf_class, storeys, [flight], cfg=GraphConfig())
        saved = save_building(
            url, name="new", organisation="acme", source_sha256="a" * 64, point_count=9,
            origin_xyz=(0.0, 0.0, 0.0), rotation_deg=0.0, octree=octree, graph=graph,
        )  # fmt: skip
        with psycopg.connect(url) as conn:
            at_head = _layout(conn)
        command.downgrade(alembic_config(url), "0006")
        with psycopg.connect(url) as conn:
            at_0006 = _layout(conn)
            # 0006's trigger deletes the building's graph rows
            conn.execute("DELETE FROM octonav.buildings WHERE id = %s", (saved,))
            assert _layout(conn)["rows"]["graph_nodes"] == [(100, 2)]
            conn.rollback()
        assert at_0006["box_indexes"] == ["graph_edges_geom_idx", "graph_nodes_geom_idx", "leaves_geom_gist"]
        assert at_0006["leaves_key"] == ("PRIMARY KEY (building_id, level, code)",)
        assert at_0006["rows"] == at_head["rows"]
        assert at_head["rows"]["leaves"] == [(saved, len(octree.full) + len(octree.empty)), (100, 2)]
        assert at_0006["kinds"] == {
            "leaves": "p", "leaves_100": "r", f"leaves_{saved}": "r", "graph_nodes": "r", "graph_edges": "r"
        }
        command.upgrade(alembic_config(url), "head")
        assert_graphs_equal(load_graph(url, saved), graph)


def test_migrations_read_no_sql_outside_their_revision() -> None:
    for source in sorted((MIGRATIONS_DIR / "versions").glob("*.py")):
        text = source.read_text()
        assert 'parents[2] / "sql"' not in text, f"{source.name} reads the project's current SQL"
    assert not (Path(MIGRATIONS_DIR).parent / "sql").exists()
