"""``octonav demo``: the main job on a bundled synthetic building, end to end."""

from __future__ import annotations

from pathlib import Path

from rich.console import Console

from app import pipeline
from app import synth as synthetic
from app.db.settings import database_url

#: the demo building: two storeys joined by a flight with a landing, furnished, slightly rotated
DEMO_SPEC = "demo"


def run(work_dir: Path, console: Console) -> None:
    """Generate, process into files and the database, and print where everything is."""
    work_dir.mkdir(parents=True, exist_ok=True)
    scan_path = work_dir / "building.laz"
    spec = synthetic.SUITE[DEMO_SPEC] if DEMO_SPEC in synthetic.SUITE else next(iter(synthetic.SUITE.values()))
    console.print(f"[bold]1/3[/] generating synthetic building {DEMO_SPEC!r} -> {scan_path}")
    synthetic.write_scan(synthetic.generate(spec), scan_path)
    url = database_url()
    console.print(f"[bold]2/3[/] processing into {work_dir / 'out'} and {url.split('@')[-1]}")
    result = pipeline.process(scan_path, work_dir / "out", database_url=url, name="demo building")
    console.print("[bold]3/3[/] result")
    from app.cli import print_summary

    print_summary(result.summary, console)
    console.print(f"building id in the database: {result.building_id}")
    console.print(f"labelled points: {work_dir / 'out' / 'labelled.laz'}")
    console.print(f"summary:         {work_dir / 'out' / 'summary.json'}")
    console.print(f"evaluate:        octonav evaluate {work_dir / 'out'} --truth {scan_path.with_suffix('.truth.npz')}")
