"""Schemathesis (its CLI) against the live server's /openapi.json with a valid key: no 5xx, and every response
matches the documented status codes, content types and schemas. Examples are bounded (a few per operation).
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from api_support import new_organisation, save_tiny_building, serving

from app.db.key_repository import create_api_key
from app.octree.types import Octree

pytestmark = [pytest.mark.db, pytest.mark.slow]

EXAMPLES_PER_OPERATION = 12
#: the REST core (buildings, leaves, graph, routes, jobs, health); other routers are checked for 5xx only
CORE_PATHS = (
    r"^/(healthz|readyz|v1/jobs/.*|v1/buildings(/\{building_id\}(/(leaves|graph|route|labelled\.laz))?)?)$"
)
CHECKS = (
    "not_a_server_error",
    "status_code_conformance",
    "content_type_conformance",
    "response_schema_conformance",
)


@pytest.fixture(scope="module")
def base_url(database_url: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    with serving(database_url, tmp_path_factory, max_upload_bytes=1_000_000) as started:
        yield started.base_url


@pytest.fixture
def api_key(database_url: str, base_url: str, tiny_octree: Octree) -> str:
    organisation = new_organisation("schema")
    # a building of the key's organisation; generated ids have the documented form and reach no row (404)
    save_tiny_building(database_url, organisation, tiny_octree, "0" * 64)
    return create_api_key(database_url, organisation)


def schemathesis_run(base_url: str, api_key: str, *options: str, phases: str = "examples,fuzzing") -> None:
    completed = subprocess.run(
        [
            str(Path(sys.executable).with_name("schemathesis")),
            "run",
            f"{base_url}/openapi.json",
            "--header",
            f"X-API-Key: {api_key}",
            "--max-examples",
            str(EXAMPLES_PER_OPERATION),
            "--phases",
            phases,
            "--seed",
            "1",
            "--workers",
            "2",
            "--request-timeout",
            "30",
            "--continue-on-failure",
            *options,
        ],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    report = completed.stdout
    assert completed.returncode == 0, report[report.find("FAILURES") :][:6000] + completed.stderr[-2000:]


def test_no_operation_answers_a_server_error(base_url: str, api_key: str) -> None:
    schemathesis_run(base_url, api_key, "--checks", "not_a_server_error")


def test_boundary_and_hostile_values_never_answer_a_server_error(base_url: str, api_key: str) -> None:
    """The coverage phase sends each parameter's boundaries and values just outside them (too long, too
    large, wrong type), the fuzzing phase strings with NUL and any Unicode, for valid and invalid requests."""
    schemathesis_run(
        base_url,
        api_key,
        "--checks",
        "not_a_server_error",
        "--mode",
        "all",
        "--generation-allow-x00",
        "true",
        phases="coverage,fuzzing",
    )


def test_core_responses_match_the_documented_status_type_and_schema(base_url: str, api_key: str) -> None:
    schemathesis_run(base_url, api_key, "--checks", ",".join(CHECKS), "--include-path-regex", CORE_PATHS)


def test_the_schema_documents_every_endpoint(base_url: str) -> None:
    schema = httpx.get(f"{base_url}/openapi.json").json()
    assert {
        "/v1/buildings",
        "/v1/buildings/{building_id}",
        "/v1/buildings/{building_id}/leaves",
        "/v1/buildings/{building_id}/route",
        "/v1/buildings/{building_id}/graph",
        "/v1/buildings/{building_id}/labelled.laz",
        "/v1/jobs/{job_id}",
        "/v1/jobs/{job_id}/retry",
        "/healthz",
        "/readyz",
    } <= set(schema["paths"])
    upload = schema["paths"]["/v1/buildings"]["post"]
    assert {"413", "415", "422", "401"} <= set(upload["responses"])
    assert upload["requestBody"]["content"]["multipart/form-data"]["schema"]["required"] == ["file"]


def test_the_upload_schema_states_the_configs_leaf_size_limits(base_url: str) -> None:
    from app.config import LEAF_SIZE_LIMITS_M

    schema = httpx.get(f"{base_url}/openapi.json").json()
    form = schema["paths"]["/v1/buildings"]["post"]["requestBody"]["content"]["multipart/form-data"]["schema"]
    leaf = form["properties"]["leaf_size_m"]
    assert (leaf["minimum"], leaf["maximum"]) == LEAF_SIZE_LIMITS_M and "exclusiveMinimum" not in leaf
