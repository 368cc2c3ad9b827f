"""``POST /v1/buildings``: upload a LAS/LAZ point cloud (and a trajectory) and queue its processing.

The body is ``multipart/form-data``. Starlette spools each file part to a temporary file (at most 1 MB in
memory), :class:`app.api.limits.BodyLimit` refuses the request once more bytes arrive than allowed
(Content-Length checked first, then the bytes counted while they stream), and the file is streamed
from the spool into a file private to the request (:func:`app.storage.receive_stream`), checked, and
published to content-addressed storage only with the job that refers to it. The form is parsed by
hand, after the API key is checked, so an unauthenticated upload is refused before its body is read.

The content decides, never the name or content type: no ``LASF`` signature -> 415; a header or decode
failure (the same validation as ``octonav process``, LAZ decoded in the sandbox) -> 422 with the reason;
more points than allowed -> 413. ``UploadFile.filename`` is kept verbatim as job metadata only.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import FormData, UploadFile

from app import jobs, storage
from app.api.deps import DbUrl, Organisation, Settings
from app.api.errors import error_responses
from app.api.schemas import JobAccepted
from app.api.settings import ApiSettings
from app.api.validation import clean_text, finite_number, json_field, metadata_text
from app.config import LEAF_SIZE_LIMITS_M, IngestConfig, PipelineConfig
from app.errors import InvalidConfig, InvalidPointCloud, PayloadTooLarge
from app.io.header import validate_header
from app.io.las import read_xyz_checked
from app.io.trajectory import read_trajectory

UPLOAD_PATH = "/v1/buildings"
CHUNK_BYTES = 1 << 20
MAX_NAME_CHARS = 200
#: ingest limits (decoder memory and time) protect the server: a request may not change them
SERVER_ONLY_GROUPS = ("ingest",)
_TEXT_FIELDS = ("name", "leaf_size_m", "config")

UPLOAD_FORM = {
    "type": "object",
    "required": ["file"],
    "properties": {
        "file": {"type": "string", "format": "binary", "description": "the LAS or LAZ point cloud"},
        "trajectory": {"type": "string", "format": "binary", "description": "optional scanner trajectory"},
        "name": {"type": "string", "maxLength": MAX_NAME_CHARS, "description": "building name"},
        "leaf_size_m": {
            "type": "number",
            "minimum": LEAF_SIZE_LIMITS_M[0],
            "maximum": LEAF_SIZE_LIMITS_M[1],
            "description": "finest octree leaf size [m]; a sparse scan gets coarser leaves (octree.adaptive)",
        },
        "config": {
            "type": "string",
            "description": 'JSON object of pipeline parameters by stage, e.g. {"storeys": {...}} '
            "(the ingest group is fixed by the server)",
        },
    },
}


def _chunks(upload: UploadFile) -> Iterator[bytes]:
    upload.file.seek(0)
    while block := upload.file.read(CHUNK_BYTES):
        yield block


def pipeline_params(leaf_size_m: str | None, config_json: str | None) -> dict[str, Any]:
    """The partial pipeline config of the form fields, checked against the config's limits.

    Raises
    ------
    InvalidConfig
        Not a JSON object of parameter groups, an unknown or server-only group or parameter, or a value
        outside its limits.
    """
    params = json_field(config_json, field="config") if config_json else {}
    if not isinstance(params, dict) or not all(isinstance(group, dict) for group in params.values()):
        raise InvalidConfig('config must be a JSON object of parameter groups, e.g. {"octree": {...}}')
    if blocked := sorted(set(params) & set(SERVER_ONLY_GROUPS)):
        raise InvalidConfig(f"config group(s) {blocked} are set by the server, not per upload")
    if leaf_size_m is not None:
        params.setdefault("octree", {})["leaf_size_m"] = finite_number(leaf_size_m, field="leaf_size_m")
    try:
        PipelineConfig.from_dict(params)
    except (TypeError, ValueError) as exc:  # InvalidConfig is a ValueError; wrong types raise TypeError
        raise exc if isinstance(exc, InvalidConfig) else InvalidConfig(f"config: {exc}") from exc
    return params


def _as_upload_message(error: InvalidPointCloud, stored: storage.StoredFile, what: str) -> InvalidPointCloud:
    """The same error without the server's storage path in its message."""
    return type(error)(storage.redact_paths(str(error), {str(stored.path): what}))


def check_point_cloud(stored: storage.StoredFile, *, max_points: int, ingest: IngestConfig) -> None:
    """Validate an uploaded cloud as ``octonav process`` would: header, point cap, sandboxed decode.

    Raises
    ------
    PayloadTooLarge
        The header claims more than ``max_points`` points.
    InvalidPointCloud
        A header or decode failure (the message names the rule).
    """
    try:
        header = validate_header(stored.path, dataclasses.replace(ingest, max_points=2**64))
        if header.point_count > max_points:
            raise PayloadTooLarge(f"the upload holds {header.point_count} points; the limit is {max_points}")
        read_xyz_checked(
            stored.path,
            dataclasses.replace(ingest, max_points=max_points),
            min_z_extent_m=ingest.min_z_extent_m,
        )
    except InvalidPointCloud as error:
        raise _as_upload_message(error, stored, "uploaded file") from None


def _form_text(form: FormData, name: str) -> str | None:
    value = form.get(name)
    if value is not None and not isinstance(value, str):
        raise InvalidConfig(f"form field {name!r} must be text, not a file")
    return value


def _form_file(form: FormData, name: str, *, required: bool) -> UploadFile | None:
    value = form.get(name)
    if value is None and not required:
        return None
    if not isinstance(value, UploadFile):
        raise InvalidConfig(f"form field {name!r} must be a file (multipart/form-data with a filename)")
    return value


def accept_upload(url: str, organisation: str, form: FormData, settings: ApiSettings) -> str:
    """Store, validate and queue one upload; returns the job's public id. Runs in a worker thread
    (blocking I/O)."""
    cloud = _form_file(form, "file", required=True)
    trajectory = _form_file(form, "trajectory", required=False)
    name, leaf_size_m, config_json = (_form_text(form, field) for field in _TEXT_FIELDS)
    # every field is checked before a byte is stored, so a refused request leaves nothing on disk
    if name is not None:
        name = clean_text(name, field="name", max_chars=MAX_NAME_CHARS)
    params = pipeline_params(leaf_size_m, config_json)
    filename = metadata_text(cloud.filename if cloud is not None else None)
    assert cloud is not None
    ingest = PipelineConfig().ingest
    # received files stay private to this request until the job that refers to them is recorded: a
    # failed check deletes only its own copy, never the shared file of another job with the same content
    stored = storage.receive_stream(_chunks(cloud), max_bytes=settings.max_upload_bytes)
    stored_trajectory = None
    try:
        check_point_cloud(stored, max_points=settings.max_points, ingest=ingest)
        if trajectory is not None:
            stored_trajectory = storage.receive_stream(
                _chunks(trajectory), max_bytes=settings.max_upload_bytes
            )
            try:
                read_trajectory(stored_trajectory.path, ingest)
            except InvalidPointCloud as error:
                raise _as_upload_message(error, stored_trajectory, "uploaded trajectory") from None
        job = jobs.submit_processing(
            url,
            organisation=organisation,
            name=name or filename or f"building {stored.sha256[:12]}",
            stored=stored,
            filename=filename,
            trajectory=stored_trajectory,
            params=params,
        )
    finally:
        storage.discard_received(stored)
        storage.discard_received(stored_trajectory)
    return job.public_id


async def upload_building(
    request: Request, url: DbUrl, organisation: Organisation, settings: Settings
) -> JSONResponse:
    """Upload a LAS/LAZ point cloud (field ``file``), optionally a trajectory and pipeline parameters, and
    queue its processing; poll the returned job. Fields: ``file`` (required), ``trajectory``, ``name``,
    ``leaf_size_m``, ``config`` (JSON object of pipeline parameters by stage)."""
    async with request.form(max_files=2, max_fields=len(_TEXT_FIELDS) + 2) as form:
        job_id = await run_in_threadpool(accept_upload, url, organisation, form, settings)
    status_url = f"/v1/jobs/{job_id}"
    accepted = JobAccepted(job_id=job_id, status_url=status_url)
    return JSONResponse(accepted.model_dump(), status_code=202, headers={"Location": status_url})


router = APIRouter(tags=["buildings"])
router.add_api_route(
    UPLOAD_PATH,
    upload_building,
    methods=["POST"],
    status_code=202,
    response_model=JobAccepted,
    responses=error_responses(400, 401, 413, 415, 422),
    summary="Upload a LAS/LAZ point cloud and queue its processing",
    openapi_extra={
        "requestBody": {"required": True, "content": {"multipart/form-data": {"schema": UPLOAD_FORM}}}
    },
)
