"""Every hostile file is refused with its own one-line message, by the library and by ``octonav ingest``."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hostile_files import GENERATORS, generate_all, laz_corrupt_chunk_table

from app.config import IngestConfig
from app.errors import InvalidPointCloud
from app.io import read_point_cloud, validate_header

PROJECT_ROOT = Path(__file__).resolve().parents[1]
CFG = IngestConfig()
#: failure modes only visible once the points are decoded; all others the raw header check must catch
FOUND_WHEN_DECODING = {"inf_coordinates", "lying_bounds", "flat_data_tall_header", "laz_corrupt_chunk_table",
                       "laz_count_exceeds_data"}


@pytest.mark.parametrize("generator", GENERATORS, ids=lambda g: g.__name__)
def test_hostile_file_is_refused_with_its_rule(tmp_path, generator):
    hostile = generator(tmp_path)
    with pytest.raises(InvalidPointCloud) as caught:
        read_point_cloud(hostile.path, CFG)
    message = str(caught.value)
    assert hostile.expected in message
    assert message.startswith(f"{hostile.path}: ") and "\n" not in message


@pytest.mark.parametrize("generator", GENERATORS, ids=lambda g: g.__name__)
def test_header_check_alone_catches_header_faults(tmp_path, generator):
    hostile = generator(tmp_path)
    if generator.__name__ in FOUND_WHEN_DECODING:
        assert validate_header(hostile.path, CFG).point_count > 0
    else:
        with pytest.raises(InvalidPointCloud, match="."):
            validate_header(hostile.path, CFG)


def test_at_least_fifteen_distinct_rules(tmp_path):
    hostile = generate_all(tmp_path)
    assert len({h.path for h in hostile}) == len(hostile) >= 15
    assert len({h.expected for h in hostile}) >= 15


def test_corrupt_chunk_table_returns_quickly_under_the_default_limit(tmp_path):
    hostile = laz_corrupt_chunk_table(tmp_path)
    start = time.perf_counter()
    with pytest.raises(InvalidPointCloud, match="could not be decoded"):
        read_point_cloud(hostile.path, CFG)
    assert time.perf_counter() - start < 10.0


CLI_CASES = ("not_las_text", "lying_bounds", "laz_corrupt_chunk_table")


@pytest.mark.db
@pytest.mark.slow
@pytest.mark.parametrize("name", CLI_CASES)
def test_cli_ingest_refuses_hostile_file_and_stores_nothing(tmp_path, database_url, name):
    import psycopg

    def row_counts() -> tuple[int, ...]:
        with psycopg.connect(database_url) as connection:
            return tuple(connection.execute(f"SELECT count(*) FROM {table}").fetchone()[0]
                         for table in ("octonav.buildings", "octonav.leaves"))

    generator = next(g for g in GENERATORS if g.__name__ == name)
    hostile = generator(tmp_path)
    before = row_counts()
    env = {**os.environ, "DATABASE_URL": database_url,
           "PYTHONPATH": os.pathsep.join(filter(None, [str(PROJECT_ROOT), os.environ.get("PYTHONPATH")]))}
    command = [sys.executable, "-m", "app.cli", "ingest", str(hostile.path), "--name", name]
    done = subprocess.run(command, env=env, cwd=PROJECT_ROOT, capture_output=True, text=True, timeout=120,
                          check=False)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and hostile.expected in lines[0], done.stderr
    # other tests may share the database: the refused file must add no row, whatever was there before
    assert row_counts() == before


@pytest.mark.db
@pytest.mark.parametrize("generator", GENERATORS, ids=lambda g: g.__name__)
def test_every_hostile_file_exits_2_through_the_cli_and_stores_nothing(tmp_path, clean_db, generator):
    """In-process CLI (typer's runner) for every rule; the subprocess test above covers a few end to end."""
    import psycopg
    from typer.testing import CliRunner

    from app.cli import app

    hostile = generator(tmp_path)
    result = CliRunner().invoke(app, ["ingest", str(hostile.path), "--db", clean_db])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("octonav: error:") and hostile.expected in lines[0]
    with psycopg.connect(clean_db) as connection:
        counts = [connection.execute(f"SELECT count(*) FROM octonav.{t}").fetchone()[0]
                  for t in ("buildings", "leaves", "storeys", "stairs", "graph_nodes")]
    assert counts == [0, 0, 0, 0, 0]


@pytest.mark.db
def test_a_good_file_ingests_and_info_reports_it(tmp_path, clean_db):
    from typer.testing import CliRunner

    from app.cli import app
    from app.synth import SUITE, generate, write_scan

    path = tmp_path / "good.laz"
    write_scan(generate(SUITE["simple"].replace(density_per_m2=120.0)), path)
    runner = CliRunner()
    ingested = runner.invoke(app, ["ingest", str(path), "--name", "good", "--db", clean_db])
    assert ingested.exit_code == 0, ingested.output
    building_id = int(ingested.stdout.strip().splitlines()[-1])
    info = runner.invoke(app, ["info", str(building_id), "--db", clean_db])
    assert info.exit_code == 0 and '"name": "good"' in info.stdout
    assert '"full_leaf_count"' in info.stdout and '"storey_count": 2' in info.stdout
    missing = runner.invoke(app, ["info", str(building_id + 1000), "--db", clean_db])
    assert missing.exit_code == 2
