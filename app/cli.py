"""Thin command line (laspy/rasterio style): parse, call the library, turn OctonavError into one line.

Exit status 2 for bad input, 3 when no route exists.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console

from app.cli_support import EXIT_NO_ROUTE, require_extra, resolve_db, user_errors
from app.config import PipelineConfig
from app.progress import stage_progress

if TYPE_CHECKING:
    from app.synth.spec import BuildingSpec

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="octonav: indoor point cloud -> enriched octree -> multi-storey navigation.",
)
db_app = typer.Typer(no_args_is_help=True, help="The embedded PostgreSQL+PostGIS cluster (./.pgdata).")
app.add_typer(db_app, name="db")

# soft wrap: long lines (paths, GeoJSON, links) stay whole when piped instead of breaking at 80 columns
out = Console(soft_wrap=True)
err = Console(stderr=True)

def load_config(leaf_size: float | None, config_file: Path | None) -> PipelineConfig:
    config = PipelineConfig()
    if config_file is not None:
        try:
            config = PipelineConfig.from_dict(json.loads(config_file.read_text()))
        except (OSError, json.JSONDecodeError) as error:
            from app.errors import InvalidConfig

            raise InvalidConfig(f"cannot read config {config_file}: {error}") from error
    return config.with_leaf_size(leaf_size) if leaf_size is not None else config


LeafSize = Annotated[float | None, typer.Option("--leaf-size", help="octree leaf edge in m (default 0.05)")]
ConfigFile = Annotated[Path | None, typer.Option("--config", help="JSON file with PipelineConfig overrides")]
DbUrl = Annotated[str, typer.Option("--db", help="database URL, or 'auto' for DATABASE_URL/embedded")]
OptionalDbUrl = Annotated[
    str | None, typer.Option("--db", help="also store in this database ('auto': the configured one)")
]


@app.command()
def process(
    input_path: Annotated[Path, typer.Argument(help="LAS/LAZ point cloud")],
    out_dir: Annotated[Path, typer.Option("--out", help="output directory")],
    trajectory: Annotated[
        Path | None, typer.Option(help="trajectory .traj.las (default: beside input)")
    ] = None,
    leaf_size: LeafSize = None,
    config_file: ConfigFile = None,
    db: OptionalDbUrl = None,
) -> None:
    """Label every point and write labelled.laz + summary.json (and the database rows with --db)."""
    from app import pipeline

    with user_errors():
        config = load_config(leaf_size, config_file)
        with stage_progress(pipeline.STAGES, err) as ctx:
            result = pipeline.process(
                input_path,
                out_dir,
                trajectory_path=trajectory,
                config=config,
                database_url=resolve_db(db) if db else None,
                ctx=ctx,
            )
    for warning in result.summary["warnings"]:
        err.print(f"warning: {warning}", highlight=False, soft_wrap=True)
    print_summary(result.summary)
    out.print(f"outputs: {out_dir / 'labelled.laz'}  {out_dir / 'summary.json'}")


@app.command()
def route(
    out_dir: Annotated[Path, typer.Argument(help="directory written by 'octonav process'")],
    from_xyz: Annotated[str, typer.Option("--from", help="start X,Y,Z in input coordinates")],
    to_xyz: Annotated[list[str], typer.Option("--to", help="target X,Y,Z (repeat: route to the nearest)")],
    profile: Annotated[str, typer.Option(help="person | firefighter | wheelchair | custom.json")] = "person",
    avoid: Annotated[list[str] | None, typer.Option(help="closed box x0,y0,z0,x1,y1,z1 (repeatable)")] = None,
) -> None:
    """Shortest path for an actor; prints one GeoJSON Feature (exit 3 when there is no route)."""
    from app.outputs.route_geojson import route_from_dir

    with user_errors():
        start = parse_floats(from_xyz, 3, "--from")
        targets = [parse_floats(t, 3, "--to") for t in to_xyz]
        boxes = [parse_floats(b, 6, "--avoid") for b in avoid or []]
        feature = route_from_dir(out_dir, start, targets if len(targets) > 1 else targets[0], profile, boxes)
    print(json.dumps(feature))
    if not feature["properties"].get("reachable", False):
        raise typer.Exit(EXIT_NO_ROUTE)


@app.command()
def ingest(
    input_path: Annotated[Path, typer.Argument(help="LAS/LAZ point cloud")],
    name: Annotated[str | None, typer.Option(help="building name (default: file stem)")] = None,
    org: Annotated[str, typer.Option(help="organisation owning the building")] = "default",
    trajectory: Annotated[Path | None, typer.Option(help="trajectory .traj.las")] = None,
    leaf_size: LeafSize = None,
    db: DbUrl = "auto",
) -> None:
    """Process a point cloud into the database and print the building id."""
    from app import pipeline

    with user_errors():
        config = load_config(leaf_size, None)
        url = resolve_db(db)
        with stage_progress(pipeline.STAGES, err) as ctx:
            result = pipeline.process(
                input_path,
                None,
                trajectory_path=trajectory,
                config=config,
                database_url=url,
                name=name,
                organisation=org,
                ctx=ctx,
            )
    print(result.building_id)


@app.command()
def info(building_id: Annotated[int, typer.Argument()], db: DbUrl = "auto") -> None:
    """Print a stored building's row and counts as JSON."""
    from app.db import repository

    with user_errors():
        details = repository.building_info(resolve_db(db), building_id)
    out.print_json(json.dumps(details, default=str))


def parse_floats(text: str, count: int, what: str) -> tuple[float, ...]:
    """``"1,2,3"`` -> (1.0, 2.0, 3.0), or InvalidConfig naming the option."""
    from app.errors import InvalidConfig

    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise InvalidConfig(f"{what} needs {count} comma-separated numbers, got {text!r}")
    return values


@app.command()
def synth(
    out_path: Annotated[Path, typer.Argument(help="OUT.laz (also writes OUT.truth.npz, OUT.traj.las)")],
    suite: Annotated[
        str | None, typer.Option(help="start from a named building of the synthetic suite")
    ] = None,
    storeys: Annotated[int | None, typer.Option(help="number of storeys (1-4)")] = None,
    directions: Annotated[str | None, typer.Option(help="ascent per flight, e.g. +x,-y")] = None,
    landing: Annotated[bool | None, typer.Option("--landing/--no-landing", help="U-turn landings")] = None,
    open_risers: Annotated[bool | None, typer.Option("--open-risers/--closed-risers")] = None,
    dropped_ceiling: Annotated[bool | None, typer.Option("--dropped-ceiling/--no-dropped-ceiling")] = None,
    furniture: Annotated[float | None, typer.Option(help="furniture density 0..1")] = None,
    entrance: Annotated[
        float | None, typer.Option(help="width in m of an entrance from outside (storey 0, -x wall)")
    ] = None,
    rotation: Annotated[float | None, typer.Option(help="rotation about z in degrees")] = None,
    offset: Annotated[str | None, typer.Option(help="world offset X,Y,Z in m")] = None,
    noise: Annotated[float | None, typer.Option(help="Gaussian noise sigma in m")] = None,
    density: Annotated[float | None, typer.Option(help="points per m^2 of visible surface")] = None,
    points: Annotated[
        int | None, typer.Option(help="approximate number of points (sets the density)")
    ] = None,
    trajectory: Annotated[bool | None, typer.Option("--trajectory/--no-trajectory")] = None,
    seed: Annotated[int | None, typer.Option(help="random seed")] = None,
    random_plan: Annotated[
        int | None,
        typer.Option("--random", help="scan random building plan SEED with the walking scanner instead"),
    ] = None,
    family: Annotated[
        str | None, typer.Option(help="building family of --random (default: drawn from the seed)")
    ] = None,
) -> None:
    """Generate a synthetic multi-storey building with ground truth (OUT.laz, OUT.truth.npz, OUT.traj.las)."""
    from app import synth as synthetic
    from app.errors import InvalidConfig

    if random_plan is not None:
        given = {"--suite": suite, "--storeys": storeys, "--directions": directions, "--landing": landing,
                 "--open-risers": open_risers, "--dropped-ceiling": dropped_ceiling, "--furniture": furniture,
                 "--entrance": entrance, "--rotation": rotation, "--offset": offset, "--noise": noise,
                 "--trajectory": trajectory, "--seed": seed}
        with user_errors():
            clash = [name for name, value in given.items() if value is not None]
            if clash:
                raise InvalidConfig(
                    f"--random takes only --family, --points, --density; not {', '.join(clash)}"
                )
        _synth_random(out_path, random_plan, family, points, density)
        return
    with user_errors():
        if family is not None:
            raise InvalidConfig("--family needs --random SEED")
        if suite is not None and suite not in synthetic.SUITE:
            raise InvalidConfig(f"unknown suite building {suite!r}; choose from {', '.join(synthetic.SUITE)}")
        spec = synthetic.SUITE[suite] if suite else synthetic.BuildingSpec()
        changes: dict[str, Any] = {
            "storeys": storeys,
            "landing": landing,
            "open_risers": open_risers,
            "dropped_ceiling": dropped_ceiling,
            "furniture_density": furniture,
            "entrance_width_m": entrance,
            "rotation_deg": rotation,
            "noise_m": noise,
            "density_per_m2": density,
            "write_trajectory": trajectory,
            "seed": seed,
            "offset_m": parse_floats(offset, 3, "--offset") if offset else None,
        }
        spec = _with_options(spec, changes, directions=directions, points=points)
        with stage_progress(("generate", "write"), err) as ctx:
            with ctx.stage("generate"):
                scan = synthetic.generate(spec)
            with ctx.stage("write"):
                paths = synthetic.write_scan(scan, out_path)
    for path in paths:
        out.print(str(path))


SIM_SCAN_MODULES = ("trimesh", "embreex", "shapely", "mapbox_earcut")


def _simulate_and_print(build_scene: Callable[[], Any], out_path: Path, points: int | None,
                        density: float | None, seed: int, modules: tuple[str, ...]) -> None:
    """Check the request, build the scene, walk and scan it, write the files and print their paths.

    A missing package of the ``[sim]`` extra is one line and exit 2, like any bad input.
    """
    with user_errors():
        from app.sim.simulate import check_request

        check_request(out_path, points, density, seed)
        require_extra("sim", modules, "simulated scans")
    from app.sim.simulate import simulate_scene

    with user_errors(), stage_progress(("build", "simulate"), err) as ctx:
        with ctx.stage("build"):
            scene = build_scene()
        with ctx.stage("simulate"):
            result = simulate_scene(scene, out_path, points=points, density_per_m2=density, seed=seed)
    for path in result.paths:
        out.print(str(path))


def _with_options(
    spec: BuildingSpec, changes: dict[str, Any], *, directions: str | None, points: int | None
) -> BuildingSpec:
    """``spec`` with the options of ``octonav synth`` (``changes``: spec fields, None where not given);
    without ``--directions`` a new storey count cycles the flights' directions of ``spec``, and ``--points``
    sets the density that many points need."""
    from app import synth as synthetic

    storeys = changes["storeys"]
    if directions is not None:
        flights = tuple(d.strip() for d in directions.split(",") if d.strip())
        changes = {**changes, "stair_directions": flights}
    elif storeys is not None:
        cycle = spec.stair_directions or ("+x",)
        changes = {**changes, "stair_directions": tuple(cycle[i % len(cycle)] for i in range(storeys - 1))}
    spec = spec.replace(**{k: v for k, v in changes.items() if v is not None})
    if points is not None:
        spec = spec.replace(density_per_m2=points / synthetic.visible_area_m2(spec))
    return spec


def _synth_random(out_path: Path, seed: int, family: str | None, points: int | None,
                  density: float | None) -> None:
    """``octonav synth OUT --random SEED``: a random building plan scanned by the walking scanner."""
    from app.errors import InvalidConfig
    from app.sim.scene import FAMILIES

    with user_errors():
        if family is not None and family not in FAMILIES:
            raise InvalidConfig(f"unknown building family {family!r}; choose from {', '.join(FAMILIES)}")

    def build() -> Any:
        from app.sim.plans import random_scene

        return random_scene(seed, family=family)

    _simulate_and_print(build, out_path, points, density, seed, SIM_SCAN_MODULES)


@app.command()
def simulate(
    model_path: Annotated[Path, typer.Argument(help="IFC building model (.ifc)")],
    out_path: Annotated[Path, typer.Argument(help="OUT.laz (also writes OUT.truth.npz, OUT.traj.las)")],
    points: Annotated[int | None, typer.Option(help="exact number of points")] = None,
    density: Annotated[
        float | None, typer.Option(help="mean points per m^2 of the surfaces seen (default 500)")
    ] = None,
    seed: Annotated[int, typer.Option(help="random seed of the walk and the scanner")] = 0,
) -> None:
    """Scan an IFC model with a simulated walking scanner (OUT.laz, OUT.traj.las, OUT.truth.npz)."""
    from app.errors import NotFound

    with user_errors():
        if not model_path.is_file():
            raise NotFound(f"{model_path} does not exist")

    def build() -> Any:
        from app.sim.ifc import scene_from_ifc

        return scene_from_ifc(model_path)

    _simulate_and_print(build, out_path, points, density, seed, ("ifcopenshell", *SIM_SCAN_MODULES))


@app.command()
def evaluate(
    out_dir: Annotated[Path, typer.Argument(help="directory written by 'octonav process'")],
    truth: Annotated[Path, typer.Option(help="OUT.truth.npz written by 'octonav synth'")],
) -> None:
    """Compare labelled.laz with ground truth: per-class P/R/F1, storeys and stair flights found."""
    from app import evaluate as evaluation

    with user_errors():
        report = evaluation.evaluate_dir(out_dir, truth)
    evaluation.print_report(report, out)


@app.command()
def demo(
    work_dir: Annotated[Path, typer.Option("--dir", help="where the demo writes its files")] = Path(
        "demo-out"
    ),
) -> None:
    """Generate a synthetic building, process it into files and the database, print the result."""
    from app import demo as demo_module

    with user_errors():
        demo_module.run(work_dir, out)


@db_app.command("start")
def db_start() -> None:
    """Start (or reuse) the embedded cluster and print its URL."""
    from app.db import embedded

    with user_errors():
        print(embedded.ensure_cluster())


@db_app.command("stop")
def db_stop() -> None:
    """Stop the embedded cluster."""
    from app.db import embedded

    with user_errors():
        embedded.stop_cluster()


@db_app.command("url")
def db_url() -> None:
    """Print the database URL octonav uses (DATABASE_URL or the embedded cluster)."""
    from app.db.settings import database_url

    with user_errors():
        print(database_url())


def print_summary(summary: dict[str, Any], console: Console | None = None) -> None:
    """Storeys, stairs and stage timings as rich tables."""
    from rich.table import Table

    console = console or out
    storeys = Table(title="storeys")
    for column in ("number", "floor_z", "ceiling_z", "landing", "area_m2"):
        storeys.add_column(column)
    for s in summary["storeys"]:
        storeys.add_row(*(str(s[c]) for c in ("number", "floor_z", "ceiling_z", "landing", "area_m2")))
    console.print(storeys)
    stairs = Table(title="stair flights")
    for column in ("id", "direction", "bottom_storey", "top_storey", "riser_m", "tread_m", "width_m"):
        stairs.add_column(column)
    for s in summary["stairs"]:
        stairs.add_row(
            *(
                str(s[c])
                for c in ("id", "direction", "bottom_storey", "top_storey", "riser_m", "tread_m", "width_m")
            )
        )
    console.print(stairs)
    timings = " ".join(f"{k}={v:.2f}s" for k, v in summary["timings_s"].items())
    console.print(f"points: {summary['input']['point_count']}  classes: {summary['class_point_counts']}")
    console.print(f"timings: {timings}")


def _register_service_commands() -> None:
    """Commands of the service and viewer packages (their heavy imports stay inside the commands)."""
    from app.api.cli import register as register_api
    from app.jobs.cli import register as register_jobs
    from app.viewer.cli import register as register_viewer

    for register in (register_jobs, register_api, register_viewer):
        register(app)


_register_service_commands()

if __name__ == "__main__":
    app()
