"""Graph persistence against the real PostGIS: COPY in the caller's transaction, load back unchanged."""

from __future__ import annotations

import numpy as np
import pytest
from graph_scenes import stair_scene
from test_graph_build import assert_graphs_equal

from app.config import GraphConfig
from app.db.connection import transaction
from app.db.graph_repository import copy_graph, load_graph
from app.db.repository import save_building
from app.errors import NotFound
from app.graph.build import build_graph

pytestmark = pytest.mark.db


@pytest.fixture(scope="module")
def stair_graph():
    octree, leaf_class, storeys, flight = stair_scene("-y")
    return octree, build_graph(octree, leaf_class, storeys, [flight], cfg=GraphConfig())


def _building(url: str, octree, sha: str) -> int:
    return save_building(
        url,
        name="graph",
        organisation="test",
        source_sha256=sha,
        point_count=1,
        origin_xyz=(0.0, 0.0, 0.0),
        rotation_deg=0.0,
        octree=octree,
    )


def test_copy_then_load_returns_the_same_graph(clean_db, stair_graph):
    octree, graph = stair_graph
    building_id = _building(clean_db, octree, "a" * 64)
    with transaction(clean_db) as connection:
        rows = copy_graph(connection, building_id, graph)
    assert rows == graph.n_nodes + graph.n_edges + len(graph.clearance_rasters)
    assert_graphs_equal(load_graph(clean_db, building_id), graph)
    with transaction(clean_db) as connection:  # geometry is indexed and lies where the nodes are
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
    assert found == graph.n_nodes
    assert kinds == {
        name: int((graph.edge_kind == code).sum())
        for code, name in enumerate(("floor", "stair", "transition"))
    }


def test_copy_replaces_and_rolls_back_with_its_transaction(clean_db, stair_graph):
    octree, graph = stair_graph
    building_id = _building(clean_db, octree, "b" * 64)
    with transaction(clean_db) as connection:
        copy_graph(connection, building_id, graph)
    with transaction(clean_db) as connection:  # writing again replaces, it does not add
        copy_graph(connection, building_id, graph)
    assert load_graph(clean_db, building_id).n_edges == graph.n_edges
    with pytest.raises(RuntimeError), transaction(clean_db) as connection:
        connection.exec_driver_sql("DELETE FROM octonav.graph_edges")
        raise RuntimeError("the labels failed")
    assert np.array_equal(load_graph(clean_db, building_id).edge_src, graph.edge_src)


def test_missing_graph_is_not_found(clean_db, stair_graph):
    octree, _ = stair_graph
    building_id = _building(clean_db, octree, "c" * 64)
    with pytest.raises(NotFound, match="no navigation graph"):
        load_graph(clean_db, building_id)
    with pytest.raises(NotFound):
        load_graph(clean_db, building_id + 1000)
