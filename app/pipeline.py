"""The one driver that knows the order of the stages (Recast ``Sample_SoloMesh`` style).

Every stage is a pure function of arrays; this module reads the input, runs the stages in order under a
per-stage timer, maps results back to input coordinates and hands them to the outputs (files, database).
Nothing else chains stages.
"""

from __future__ import annotations

import dataclasses
import json
import math
import threading
from concurrent.futures import ThreadPoolExecutor
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from app import align
from app.config import PipelineConfig
from app.constants import NO_STOREY, LeafClass
from app.enrich import normals as normals_stage
from app.errors import InvalidPointCloud
from app.frame import LocalFrame
from app.octree import build as octree_build
from app.octree import neighbours
from app.octree import spacing as octree_spacing
from app.octree.types import Octree
from app.timing import BuildContext, peak_rss_bytes

if TYPE_CHECKING:
    from app.enrich import stairs, storeys, walls
    from app.graph.types import NavGraph
    from app.io import las

#: modules of the stages after ``read``, imported on first use and not at start-up: scipy.signal,
#: scipy.ndimage and skimage take about 1.3 s to import, and a command that reads a file should start at once
LATER_STAGE_MODULES = (
    "app.enrich.storeys",
    "app.enrich.walked",
    "app.enrich.walls",
    "app.enrich.stairs",
    "app.enrich.obstacles",
    "app.graph",
    "app.outputs.summary",
)


def import_later_stages() -> threading.Thread:
    """Import :data:`LATER_STAGE_MODULES` in a background thread (while the input is read) and return it.

    The LAZ decoder child decodes and this process mostly waits on its pipe, so the imports run beside the
    read instead of before it. A stage that needs a module before it is loaded waits on Python's import
    lock; an import error surfaces there, in the stage, where the module is imported again.
    """

    def load() -> None:
        import importlib

        for name in LATER_STAGE_MODULES:
            try:
                importlib.import_module(name)
            except ImportError:  # raised again where the stage imports it
                return

    thread = threading.Thread(target=load, name="octonav-imports", daemon=True)
    thread.start()
    return thread


#: the navigation graph beside labelled.laz and summary.json
GRAPH_FILE = "graph.npz"
STAGES = (
    "read",
    "align",
    "octree",
    "normals",
    "storeys",
    "walked",
    "walls",
    "stairs",
    "obstacles",
    "labels",
    "graph",
    "write",
)


@dataclass(frozen=True)
class Enrichment:
    """Per-leaf labels and the storey/stair records of one building."""

    leaf_class: np.ndarray
    leaf_storey: np.ndarray
    leaf_normals: np.ndarray
    transient: np.ndarray
    """(n_full,) bool, leaves inside the body the scanner's carrier swept (unclassified, free space)."""
    storeys: storeys.StoreyResult
    stairs: stairs.StairResult
    walls: walls.WallResult


@dataclass(frozen=True)
class ProcessResult:
    """What one run of the pipeline produced."""

    summary: dict[str, Any]
    building_id: int | None
    octree: Octree
    enrichment: Enrichment
    graph: NavGraph
    frame: LocalFrame


def enrich(
    octree: Octree,
    trajectory_local: np.ndarray | None,
    config: PipelineConfig,
    ctx: BuildContext,
    *,
    face_neighbours: np.ndarray | None = None,
) -> Enrichment:
    """Steps 4-8: normals, storeys, walls, stairs, obstacles on the full leaves of ``octree``.

    ``face_neighbours`` are :func:`app.octree.neighbours.full_face_neighbours` of the full leaves when
    already known (the octree build finds them alongside); found here otherwise. Each step is one function
    below, timed as its stage.

    Raises
    ------
    InvalidPointCloud
        The cloud holds no storey and not even a floor's worth of horizontal surface.
    """
    # loaded before the first stage's timer (the background import of app.pipeline may still be on them)
    from app.enrich import obstacles, stairs, storeys, walked, walls  # noqa: F401

    with ctx.stage("normals"):
        oriented = _orient_leaves(octree, config, face_neighbours)
    with ctx.stage("storeys"):
        storey_result = _find_storeys(octree, oriented.orientation, trajectory_local, config)
    with ctx.stage("walked"):
        transient = _swept_leaves(octree, oriented.orientation, trajectory_local, storey_result, config)
    with ctx.stage("walls"):
        wall_result = _find_walls(octree, oriented.orientation, storey_result, transient, config)
    with ctx.stage("stairs"):
        stair_result = _find_stairs(octree, oriented.orientation, storey_result, wall_result, config)
    with ctx.stage("obstacles"):
        leaf_class = _assign_classes(octree, storey_result, wall_result, stair_result, config)
        # a staircase's structure (risers, strings) the walker climbed past stays stair
        transient = transient & ~stair_result.is_stair
        leaf_class[transient] = LeafClass.UNCLASSIFIED
    return Enrichment(
        leaf_class=leaf_class,
        leaf_storey=storey_result.leaf_storey,
        leaf_normals=oriented.normals,
        transient=transient,
        storeys=storey_result,
        stairs=stair_result,
        walls=wall_result,
    )


@dataclass(frozen=True)
class LeafOrientation:
    """Step 4's result: the plane normal of every full leaf and its orientation class."""

    normals: np.ndarray
    """(n_full, 3) float32, normal of the leaf's plane fit (:func:`app.enrich.normals.leaf_normals`)."""
    orientation: np.ndarray
    """(n_full,) ``ORIENT_*`` code of :mod:`app.enrich.normals` (unknown where no plane fits)."""


def _orient_leaves(
    octree: Octree, config: PipelineConfig, face_neighbours: np.ndarray | None
) -> LeafOrientation:
    """Step 4: plane normals of the full leaves (with their face neighbours) and their orientation."""
    full = octree.full
    face = face_neighbours if face_neighbours is not None else neighbours.full_face_neighbours(full.codes)
    leaf_normals, planarity = normals_stage.leaf_normals(
        full.counts, full.sum_xyz, full.sum_outer, face, min_points=config.normals.min_points
    )
    orientation = normals_stage.classify_orientation(
        leaf_normals,
        planarity > 0,
        horizontal_tolerance_deg=config.normals.horizontal_tolerance_deg,
        vertical_tolerance_deg=config.normals.vertical_tolerance_deg,
    )
    return LeafOrientation(normals=leaf_normals, orientation=orientation)


def _find_storeys(
    octree: Octree, orientation: np.ndarray, trajectory_local: np.ndarray | None, config: PipelineConfig
) -> storeys.StoreyResult:
    """Step 5: storeys, floors and ceilings; a cloud without a floor's worth of horizontal surface is refused.

    Parameters
    ----------
    octree : Octree
    orientation : (n_full,) int8
        :attr:`LeafOrientation.orientation`.
    trajectory_local : (t, 3) float or None
        The scanner's path in the local frame [m].
    config : PipelineConfig

    Raises
    ------
    InvalidPointCloud
        No storey and less horizontal surface than ``config.storeys.min_floor_area_m2``.
    """
    from app.enrich import storeys

    full, frame = octree.full, octree.frame
    storey_result = storeys.detect_storeys(
        full.ijk, orientation, frame=frame, trajectory_local=trajectory_local, cfg=config.storeys
    )
    horizontal = np.count_nonzero(orientation == normals_stage.ORIENT_HORIZONTAL)
    horizontal_m2 = frame.area_m2(horizontal)
    if not any(not storey.landing for storey in storey_result.storeys) and (
        horizontal_m2 < config.storeys.min_floor_area_m2
    ):
        # not even a floor's worth of horizontal surface: no building part, not an empty "ready" result;
        # a capture with a ceiling but no floor goes on (its ceiling and walls are labelled, a warning
        # says that no walkable floor was found)
        raise InvalidPointCloud(
            f"no storey found in {int(full.counts.sum())} points ({len(full.ijk)} occupied leaves): the "
            "cloud is too small, too sparse or too flat to hold a floor with headroom above it"
        )
    return storey_result


def _swept_leaves(
    octree: Octree,
    orientation: np.ndarray,
    trajectory_local: np.ndarray | None,
    storey_result: storeys.StoreyResult,
    config: PipelineConfig,
) -> np.ndarray:
    """Step 5, walked: (n_full,) bool, the leaves inside the body the scanner's carrier swept along its
    path."""
    from app.enrich import walked

    return walked.swept_leaves(
        octree.full,
        trajectory_local,
        storey_result.storeys,
        frame=octree.frame,
        min_height_m=config.storeys.trajectory_height_min_m,
        max_height_m=config.storeys.trajectory_height_max_m,
        cfg=config.walked,
        standable=orientation == normals_stage.ORIENT_HORIZONTAL,
    )


def _find_walls(
    octree: Octree,
    orientation: np.ndarray,
    storey_result: storeys.StoreyResult,
    transient: np.ndarray,
    config: PipelineConfig,
) -> walls.WallResult:
    """Step 6: walls among the leaves that are neither floor, ceiling nor swept by the walker (``transient``,
    (n_full,) bool)."""
    from app.enrich import walls

    available = ~(storey_result.is_floor | storey_result.is_ceiling | transient)
    return walls.detect_walls(
        octree.full.ijk,
        orientation,
        storey_result.leaf_storey,
        storey_result.storeys,
        available,
        frame=octree.frame,
        cfg=config.walls,
    )


def _find_stairs(
    octree: Octree,
    orientation: np.ndarray,
    storey_result: storeys.StoreyResult,
    wall_result: walls.WallResult,
    config: PipelineConfig,
) -> stairs.StairResult:
    """Step 7: staircases among the leaves that are neither floor, ceiling nor wall (none without a
    storey)."""
    from app.enrich import stairs

    full, frame = octree.full, octree.frame
    # the stair stage sees the swept leaves too: the walker climbed the flight, so the body swept along
    # it holds the risers and strings the staircase is made of
    available = ~(storey_result.is_floor | storey_result.is_ceiling | wall_result.is_wall)
    # a staircase leads between walkable levels: a scan with no storey floor (a capture aimed at the
    # ceiling) has none to join, and what rises in it is a shelf or the slope of a roof
    if not storey_result.storeys:
        return stairs.no_staircases(len(full), frame)
    return stairs.detect_stairs(
        full.ijk,
        orientation,
        storey_result.leaf_storey,
        storey_result.storeys,
        available,
        frame=frame,
        cfg=config.stairs,
        mean_z_m=frame.origin[2] + full.sum_xyz[:, 2] / full.counts,
        floor=storey_result.is_floor,
        ceiling=storey_result.is_ceiling,
    )


def _assign_classes(
    octree: Octree,
    storey_result: storeys.StoreyResult,
    wall_result: walls.WallResult,
    stair_result: stairs.StairResult,
    config: PipelineConfig,
) -> np.ndarray:
    """Step 8: (n_full,) :class:`~app.constants.LeafClass` code of every full leaf, what no stage
    claimed being an obstacle."""
    from app.enrich import obstacles, storeys

    full = octree.full
    # what no stage claimed inside a slab (the edge round a stairwell) is structure, not an obstacle
    in_slab = storeys.slab_leaves(
        full.ijk,
        storey_result.storeys,
        frame=octree.frame,
        max_slab_thickness_m=config.storeys.max_slab_thickness_m,
    )
    return obstacles.assign_classes(
        len(full),
        is_floor=storey_result.is_floor,
        is_ceiling=storey_result.is_ceiling,
        is_wall=wall_result.is_wall | in_slab,
        is_stair=stair_result.is_stair,
        leaf_storey=storey_result.leaf_storey,
    )


def per_point_labels(point_leaf: np.ndarray, enrichment: Enrichment) -> tuple[np.ndarray, np.ndarray]:
    """Project leaf labels back to the points (input order); denoised points stay unclassified.

    Returns
    -------
    classification : (n,) uint8
    storey : (n,) int16
    """
    leaf_class = enrichment.leaf_class.astype(np.uint8, copy=False)
    leaf_storey = enrichment.leaf_storey.astype(np.int16, copy=False)
    in_leaf = point_leaf >= 0
    if in_leaf.all():  # no denoising (the default): one gather each, on the path to labelled.laz
        return leaf_class[point_leaf], leaf_storey[point_leaf]
    safe = np.where(in_leaf, point_leaf, 0)
    classification = np.where(in_leaf, leaf_class[safe], np.uint8(LeafClass.UNCLASSIFIED))
    storey = np.where(in_leaf, leaf_storey[safe], np.int16(NO_STOREY))
    return classification.astype(np.uint8, copy=False), storey.astype(np.int16, copy=False)


def save_to_database(
    database_url: str,
    name: str,
    organisation: str,
    cloud: las.PointCloud,
    frame: LocalFrame,
    octree: Octree,
    enrichment: Enrichment,
    graph: NavGraph,
    summary: dict[str, Any],
) -> int:
    """Store the building's row, leaves with labels, storeys, stairs and graph in one transaction."""
    from app.db import repository

    return repository.save_building(
        database_url,
        name=name,
        organisation=organisation,
        source_sha256=cloud.sha256,
        point_count=int(cloud.header.point_count),
        origin_xyz=frame.origin.tolist(),
        rotation_deg=math.degrees(frame.rotation_rad),
        octree=octree,
        leaf_class=enrichment.leaf_class,
        leaf_storey=enrichment.leaf_storey,
        leaf_normals=enrichment.leaf_normals,
        storeys=summary["storeys"],
        stairs=summary["stairs"],
        summary=summary,
        graph=graph,
    )


def process(
    input_path: Path,
    out_dir: Path | None = None,
    *,
    trajectory_path: Path | None = None,
    config: PipelineConfig | None = None,
    database_url: str | None = None,
    name: str | None = None,
    organisation: str = "default",
    ctx: BuildContext | None = None,
) -> ProcessResult:
    """Run the whole chain on one LAS/LAZ file.

    Writes ``labelled.laz`` and ``summary.json`` into ``out_dir`` when given, and the building's rows into the
    database when ``database_url`` is given (one transaction). Input is fully validated before anything is
    written, so bad input leaves no files and no rows. ``labelled.laz`` is encoded by the LAZ decoder child
    while the graph is built and saved; an error on the way leaves no ``labelled.laz`` either.

    Raises
    ------
    InvalidPointCloud
        The input (or its trajectory) is not a usable point cloud.
    """
    config = config or PipelineConfig()
    ctx = ctx or BuildContext(stage_order=STAGES)
    input_path = Path(input_path)
    import_later_stages()

    # the LAZ decoder child keeps the decoded points until labelled.laz is written; the stack ends it on any
    # exit, also on errors
    with ExitStack() as open_input:
        scan = _read(input_path, trajectory_path, config, ctx, open_input)
        aligned, local = _align(scan, config, ctx)
        indexed, face = _build_octree(local, config, ctx)
        del local  # the later stages read the points through the octree's leaves only
        octree, config = indexed.octree, indexed.config
        enrichment = enrich(octree, aligned.trajectory_local, config, ctx, face_neighbours=face)
        del face
        background = _start_labelled(scan.source, out_dir, octree, enrichment, ctx, open_input)
        graph = _navigation_graph(octree, enrichment, config, ctx)
        run = _Run(input_path, aligned.cloud, scan.trajectory_path, aligned.frame, octree, enrichment, graph)
        target = _Target(out_dir, database_url, name or input_path.stem, organisation)
        result = _write(
            run, target, config, ctx, background, surface_density_per_m2=indexed.spacing.density_per_m2
        )
        _finish_summary(result.summary, ctx, aligned.cloud, scan.source.decoder_pid, out_dir)
        return result


@dataclass(frozen=True)
class _Scan:
    """Step 1's result: the open input and the scanner's path beside it."""

    source: las.PointCloudReader
    """The open point cloud (it holds the input coordinates until :func:`_align` releases them)."""
    trajectory_path: Path | None
    trajectory_xyz: np.ndarray | None
    """(t, 3) float64, the scanner's path in input coordinates [m]; None without a trajectory."""


def _read(
    input_path: Path,
    trajectory_path: Path | None,
    config: PipelineConfig,
    ctx: BuildContext,
    open_input: ExitStack,
) -> _Scan:
    """Step 1: read and validate everything before any output exists; ``open_input`` closes the input."""
    with ctx.stage("read"):
        from app.io import las, trajectory

        source = open_input.enter_context(las.open_point_cloud(input_path, config.ingest))
        traj_path = trajectory_path or trajectory.find_trajectory(input_path)
        traj_xyz = trajectory.read_trajectory(traj_path, config.ingest) if traj_path else None
    return _Scan(source=source, trajectory_path=traj_path, trajectory_xyz=traj_xyz)


@dataclass(frozen=True)
class _Aligned:
    """Step 2's result: the local frame, and the cloud and the scanner's path in it."""

    frame: LocalFrame
    cloud: las.PointCloud
    """The input cloud without its coordinates (:meth:`app.io.las.PointCloudReader.release_coordinates`)."""
    trajectory_local: np.ndarray | None
    """(t, 3) float64, the scanner's path in the local frame [m]; None without a trajectory."""


def _align(scan: _Scan, config: PipelineConfig, ctx: BuildContext) -> tuple[_Aligned, np.ndarray]:
    """Step 2: Manhattan alignment into the local frame.

    Returns the frame's record and, beside it rather than in it, the local copy of the coordinates: the
    caller holds its only reference and drops it once the octree is built.
    """
    with ctx.stage("align"):
        frame = _local_frame(scan.source.cloud, config)
        local = frame.to_local_columns(scan.source.cloud.xyz)
        traj_local = frame.to_local(scan.trajectory_xyz) if scan.trajectory_xyz is not None else None
        # the input coordinates are not read again: only the local copy stays for the later stages
        cloud = scan.source.release_coordinates()
    return _Aligned(frame=frame, cloud=cloud, trajectory_local=traj_local), local


def _local_frame(cloud: las.PointCloud, config: PipelineConfig) -> LocalFrame:
    """Step 2: the frame at the cloud's minimum, turned to the building's axes (unless alignment is off)."""
    origin = cloud.mins
    enabled = config.align.enabled
    rotation = align.estimate_rotation(cloud.xyz, config.align) if enabled else 0.0
    return LocalFrame(origin=origin, rotation_rad=rotation)


@dataclass(frozen=True)
class _Indexed:
    """Step 3's result: the octree and the configuration at its leaf size."""

    octree: Octree
    config: PipelineConfig
    """The run's configuration at the octree's leaf size (``PipelineConfig.with_leaf_size``)."""
    spacing: octree_spacing.SurfaceSpacing
    """The scan's surface density the leaf size was chosen from."""


def _build_octree(
    local: np.ndarray, config: PipelineConfig, ctx: BuildContext
) -> tuple[_Indexed, np.ndarray | None]:
    """Step 3: linear octree of full and empty space, its leaf chosen from the scan's point spacing (every
    later stage reads the leaf size from the octree's frame).

    Returns the octree's record and, beside it, the face neighbours of its full leaves
    (:func:`app.octree.neighbours.full_face_neighbours`), which only the normals need: the caller drops
    them after the enrichment.
    """
    with ctx.stage("octree"):
        spacing = octree_spacing.choose_leaf_size(local, config.octree)
        config = config.with_leaf_size(spacing.leaf_size_m)
        octree, face = octree_build.build_octree_and_neighbours(local, config.octree)
    return _Indexed(octree=octree, config=config, spacing=spacing), face


def _start_labelled(
    source: las.PointCloudReader,
    out_dir: Path | None,
    octree: Octree,
    enrichment: Enrichment,
    ctx: BuildContext,
    open_input: ExitStack,
) -> ExitStack:
    """The labels are final: hand the per-point labels to the LAZ decoder child, which encodes
    ``labelled.laz`` on the other core while this process builds the graph and saves (nothing without
    ``out_dir``).

    Returns the stack that waits for the child on close; it is entered into ``open_input``, which ends the
    child on an error.
    """
    background = open_input.enter_context(ExitStack())
    with ctx.stage("labels"):
        if out_dir is not None:
            out_dir.mkdir(parents=True, exist_ok=True)
            classification, storey = per_point_labels(octree.point_leaf, enrichment)
            background.enter_context(
                source.writing_labelled(out_dir / "labelled.laz", classification, storey)
            )
    return background


def _navigation_graph(
    octree: Octree, enrichment: Enrichment, config: PipelineConfig, ctx: BuildContext
) -> NavGraph:
    """Step 9: the navigation graph on the walkable leaves of ``enrichment`` (profiles filter it at query
    time)."""
    from app.graph import build_graph

    with ctx.stage("graph"):
        return build_graph(
            octree,
            enrichment.leaf_class,
            enrichment.storeys.storeys,
            enrichment.stairs.flights,
            enrichment.stairs.landings,
            cfg=config.graph,
            transient=enrichment.transient,
        )


@dataclass(frozen=True)
class _Run:
    """What one run read and built, as the summary reports it."""

    input_path: Path
    cloud: las.PointCloud
    trajectory_path: Path | None
    frame: LocalFrame
    octree: Octree
    enrichment: Enrichment
    graph: NavGraph


def _write(
    run: _Run,
    target: _Target,
    config: PipelineConfig,
    ctx: BuildContext,
    background: ExitStack,
    *,
    surface_density_per_m2: float,
) -> ProcessResult:
    """Step 10: the outputs of ``run``, in input coordinates, saved to ``target`` (``background`` is the
    stack of :func:`_start_labelled`)."""
    with ctx.stage("write"):
        built = _built(run, config, ctx, surface_density_per_m2=surface_density_per_m2)
        return _save(built, target, run.cloud, background)


def _built(
    run: _Run, config: PipelineConfig, ctx: BuildContext, *, surface_density_per_m2: float
) -> ProcessResult:
    """The result of ``run``, not saved yet: its :func:`app.outputs.summary.build_summary` (with the stage
    timings so far from ``ctx``) and what it built."""
    from app.outputs import summary as summary_output

    summary = summary_output.build_summary(
        input_path=run.input_path,
        cloud=run.cloud,
        trajectory_path=run.trajectory_path,
        frame=run.frame,
        octree=run.octree,
        enrichment=run.enrichment,
        config=config,
        timings_s=ctx.timings_s,
        graph_nodes=len(run.graph.node_xyz),
        surface_density_per_m2=surface_density_per_m2,
    )
    return ProcessResult(
        summary=summary,
        building_id=None,
        octree=run.octree,
        enrichment=run.enrichment,
        graph=run.graph,
        frame=run.frame,
    )


@dataclass(frozen=True)
class _Target:
    """Where one run's results go: files in ``out_dir``, rows in the database at ``database_url``."""

    out_dir: Path | None
    database_url: str | None
    name: str
    organisation: str


def _save(
    result: ProcessResult, target: _Target, cloud: las.PointCloud, background: ExitStack
) -> ProcessResult:
    """``result`` saved: the database rows on the server while this process writes ``graph.npz`` and waits
    for ``labelled.laz`` (``background``); the summary and the result carry the building id."""
    from app.graph import save_npz

    with ThreadPoolExecutor(max_workers=1) as pool:
        saved = (
            pool.submit(
                save_to_database,
                target.database_url,
                target.name,
                target.organisation,
                cloud,
                result.frame,
                result.octree,
                result.enrichment,
                result.graph,
                result.summary,
            )
            if target.database_url is not None
            else None
        )
        if target.out_dir is not None:
            save_npz(result.graph, target.out_dir / GRAPH_FILE)
        background.close()
        building_id = saved.result() if saved is not None else None
    if building_id is not None:
        result.summary["building_id"] = building_id
    return dataclasses.replace(result, building_id=building_id)


def _finish_summary(
    summary: dict[str, Any],
    ctx: BuildContext,
    cloud: las.PointCloud,
    decoder_pid: int | None,
    out_dir: Path | None,
) -> None:
    """Add the stage timings and memory to ``summary`` and write ``summary.json`` into ``out_dir``."""
    summary["timings_s"] = {k: round(v, 4) for k, v in ctx.timings_s.items()}
    summary["memory"] = ctx.memory_summary(
        int(cloud.header.point_count), other_peak_b=peak_rss_bytes(decoder_pid) if decoder_pid else None
    )
    if out_dir is not None:
        (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
