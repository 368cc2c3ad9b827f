"""The one frozen pipeline configuration (Recast ``rcConfig`` style).

Every field carries its unit and limit in its docstring; lengths are in metres. The leaf size is only known
once the scan's spacing is measured, so metres become cells in the stages, through the one frame object
(:class:`app.frame.OctreeFrame`, ``frame.cells(cfg.max_opening_m)``) and its documented rounding rules, never
as arithmetic scattered through the stages. Stages receive only the fields they need.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from typing import Any

from app.constants import MAX_OCTREE_DEPTH, MAX_RISER_M, MIN_STAIR_WIDTH_M, MIN_TREAD_M
from app.errors import InvalidConfig


@dataclass(frozen=True)
class IngestConfig:
    """Reading and validating LAS/LAZ input."""

    max_extent_m: float = 2000.0
    """Largest allowed extent of the cloud along any axis. [Units: m] [Limit: > 0]"""
    max_points: int = 500_000_000
    """Largest point count a header may claim. [Units: points] [Limit: >= 1]"""
    min_z_extent_m: float = 0.5
    """Smallest z extent; flatter clouds are degenerate (no storey fits). [Units: m] [Limit: > 0]"""
    chunk_points: int = 2_000_000
    """Points decoded per chunk, bounds reader memory. [Units: points] [Limit: >= 1]"""
    laz_memory_limit_bytes: int = 8 * 1024**3
    """Address-space limit of the sandboxed LAZ decoder process. [Units: bytes] [Limit: >= 256 MiB]"""
    laz_time_limit_s: float = 600.0
    """Wall-clock limit of the sandboxed LAZ decoder process. [Units: s] [Limit: > 0]"""


#: the octree leaf sizes octonav accepts [m]: below 5 mm a leaf is finer than any scanner's noise, above 1 m
#: a door is a single leaf; the API's upload schema states the same limits
LEAF_SIZE_LIMITS_M = (0.005, 1.0)


@dataclass(frozen=True)
class OctreeConfig:
    """The linear octree of full and empty space."""

    leaf_size_m: float = 0.05
    """Edge of a deepest-level leaf on a dense scan; the thesis found about 5 cm best. A sparser scan gets
    coarser leaves when ``adaptive`` is on. [Units: m] [Limit: 0.005 .. 1]"""
    adaptive: bool = True
    """Coarsen the leaf of a sparse scan so that a surface leaf holds ``points_per_leaf`` points on average
    (:mod:`app.octree.spacing`): below that most leaves of a floor are empty and the stages see holes, not
    planes. [Units: -]"""
    points_per_leaf: float = 2.0
    """Surface points a leaf should hold on average. With Poisson-like sampling two points leave ~14 % of a
    surface's leaves empty, few enough for the hole tolerance of the stages; more would blur 13-22 cm risers
    on sparse scans. [Units: points] [Limit: > 0]"""
    max_leaf_size_m: float = 0.16
    """Coarsest leaf the adaptive choice may pick: a riser of 0.13-0.22 m must still span about a leaf, and a
    0.8 m door five leaves. [Units: m] [Limit: >= leaf_size_m]"""
    density_probe_m: float = 0.25
    """Edge of the probe cells whose median point count measures the surface density. At 80 pts/m^2 a probe
    cell holds ~5 points, enough for a median. [Units: m] [Limit: > 0]"""
    density_max_samples: int = 2_000_000
    """Points counted for the density (a regular stride through the file): bounds the cost on big scans.
    [Units: points] [Limit: >= 1]"""
    min_points_per_leaf: int = 1
    """Leaves with fewer points are treated as empty (denoising). [Units: points] [Limit: >= 1]"""
    max_depth: int = MAX_OCTREE_DEPTH
    """Deepest level allowed; codes are 3 bits per level in an int64. [Units: levels] [Limit: 1 .. 21]"""


@dataclass(frozen=True)
class AlignConfig:
    """Automatic Manhattan alignment."""

    enabled: bool = True
    """Estimate and remove the building's rotation about z. [Units: -]"""
    voxel_size_m: float = 0.40
    """Voxel edge of the coarse pass that estimates wall normals; well above the noise, so a wall voxel is a
    flat patch (0.1 m voxels give estimates 5 degrees off at 2 cm noise, 0.4 m ones 0.03). [Units: m]
    [Limit: > 0]"""
    max_normal_z: float = 0.2
    """|n_z| below which a voxel normal counts as a vertical surface. [Units: -] [Limit: 0 .. 1]"""
    bin_deg: float = 0.5
    """Azimuth histogram bin (mod 90 degrees). [Units: degrees] [Limit: > 0]"""
    peak_window_deg: float = 3.0
    """Half-width around the histogram peak whose azimuths give the estimate (their weighted median).
    [Units: degrees] [Limit: > 0, < 45]"""
    max_points: int = 1_000_000
    """Points used for the estimate; larger clouds are subsampled with a regular stride. [Units: points]
    [Limit: >= 1]"""


@dataclass(frozen=True)
class NormalConfig:
    """Per-leaf plane fitting (covariance of a leaf and its face neighbours)."""

    horizontal_tolerance_deg: float = 20.0
    """A normal within this angle of vertical makes a horizontal surface. [Units: degrees] [Limit: 0 .. 45]"""
    vertical_tolerance_deg: float = 20.0
    """A normal within this angle of horizontal makes a vertical surface. [Units: degrees] [Limit: 0 .. 45]"""
    min_points: int = 3
    """Fewer points (leaf + neighbours) leave the orientation unknown. [Units: points] [Limit: >= 3]"""


@dataclass(frozen=True)
class StoreyConfig:
    """Storeys, floors and ceilings from the z histogram of full leaves."""

    peak_percentile: float = 95.0
    """Minimum peak height as a percentile of the non-zero histogram bins. [Units: %] [Limit: 0 .. 100]"""
    max_slab_thickness_m: float = 0.6
    """Floor/ceiling peak pairs closer than this are one slab. [Units: m] [Limit: > 0]"""
    min_storey_height_m: float = 2.0
    """Smallest floor-to-floor distance of two storeys over the same footprint (a split level or a dais
    beside a floor may be closer). [Units: m] [Limit: > 0]"""
    trajectory_height_min_m: float = 1.2
    """Scanner height above its floor, lower bound. [Units: m] [Limit: > 0]"""
    trajectory_height_max_m: float = 1.8
    """Scanner height above its floor, upper bound. [Units: m] [Limit: > trajectory_height_min_m]"""
    min_headroom_m: float = 1.8
    """Free height above a floor cell for it to count as walkable area. [Units: m] [Limit: > 0]"""
    min_floor_area_m2: float = 4.0
    """Walkable area a peak needs to be a floor; smaller ones are tables or landings. [Units: m^2]"""
    min_storey_area_fraction: float = 0.0
    """A floor with less area than this fraction of the largest floor is a landing; 0 (the default) lets
    mezzanines, daises and split levels of any size above ``min_floor_area_m2`` be storeys, since the
    footprint rule (``max_storey_overlap``) already rejects tables and slab undersides. [Units: -]
    [Limit: 0 .. 1]"""
    max_storey_overlap: float = 0.5
    """Two floor levels less than ``min_storey_height_m`` apart are one storey (the better walked or larger
    one) when more than this share of either's footprint lies over the other's: a table top, a counter or a
    slab underside lies over its floor, a dais or the other half of a split level beside it. [Units: -]
    [Limit: 0 .. 1]"""
    min_partial_storey_area_m2: float = 7.5
    """Walkable area a level needs to be a storey of its own beside another storey less than
    ``min_storey_height_m`` away (a dais, a mezzanine, a split level): the smallest habitable room
    (Bouwbesluit 2012, verblijfsruimte 7.5 m^2); the treads of a flight, a seat row or a counter are smaller.
    [Units: m^2] [Limit: >= 0]"""
    min_partial_walk_share: float = 0.25
    """With a trajectory, such a partial storey needs at least this share of the trajectory samples per m^2
    of the storey beside it: the scanner walks a dais or a mezzanine as it walks the floor, while a dropped
    ceiling or a slab face only catches the samples of a flight passing through. [Units: -] [Limit: 0 .. 1]"""
    floor_tolerance_m: float = 0.1
    """Largest half-width of the z band of leaves that make up one floor or ceiling level (noise spreads a
    surface over a few leaf rows). [Units: m] [Limit: > 0]"""
    min_trajectory_points: int = 3
    """Trajectory samples at scanner height above a level needed to accept it as a floor. [Units: samples]
    [Limit: >= 1]"""
    min_landing_area_m2: float = 1.5
    """Walkable area of an intermediate landing between flights (a stair tread is far smaller). [Units: m^2]
    [Limit: > 0]"""
    min_landing_height_m: float = 1.0
    """A landing lies at least this far above the storey below and below the storey above; lower platforms
    are furniture (table tops). [Units: m] [Limit: > 0]"""
    min_ceiling_area_m2: float = 4.0
    """Area with free space beneath that a level needs to be a ceiling; a peak of the non-wall z histogram
    must also stand out by this much (as leaves, peak prominence) to be a dropped-ceiling candidate.
    [Units: m^2] [Limit: > 0]"""
    column_size_m: float = 0.1
    """xy size of the columns in which the surface a trajectory sample walked on, a level's walkable
    footprint and the slab just above a level are looked up; never less than two leaves, so sparse scans
    with about one point per leaf still show the surface above. [Units: m] [Limit: > 0]"""
    surface_clearance_m: float = 0.25
    """Free space a floor leaf needs above it (a ceiling leaf below it); wall feet, furniture legs and the
    first riser have none. [Units: m] [Limit: > 0]"""


@dataclass(frozen=True)
class WallConfig:
    """Walls from the vertical cover of xy columns, at any orientation (no dominant axes assumed)."""

    max_wall_thickness_m: float = 0.5
    """Thickest wall: a wall column finds its room's floor and ceiling within half of this. [Units: m]
    [Limit: > 0]"""
    min_wall_length_m: float = 1.0
    """Length of the straight segments that describe a wall's footprint (a curved wall becomes a chain of
    them). [Units: m] [Limit: > 0]"""
    min_height_fraction: float = 0.75
    """Share of the clear height that a column of leaves, with its 8 neighbours, must cover to be wall
    rather than furniture. [Units: -] [Limit: 0 .. 1]"""
    min_column_cover: float = 0.5
    """Share of the clear height that a column's own leaves (without its neighbours) must cover to bridge a
    stretch of wall whose top is hidden: the wall below a hidden top still covers its column, the side of a
    stair flight or a cabinet beside a wall only borrows its neighbours' cover. [Units: -] [Limit: 0 .. 1]"""
    ceiling_contact_m: float = 0.15
    """Band under the ceiling that a wall column's leaves must reach into (half filled, with neighbours);
    tall lockers stop below it. [Units: m] [Limit: > 0]"""
    max_opening_m: float = 2.0
    """Widest door or window opening bridged by a lintel: leaves hanging from the ceiling within half of
    this from a wall are the wall above an opening. [Units: m] [Limit: >= 0]"""
    min_wall_height_m: float = 2.5
    """Shortest vertical run of leaves (a column with its 8 neighbours, from the floor's leaves to the
    ceiling's) that is a wall found without storeys: above the tallest furniture (2.4 m shelving on its
    floor leaf), below a room's clear height with its floor and ceiling leaves. [Units: m] [Limit: > 0]"""
    max_run_gap_m: float = 0.3
    """Longest empty stretch inside a vertical run of leaves (a column with its 8 neighbours): a glass wall
    returns a tenth to a third of the beams; a locker stays 0.35 m or more under the ceiling and does not
    join it. [Units: m] [Limit: >= 0]"""
    wall_end_tolerance_m: float = 0.6
    """The column's own upright leaves reach both ends of its run within this (a sparse scan or glass
    leaves the last leaves under the ceiling empty, and the ceiling's band claims some); a cabinet stops
    1 m or more short, a locker under a 2.5 m ceiling may not. [Units: m] [Limit: >= 0]"""
    min_run_cover: float = 0.3
    """Share of its run that a wall column's own upright leaves cover (a sparse face or one half hidden
    behind furniture still covers this much; a lintel or a table top does not). [Units: -] [Limit: 0 .. 1]"""
    line_distance_m: float = 0.15
    """Half-width of the band beside an axis-aligned wall's faces in which its columns are looked for.
    [Units: m] [Limit: > 0]"""
    max_pillar_side_m: float = 1.0
    """Largest footprint side of a free-standing floor-to-ceiling column counted as a pillar.
    [Units: m] [Limit: >= 0]"""
    obstacle_offset_m: float = 0.7
    """An axis-aligned histogram peak this close to a main wall, seen in no other storey, is furniture
    against that wall. [Units: m] [Limit: >= 0]"""
    hough_angle_tolerance_deg: float = 2.0
    """Largest deviation from the x or y axis of a Hough line verifying an axis-aligned wall. [Units:
    degrees] [Limit: 0 .. 10]"""
    hough_seed: int = 0
    """Seed of the probabilistic Hough transform, for reproducible lines. [Units: -]"""
    max_hidden_top_m: float = 0.6
    """Longest stretch of wall between wall columns whose top is hidden (behind the top of a stair flight)
    that is still wall where its leaves stay tall. [Units: m] [Limit: >= 0]"""


@dataclass(frozen=True)
class StairConfig:
    """Staircases from the sequence of their treads (walking surfaces rising in risers)."""

    max_riser_m: float = MAX_RISER_M
    """Largest riser of a stair (Bouwbesluit 2012): surfaces up to this (plus the tolerance) apart in height
    in neighbouring columns are one walking surface. [Units: m] [Limit: > 0]"""
    min_tread_m: float = MIN_TREAD_M
    """Smallest tread depth of a stair (Bouwbesluit 2012); with ``min_width_m`` and ``min_steps`` it gives the
    fewest surfaces of a staircase (its smallest treads, half seen in a sparse scan). [Units: m]
    [Limit: > 0]"""
    min_width_m: float = MIN_STAIR_WIDTH_M
    """Narrowest flight, for the fewest surfaces of a staircase. [Units: m] [Limit: > 0]"""
    min_steps: int = 3
    """Fewest risers of a flight (Bansal et al.: three make the pattern robust). [Units: -] [Limit: >= 2]"""
    dimension_tolerance_m: float = 0.02
    """Slack on the riser limits for the leaf's mean-height noise. [Units: m] [Limit: >= 0]"""
    surface_margin_m: float = 0.08
    """Leaves up to this above a staircase's walking surface are stair (a nosing, a tread's upper face);
    higher ones (railings) are not. [Units: m] [Limit: >= 0]"""
    depth_below_nosing_m: float = 0.5
    """Leaves down to this far below a staircase's walking surface are its structure (risers, strings,
    soffit). [Units: m] [Limit: >= 0]"""
    max_landing_area_m2: float = 6.0
    """Largest flat platform of a staircase taken as its landing (as deep as a flight of up to 1.6 m is
    wide, across two flights and their well); larger flat areas are levels (floors, mezzanines, ramps, the
    part of a split level a scan saw) that staircases join. [Units: m^2] [Limit: > 0]"""
    min_riser_m: float = 0.13
    """Smallest riser: a staircase joins two levels at least ``min_steps`` of them apart (lower than any
    building code's riser, so a shallow step still counts). [Units: m] [Limit: > 0, < max_riser_m]"""
    level_tolerance_m: float = 0.06
    """A walking surface this close to a storey floor is that floor, not a tread (under half the smallest
    riser, above the leaf's mean-height noise). [Units: m] [Limit: > 0, < min_riser_m / 2]"""
    flat_tolerance_m: float = 0.04
    """Largest height difference of neighbouring surfaces of one sheet (tread, landing, floor); a larger one
    is a riser (under a third of the smallest riser, so that a leaf across a nosing, its mean height between
    two steps, never joins them; well above the leaf mean's noise on a level surface). [Units: m]
    [Limit: > 0]"""
    clear_above_m: float = 0.5
    """Empty space a walking surface has straight above it (the soffit of a flight has its steps within
    this, a tread the headroom of the stair; handrails are higher). [Units: m] [Limit: > 0]"""
    min_riser_length_m: float = 1.0
    """Least total length of riser edges of a staircase (two internal risers of the narrowest flight,
    partly seen): a slope without risers (a ramp) or a lone box is no stair. [Units: m] [Limit: >= 0]"""
    min_partial_rise_m: float = 1.0
    """Least rise of a staircase that joins a level at one end only (its other end beyond the scan, a gap at
    a winder's corner): more than furniture, shelves and clutter stacked beside a floor reach by small steps
    (a seat, a table top). [Units: m] [Limit: >= 0]"""
    min_riser_share: float = 0.5
    """Least share of whole risers (at least ``min_riser_m`` less the tolerance) among the height changes
    between neighbouring surfaces of a staircase: steps, not a slope (a sloped ceiling seen from below
    changes height by a fraction of a riser per leaf; a leaf across a nosing gives a few partial steps).
    [Units: -] [Limit: 0 .. 1]"""


@dataclass(frozen=True)
class GraphConfig:
    """The navigation graph on walkable space (floors from the octree cut, stairs at leaf resolution)."""

    surface_band_m: float = 0.1
    """Half-height of the band around a storey floor (or a landing) whose floor and stair leaves are its
    walking surface. [Units: m] [Limit: > 0]"""
    support_window_m: float = 0.45
    """Side of the window over which holes in the scanned surface are tolerated; wide enough that a sparse
    scan (a point per leaf) still fills it evenly. [Units: m] [Limit: >= leaf size]"""
    support_fraction: float = 0.5
    """Share of the window's columns that must hold surface leaves for a cell without any to be standable;
    above 4/9, so a clean edge does not grow into the void beside it. [Units: -] [Limit: 0 .. 1]"""
    hole_window_m: float = 1.0
    """Side of the window in which a hole of a floor must be surrounded by scanned floor to be closed where
    the space above it is seen free (a grazed floor far from the scanner's path). [Units: m]
    [Limit: >= leaf size]"""
    hole_min_share: float = 0.15
    """Share of that window's columns that must hold floor leaves: a floor grazed at a coarse leaf still
    shows a point in a third of its cells, the clutter around a dais or a mezzanine hardly any at that
    layer's height. [Units: -] [Limit: 0 .. 1]"""
    hole_span_m: float = 1.0
    """Widest hole of a floor, between floor leaves on both sides along x or y, that is closed where the space
    above it is seen free: a hand-held scanner sweeps its beam across a floor far from its path in lines
    (the sweeps are 0.5-1 m apart on a floor 5-10 m away at ~100 pts/m^2), and a hole that wide bounded on two
    sides by scanned floor lies inside the floor. Outside a building's wall and beside a dais only one side
    is floor. On a staircase it is also the longest unseen strip between its treads and the wall beside them,
    and the widest unseen patch enclosed by its treads and walls, taken as tread: the same sweep spacing,
    and a flight's treads reach the walls that enclose it. [Units: m] [Limit: >= 0]"""
    slab_thickness_m: float = 0.6
    """A slab underside at most this far below a floor shows that a hole in the floor lies on the slab; a
    column that sees a surface further down and no slab is a void (stairwell, atrium). [Units: m]
    [Limit: > 0]"""
    body_bottom_m: float = 0.1
    """Occupied space lower than this above the surface (sills, cables, scan noise) is stepped over, not an
    obstacle. [Units: m] [Limit: >= 0]"""
    body_top_m: float = 2.0
    """Top of the body's height range: a cell with less headroom counts as an obstacle for the clearance.
    [Units: m] [Limit: > body_bottom_m]"""
    headroom_cap_m: float = 2.5
    """Headroom is measured up to this height. [Units: m] [Limit: >= body_top_m]"""
    min_headroom_m: float = 1.0
    """Cells with less headroom (under tables) get no node. [Units: m] [Limit: > body_bottom_m]"""
    min_region_m2: float = 0.5
    """Standable regions smaller than this (scan gaps under furniture) get no nodes. [Units: m^2]
    [Limit: >= 0]"""
    max_step_m: float = 0.25
    """Largest height difference between neighbouring cells joined by an edge (actors filter lower).
    [Units: m] [Limit: > 0]"""
    cut_multiple: int = 8
    """The floor graph is cut at the first leaf row above the body's lowest height whose index is divisible
    by this (thesis 3.3.1: the empty leaves there are large and tile the floor). [Units: leaves]
    [Limit: power of two >= 1]"""
    max_node_size_m: float = 1.6
    """Largest footprint of a floor node; larger cut leaves are split. [Units: m] [Limit: >= leaf size]"""
    clearance_cap_m: float = 0.5
    """Nodes at least this far from every obstacle need no finer clearance (above every profile's half
    width). [Units: m] [Limit: > 0]"""
    clearance_tolerance_m: float = 0.16
    """Largest spread of the clearance over a node's footprint nearer to obstacles (0.16: up to four leaves
    along a wall). [Units: m] [Limit: >= 0]"""
    headroom_tolerance_m: float = 0.1
    """Largest spread of the headroom over a node's footprint. [Units: m] [Limit: >= 0]"""
    min_actor_half_width_m: float = 0.1
    """Half the narrowest actor width routed (profiles start at 0.2 m): a passage whose middle is less clear
    is closed to every actor, so it is not kept at leaf resolution, and floor cells less clear than this may
    share a node however uneven. [Units: m] [Limit: >= 0]"""
    join_height_m: float = 0.5
    """A stair cell this close in height to a floor (and vice versa) is open space in that floor's clearance,
    so the foot and head of a flight keep their width. [Units: m] [Limit: >= 0]"""
    stair_margin_m: float = 1.0
    """How far a flight's clearance raster reaches onto the floors beyond its ends.
    [Units: m] [Limit: >= 0]"""
    stair_end_tolerance_m: float = 0.1
    """A flight's nodes reach this far beyond its detected first and last riser, so a footprint a leaf
    short still meets the floor. [Units: m] [Limit: >= 0]"""
    stair_gap_m: float = 0.3
    """Side of the largest unseen patch inside a staircase's measured walking surface that its layer fills:
    a foot (about 0.3 m) steps over a tread the scanner saw no point on. Only patches the surface encloses
    are filled; the well of a U-stair and the line of a railing run out to its edge. [Units: m]
    [Limit: >= 0]"""


@dataclass(frozen=True)
class WalkedConfig:
    """The space the scanner's carrier walked through (:mod:`app.enrich.walked`): free, whatever the scan
    shows there at other moments (people walking the same route, a door swung into the way)."""

    enabled: bool = True
    """Sweep the carrier's body along the trajectory when one is given. [Units: -]"""
    radius_m: float = 0.25
    """Half the shoulder width of the adult who carried the scanner (0.45-0.5 m shoulders): a leaf whose
    points' mean lies within this much (plus half a leaf, the leaf's own extent) of the walked line is
    inside the body. [Units: m] [Limit: 0 .. 0.5]"""
    foot_clearance_m: float = 0.1
    """The swept body starts this far above the floor walked on, so the floor, a threshold and a stair
    nosing are never swept away. Where the scanner head is ``storeys.trajectory_height_min_m`` ..
    ``trajectory_height_max_m`` above a storey floor that floor is the one walked on; elsewhere (on a stair,
    over a floor no storey holds) the body is swept from ``trajectory_height_min_m`` below the head only.
    [Units: m] [Limit: >= 0, < storeys.trajectory_height_min_m]"""
    head_margin_m: float = 0.1
    """The swept body ends this far above the scanner head (the hand or helmet around it), and on a storey
    floor no lower than ``carrier_height_m`` above it. [Units: m] [Limit: >= 0]"""
    carrier_height_m: float = 1.95
    """Height of the adult carrying a hand-held scanner above it: their body fills the space up to here above
    the floor walked on (1.95 m: a tall adult, 99th percentile); below every door lintel (2.0 m at the
    least). [Units: m] [Limit: 0 .. 2.0]"""
    max_sample_gap_m: float = 1.0
    """Trajectory samples further apart than this are a jump (a relocalisation or a pause in recording), not
    a walk: nothing is swept between them. [Units: m] [Limit: > 0]"""


@dataclass(frozen=True)
class PipelineConfig:
    """Everything the processing pipeline needs, grouped by stage."""

    ingest: IngestConfig = field(default_factory=IngestConfig)
    octree: OctreeConfig = field(default_factory=OctreeConfig)
    align: AlignConfig = field(default_factory=AlignConfig)
    normals: NormalConfig = field(default_factory=NormalConfig)
    storeys: StoreyConfig = field(default_factory=StoreyConfig)
    walls: WallConfig = field(default_factory=WallConfig)
    stairs: StairConfig = field(default_factory=StairConfig)
    graph: GraphConfig = field(default_factory=GraphConfig)
    walked: WalkedConfig = field(default_factory=WalkedConfig)

    def __post_init__(self) -> None:
        validate_config(self)

    def with_leaf_size(self, leaf_size_m: float) -> PipelineConfig:
        """Return a copy with another octree leaf size."""
        return dataclasses.replace(self, octree=dataclasses.replace(self.octree, leaf_size_m=leaf_size_m))

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict (written to ``summary.json`` as the config used)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PipelineConfig:
        """Build from a (possibly partial) nested dict; unknown keys are an :class:`InvalidConfig`."""
        groups = {f.name: f.type for f in dataclasses.fields(cls)}
        kwargs: dict[str, Any] = {}
        for name, values in data.items():
            if name not in groups:
                raise InvalidConfig(f"unknown config group {name!r}; expected one of {sorted(groups)}")
            group_cls = type(getattr(cls(), name))
            known = {f.name for f in dataclasses.fields(group_cls)}
            unknown = set(values) - known
            if unknown:
                raise InvalidConfig(f"unknown {name} parameter(s) {sorted(unknown)}")
            kwargs[name] = group_cls(**values)
        return cls(**kwargs)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise InvalidConfig(message)


def _within(group: str, section: object, limits: dict[str, tuple[float, float]]) -> None:
    """Every named field of ``section`` is a finite number within its closed ``(low, high)`` limits."""
    for name, (low, high) in limits.items():
        value = getattr(section, name)
        _require(
            isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
            and low <= value <= high,
            f"{group}.{name} must be a number within {low:g} .. {high:g}, got {value!r}",
        )


def _check_align_normals_walls(cfg: PipelineConfig) -> None:
    """The documented limits of the align, normals and walls sections."""
    a, n, w = cfg.align, cfg.normals, cfg.walls
    _within("align", a, {"voxel_size_m": (0.01, 5.0), "max_normal_z": (0.0, 1.0), "bin_deg": (0.01, 10.0),
                         "peak_window_deg": (0.0, 45.0), "max_points": (1, 1e12)})
    _within("normals", n, {"horizontal_tolerance_deg": (0.0, 90.0), "vertical_tolerance_deg": (0.0, 90.0),
                           "min_points": (1, 1e9)})
    lengths = ("max_wall_thickness_m", "min_wall_length_m", "ceiling_contact_m", "max_opening_m",
               "min_wall_height_m", "max_run_gap_m", "wall_end_tolerance_m", "line_distance_m",
               "max_pillar_side_m", "obstacle_offset_m", "max_hidden_top_m")
    _within("walls", w, dict.fromkeys(lengths, (0.0, 100.0)))
    shares = ("min_height_fraction", "min_column_cover", "min_run_cover")
    _within("walls", w, dict.fromkeys(shares, (0.0, 1.0)))
    _within("walls", w, {"hough_angle_tolerance_deg": (0.0, 45.0)})


def check_graph_config(cfg: GraphConfig, leaf_size_m: float) -> None:
    """Raise :class:`InvalidConfig` for a graph field outside its documented limit (``leaf_size_m``: the
    coarsest leaf the graph may be built on)."""
    checks = [
        (
            cfg.surface_band_m > 0 and cfg.max_step_m > 0 and cfg.clearance_cap_m > 0,
            "surface_band_m, max_step_m and clearance_cap_m must be > 0",
        ),
        (0 <= cfg.support_fraction <= 1, "support_fraction must be within 0 .. 1"),
        (0 <= cfg.hole_min_share <= 1 and cfg.slab_thickness_m > 0, "need 0 <= hole_min_share <= 1 and "
         "slab_thickness_m > 0"),
        (
            0 <= cfg.body_bottom_m < cfg.min_headroom_m
            and cfg.body_bottom_m < cfg.body_top_m <= cfg.headroom_cap_m,
            "need 0 <= body_bottom_m < min_headroom_m and body_bottom_m < body_top_m <= headroom_cap_m",
        ),
        (
            cfg.cut_multiple >= 1 and cfg.cut_multiple & (cfg.cut_multiple - 1) == 0,
            "cut_multiple must be a power of two >= 1",
        ),
        (
            cfg.max_node_size_m >= leaf_size_m
            and min(cfg.support_window_m, cfg.hole_window_m) >= leaf_size_m,
            "max_node_size_m, support_window_m and hole_window_m must be at least the leaf size",
        ),
        (
            min(
                cfg.clearance_tolerance_m,
                cfg.headroom_tolerance_m,
                cfg.join_height_m,
                cfg.stair_margin_m,
                cfg.stair_end_tolerance_m,
                cfg.stair_gap_m,
                cfg.hole_span_m,
                cfg.min_actor_half_width_m,
            )
            >= 0,
            "tolerances and margins must be >= 0",
        ),
    ]
    for ok, message in checks:
        if not ok:
            raise InvalidConfig(f"graph.{message}")


def validate_config(cfg: PipelineConfig) -> None:
    """Check every documented limit; raise :class:`InvalidConfig` with the offending field."""
    o, i = cfg.octree, cfg.ingest
    _require(
        math.isfinite(o.leaf_size_m) and LEAF_SIZE_LIMITS_M[0] <= o.leaf_size_m <= LEAF_SIZE_LIMITS_M[1],
        f"octree.leaf_size_m must be within {LEAF_SIZE_LIMITS_M[0]}..{LEAF_SIZE_LIMITS_M[1]:g} m, "
        f"got {o.leaf_size_m}",
    )
    _require(o.min_points_per_leaf >= 1, "octree.min_points_per_leaf must be >= 1")
    _require(
        math.isfinite(o.points_per_leaf) and o.points_per_leaf > 0,
        f"octree.points_per_leaf must be > 0, got {o.points_per_leaf}",
    )
    _require(
        math.isfinite(o.max_leaf_size_m) and o.leaf_size_m <= o.max_leaf_size_m <= 1.0,
        f"octree.max_leaf_size_m must be within leaf_size_m..1 m, got {o.max_leaf_size_m}",
    )
    _require(
        math.isfinite(o.density_probe_m) and 0 < o.density_probe_m <= 10.0,
        f"octree.density_probe_m must be within 0..10 m, got {o.density_probe_m}",
    )
    _require(o.density_max_samples >= 1, "octree.density_max_samples must be >= 1")
    _require(1 <= o.max_depth <= MAX_OCTREE_DEPTH, f"octree.max_depth must be within 1..{MAX_OCTREE_DEPTH}")
    _require(i.max_extent_m > 0 and math.isfinite(i.max_extent_m), "ingest.max_extent_m must be > 0")
    _require(i.max_points >= 1, "ingest.max_points must be >= 1")
    _require(i.chunk_points >= 1, "ingest.chunk_points must be >= 1")
    _require(i.laz_memory_limit_bytes >= 256 * 1024**2, "ingest.laz_memory_limit_bytes must be >= 256 MiB")
    s = cfg.storeys
    _require(
        0 < s.trajectory_height_min_m < s.trajectory_height_max_m,
        "storeys.trajectory_height_min_m must be > 0 and below trajectory_height_max_m",
    )
    _require(0 <= s.peak_percentile <= 100, "storeys.peak_percentile must be within 0..100")
    check_stair_config(cfg.stairs)
    _check_align_normals_walls(cfg)
    w = cfg.walked
    _require(0 <= w.radius_m <= 0.5, f"walked.radius_m must be within 0..0.5 m, got {w.radius_m}")
    _require(
        0 <= w.foot_clearance_m < s.trajectory_height_min_m,
        "walked.foot_clearance_m must be >= 0 and below storeys.trajectory_height_min_m",
    )
    _require(w.head_margin_m >= 0, "walked.head_margin_m must be >= 0")
    _require(0 <= w.carrier_height_m <= 2.0, "walked.carrier_height_m must be within 0..2 m")
    _require(w.max_sample_gap_m > 0, "walked.max_sample_gap_m must be > 0")
    # the graph is built on the leaf the scan's density picks, at most the coarsest adaptive leaf
    coarsest = max(o.leaf_size_m, o.max_leaf_size_m) if o.adaptive else o.leaf_size_m
    check_graph_config(cfg.graph, coarsest)


def check_stair_config(cfg: StairConfig) -> None:
    """Raise :class:`InvalidConfig` for a field outside its documented limit."""
    checks = [
        (cfg.max_riser_m > 0, "max_riser_m must be > 0"),
        (cfg.min_tread_m > 0, "min_tread_m must be > 0"),
        (cfg.min_width_m > 0, "min_width_m must be > 0"),
        (cfg.min_steps >= 2, "min_steps must be >= 2"),
        (
            min(cfg.dimension_tolerance_m, cfg.surface_margin_m, cfg.depth_below_nosing_m) >= 0,
            "dimension_tolerance_m, surface_margin_m and depth_below_nosing_m must be >= 0",
        ),
        (cfg.max_landing_area_m2 > 0, "max_landing_area_m2 must be > 0"),
        (0 < cfg.min_riser_m < cfg.max_riser_m, "need 0 < min_riser_m < max_riser_m"),
        (0 < cfg.level_tolerance_m < cfg.min_riser_m / 2, "need 0 < level_tolerance_m < min_riser_m / 2"),
        (min(cfg.flat_tolerance_m, cfg.clear_above_m) > 0, "flat_tolerance_m and clear_above_m must be > 0"),
        (cfg.min_riser_length_m >= 0, "min_riser_length_m must be >= 0"),
        (0 <= cfg.min_riser_share <= 1, "min_riser_share must be within 0 .. 1"),
        (cfg.min_partial_rise_m >= 0, "min_partial_rise_m must be >= 0"),
    ]
    for ok, message in checks:
        if not ok:
            raise InvalidConfig(f"stairs.{message}")
