"""Graph persistence against the real PostGIS: per-building partitions swapped in with the building, load
back unchanged."""

from __future__ import annotations

import re

import numpy as np
import pytest
from graph_scenes import stair_scene
from sqlalchemy.exc import IntegrityError
from test_graph_build import assert_graphs_equal

from app.config import GraphConfig
from app.db.connection import transaction
from app.db.graph_repository import load_graph
from app.db.repository import delete_building, save_building
from app.errors import NotFound
from app.graph.build import build_graph

pytestmark = pytest.mark.db


@pytest.fixture(scope="module")
def stair_graph():
    octree, leaf_class, storeys, flight = stair_scene("-y")
    return octree, build_graph(octree, leaf_class, storeys, [flight], cfg=GraphConfig())


def _building(url: str, octree, sha: str, **extra) -> int:
    return save_building(
        url,
        name="graph",
        organisation="test",
        source_sha256=sha,
        point_count=1,
        origin_xyz=(0.0, 0.0, 0.0),
        rotation_deg=0.0,
        octree=octree,
        **extra,
    )


def _partitions(url: str, building_id: int) -> list[str]:
    """The graph partitions of ``building_id``; each has one index, the primary key staged with it."""
    with transaction(url) as connection:
        rows = connection.exec_driver_sql(
            "SELECT c.relname, array(SELECT x.indexrelid::regclass::text FROM pg_index x "
            "WHERE x.indrelid = c.oid) FROM pg_inherits i JOIN pg_class c ON c.oid = i.inhrelid "
            "WHERE i.inhparent IN ('octonav.graph_nodes'::regclass, 'octonav.graph_edges'::regclass) "
            "AND c.relname LIKE %(pattern)s ORDER BY 1",
            {"pattern": f"graph\\_%\\_{building_id}"},
        ).all()
    for name, indexes in rows:
        assert len(indexes) == 1 and re.fullmatch(rf"octonav\.{name}_[0-9a-f]{{8}}_pkey", indexes[0])
    return [name for name, _ in rows]


def test_save_then_load_returns_the_same_graph(clean_db, stair_graph):
    octree, graph = stair_graph
    building_id = _building(clean_db, octree, "a" * 64, graph=graph)
    assert_graphs_equal(load_graph(clean_db, building_id), graph)
    assert _partitions(clean_db, building_id) == [f"graph_edges_{building_id}", f"graph_nodes_{building_id}"]
    with transaction(clean_db) as connection:  # geometry lies where the nodes are
        found = connection.exec_driver_sql(
            "SELECT count(*) FROM octonav.graph_nodes WHERE building_id = %(b)s AND geom && "
            "ST_MakeEnvelope(-1, -1, 10, 10, 0)",
            {"b": building_id},
        ).scalar_one()
        kinds = dict(
            connection.exec_driver_sql(
                "SELECT kind, count(*) FROM octonav.graph_edges WHERE building_id = %(b)s GROUP BY kind",
                {"b": building_id},
            ).all()
        )
        layers = connection.exec_driver_sql(
            "SELECT count(*) FROM octonav.graph_layers WHERE building_id = %(b)s", {"b": building_id}
        ).scalar_one()
    assert found == graph.n_nodes
    assert kinds == {
        name: int((graph.edge_kind == code).sum())
        for code, name in enumerate(("floor", "stair", "transition"))
    }
    assert layers == len(graph.clearance_rasters)


def test_saving_again_replaces_the_graph_and_a_failed_save_keeps_it(clean_db, stair_graph):
    octree, graph = stair_graph
    building_id = _building(clean_db, octree, "b" * 64, graph=graph)
    assert _building(clean_db, octree, "b" * 64, graph=graph) == building_id  # replaces, does not add
    assert load_graph(clean_db, building_id).n_edges == graph.n_edges
    other_octree, leaf_class, storeys, flight = stair_scene("+x")
    other = build_graph(other_octree, leaf_class, storeys, [flight], cfg=GraphConfig())
    duplicate_stairs = [{"id": 0, "bottom_z": 0.0, "top_z": 3.0}, {"id": 0, "bottom_z": 3.0, "top_z": 6.0}]
    with pytest.raises(IntegrityError):  # after the new graph was staged on other connections
        _building(clean_db, other_octree, "b" * 64, graph=other, stairs=duplicate_stairs)
    assert_graphs_equal(load_graph(clean_db, building_id), graph)
    _building(clean_db, other_octree, "b" * 64, graph=other)
    assert np.array_equal(load_graph(clean_db, building_id).edge_src, other.edge_src)
    assert _partitions(clean_db, building_id) == [f"graph_edges_{building_id}", f"graph_nodes_{building_id}"]


def test_deleting_a_building_drops_its_graph_partitions(clean_db, stair_graph):
    octree, graph = stair_graph
    kept = _building(clean_db, octree, "d" * 64, graph=graph)
    dropped = _building(clean_db, octree, "e" * 64, graph=graph)
    delete_building(clean_db, dropped)
    assert _partitions(clean_db, dropped) == []
    with pytest.raises(NotFound):
        load_graph(clean_db, dropped)
    assert_graphs_equal(load_graph(clean_db, kept), graph)


def test_missing_graph_is_not_found(clean_db, stair_graph):
    octree, _ = stair_graph
    building_id = _building(clean_db, octree, "c" * 64)
    with pytest.raises(NotFound, match="no navigation graph"):
        load_graph(clean_db, building_id)
    with pytest.raises(NotFound):
        load_graph(clean_db, building_id + 1000)
