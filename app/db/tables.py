"""SQLAlchemy Core tables of schema ``octonav`` (the shape migration 0001 creates).

Frames (metres, SRID 0 in every table): ``leaves``, ``graph_nodes`` and ``graph_edges`` are in the building's
*local octree frame*; ``storeys`` and ``stairs`` are in *input* coordinates (those of the uploaded cloud). The
``buildings`` row keeps the input coordinates of the local origin and the rotation about z, and, once
georeferenced, the world transform and its SRID; the analysts' views (migration 0006) show every geometry in
input and world coordinates (``*_input``, ``*_world``), see docs/sql.md.
"""

from __future__ import annotations

from sqlalchemy import (
    REAL,
    BigInteger,
    Boolean,
    Column,
    DateTime,
    Double,
    ForeignKey,
    Identity,
    Index,
    Integer,
    MetaData,
    PrimaryKeyConstraint,
    SmallInteger,
    Table,
    Text,
    UniqueConstraint,
    func,
    text,
)
from sqlalchemy.dialects.postgresql import JSONB
from sqlalchemy.types import UserDefinedType

from app.public_ids import BUILDING_PREFIX, JOB_PREFIX, column_default_sql

SCHEMA = "octonav"
metadata = MetaData(schema=SCHEMA)


class Geometry(UserDefinedType[object]):
    """PostGIS ``geometry(<kind>, <srid>)`` column type (values travel as EWKB/WKT; no ORM mapping)."""

    cache_ok = True

    def __init__(self, kind: str, srid: int = 0) -> None:
        self.kind = kind
        self.srid = srid

    def get_col_spec(self, **kw: object) -> str:
        return f"geometry({self.kind}, {self.srid})"


def _building_fk() -> Column[int]:
    return Column(
        "building_id", BigInteger, ForeignKey(f"{SCHEMA}.buildings.id", ondelete="CASCADE"), nullable=False
    )


buildings = Table(
    "buildings",
    metadata,
    Column("id", BigInteger, Identity(always=False), primary_key=True),
    Column(
        "public_id", Text, nullable=False, unique=True, server_default=column_default_sql(BUILDING_PREFIX)
    ),
    Column("organisation", Text, nullable=False, server_default=text("'default'")),
    Column("name", Text, nullable=False),
    Column("status", Text, nullable=False, server_default=text("'ready'")),
    Column("source_sha256", Text, nullable=False),
    Column("point_count", BigInteger, nullable=False),
    Column("origin_x", Double, nullable=False),
    Column("origin_y", Double, nullable=False),
    Column("origin_z", Double, nullable=False),
    Column("rotation_deg", Double, nullable=False, server_default=text("0")),
    Column("leaf_size_m", Double, nullable=False),
    Column("depth", SmallInteger, nullable=False),
    Column("root_x", Double, nullable=False, server_default=text("0")),
    Column("root_y", Double, nullable=False, server_default=text("0")),
    Column("root_z", Double, nullable=False, server_default=text("0")),
    Column("srid", Integer),
    Column("georeference", JSONB),
    Column("summary", JSONB),
    Column("source_path", Text),
    Column("reprocess_requested", Boolean, nullable=False, server_default=text("false")),
    Column("created_at", DateTime(timezone=True), nullable=False, server_default=func.now()),
    Column("updated_at", DateTime(timezone=True), nullable=False, server_default=func.now()),
    UniqueConstraint("organisation", "source_sha256", name="buildings_organisation_source_key"),
)

leaves = Table(
    "leaves",
    metadata,
    # no foreign key: a trigger on buildings drops the building's partition (see migration 0001)
    Column("building_id", BigInteger, nullable=False),
    Column("level", SmallInteger, nullable=False),
    Column("code", BigInteger, nullable=False),
    Column("occupied", Boolean, nullable=False),
    Column("point_count", Integer, nullable=False),
    Column("class", SmallInteger, nullable=False, server_default=text("1")),
    Column("storey", SmallInteger),
    Column("nx", REAL),
    Column("ny", REAL),
    Column("nz", REAL),
    Column("geom", Geometry("LineStringZ"), nullable=False),
    PrimaryKeyConstraint("building_id", "occupied", "level", "code", name="leaves_pkey"),
    Index(
        "leaves_geom_idx",
        "geom",
        postgresql_using="brin",
        postgresql_ops={"geom": "brin_geometry_inclusion_ops_3d"},
        postgresql_with={"pages_per_range": 32},
    ),
    postgresql_partition_by="LIST (building_id)",
)
"""One partition ``leaves_<building_id>`` per building, itself split by ``occupied`` into
``leaves_<building_id>_full`` and ``leaves_<building_id>_empty`` (migration 0007; see 0001 for why BRIN)."""

storeys = Table(
    "storeys",
    metadata,
    _building_fk(),
    Column("position", SmallInteger, nullable=False),
    Column("number", SmallInteger, nullable=False),
    Column("floor_z", Double, nullable=False),
    Column("ceiling_z", Double),
    Column("landing", Boolean, nullable=False, server_default=text("false")),
    Column("area_m2", Double),
    PrimaryKeyConstraint("building_id", "position", name="storeys_pkey"),
)

stairs = Table(
    "stairs",
    metadata,
    _building_fk(),
    Column("id", Integer, nullable=False),
    Column("footprint", Geometry("Polygon")),
    Column("bottom_z", Double, nullable=False),
    Column("top_z", Double, nullable=False),
    Column("bottom_storey", SmallInteger),
    Column("top_storey", SmallInteger),
    Column("direction", Text),
    Column("riser_m", Double),
    Column("tread_m", Double),
    Column("width_m", Double),
    PrimaryKeyConstraint("building_id", "id", name="stairs_pkey"),
)

api_keys = Table(
    "api_keys",
    metadata,
    Column("id", BigInteger, Identity(always=False), primary_key=True),
    Column("organisation", Text, nullable=False),
    Column("prefix", Text, nullable=False, unique=True),
    Column("key_sha256", Text, nullable=False, unique=True),
    Column("label", Text),
    Column("created_at", DateTime(timezone=True), nullable=False, server_default=func.now()),
    Column("revoked_at", DateTime(timezone=True)),
)
"""Only the sha256 of a key is stored (migration 0003)."""

jobs = Table(
    "jobs",
    metadata,
    Column("id", BigInteger, Identity(always=False), primary_key=True),
    Column("public_id", Text, nullable=False, unique=True, server_default=column_default_sql(JOB_PREFIX)),
    Column("organisation", Text, nullable=False),
    Column("building_id", BigInteger, ForeignKey(f"{SCHEMA}.buildings.id", ondelete="SET NULL")),
    Column("state", Text, nullable=False, server_default=text("'queued'")),
    Column("stage", Text),
    Column("progress_pct", REAL, nullable=False, server_default=text("0")),
    Column("error_code", Text),
    Column("error_message", Text),
    Column("attempts", Integer, nullable=False, server_default=text("0")),
    Column("name", Text, nullable=False),
    Column("filename", Text),
    Column("source_sha256", Text, nullable=False),
    Column("source_path", Text, nullable=False),
    Column("source_bytes", BigInteger, nullable=False),
    Column("trajectory_path", Text),
    Column("params", JSONB, nullable=False, server_default=text("'{}'::jsonb")),
    Column("queue_job_id", BigInteger),
    Column("created_at", DateTime(timezone=True), nullable=False, server_default=func.now()),
    Column("started_at", DateTime(timezone=True)),
    Column("finished_at", DateTime(timezone=True)),
    Column("updated_at", DateTime(timezone=True), nullable=False, server_default=func.now()),
)
"""Processing jobs (state queued/running/succeeded/failed); ``queue_job_id`` is the procrastinate job."""
