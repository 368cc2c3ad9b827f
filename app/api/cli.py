"""``octonav serve`` and ``octonav keys create|list|revoke``: thin commands over the API and the keys."""

from __future__ import annotations

import os
import sys
from typing import Annotated

import typer

from app.cli_support import DbOption, fail, resolve_db
from app.errors import OctonavError

keys_app = typer.Typer(
    no_args_is_help=True, help="API keys: one organisation per key; only hashes are stored."
)


def serve(
    host: Annotated[str, typer.Option(help="interface to listen on")] = "127.0.0.1",
    port: Annotated[int, typer.Option(min=1, max=65535)] = 8000,
    db: DbOption = None,
    workers: Annotated[int, typer.Option(min=1, help="server processes")] = 1,
    max_upload_bytes: Annotated[
        int | None,
        typer.Option(min=1, help="largest upload body (default $OCTONAV_MAX_UPLOAD_BYTES or 2 GiB)"),
    ] = None,
) -> None:
    """Migrate the database to head, then serve the REST API (OpenAPI at /docs and /openapi.json)."""
    import uvicorn

    from app.db.migrate import upgrade_head

    try:
        url = resolve_db(db)
        revision = upgrade_head(url)
    except OctonavError as error:
        fail(error)
    print(f"database at revision {revision}; serving on http://{host}:{port}", file=sys.stderr)
    # the factory runs in every worker process: settings travel in the environment
    os.environ["DATABASE_URL"] = url
    if max_upload_bytes is not None:
        os.environ["OCTONAV_MAX_UPLOAD_BYTES"] = str(max_upload_bytes)
    from app.api.slow_clients import uvicorn_options

    uvicorn.run(
        "app.api.main:create_app", factory=True, host=host, port=port, workers=workers, **uvicorn_options()
    )


@keys_app.command("create")
def create_key(
    org: Annotated[str, typer.Option("--org", help="organisation the key belongs to")],
    label: Annotated[str | None, typer.Option(help="note shown in key listings")] = None,
    db: DbOption = None,
) -> None:
    """Create an API key and print it once (only its SHA-256 is stored)."""
    from app.db.key_repository import create_api_key

    try:
        print(create_api_key(resolve_db(db), org, label))
    except (OctonavError, ValueError) as error:
        fail(error if isinstance(error, OctonavError) else OctonavError(str(error)))


@keys_app.command("list")
def list_keys(
    org: Annotated[str | None, typer.Option("--org", help="only this organisation's keys")] = None,
    db: DbOption = None,
) -> None:
    """List keys by prefix, organisation, label, creation and revocation time."""
    from app.db.key_repository import list_api_keys

    try:
        rows = list_api_keys(resolve_db(db), org)
    except OctonavError as error:
        fail(error)
    for row in rows:
        revoked = f" revoked {row['revoked_at']:%Y-%m-%d %H:%M}" if row["revoked_at"] else ""
        print(
            f"{row['prefix']}…  {row['organisation']}  {row['label'] or '-'}  "
            f"created {row['created_at']:%Y-%m-%d %H:%M}{revoked}"
        )


@keys_app.command("revoke")
def revoke_key(
    prefix: Annotated[str, typer.Argument(help="the key's prefix as shown by 'octonav keys list'")],
    db: DbOption = None,
) -> None:
    """Revoke a key: requests with it get 401 from then on."""
    from app.db.key_repository import revoke_api_key

    try:
        revoke_api_key(resolve_db(db), prefix)
    except OctonavError as error:
        fail(error)
    print(f"revoked {prefix}")


def register(app: typer.Typer) -> None:
    """Add ``serve`` and the ``keys`` group to the octonav command line."""
    app.command("serve")(serve)
    app.add_typer(keys_app, name="keys")
