"""Processing jobs: state, stage and progress; retry of a failed job."""

from __future__ import annotations

from fastapi import APIRouter

from app import jobs
from app.api.deps import DbUrl, JobPublicId, Organisation
from app.api.errors import error_responses
from app.api.schemas import Job

router = APIRouter(prefix="/v1/jobs", tags=["jobs"], responses=error_responses(401, 404, 422))


@router.get("/{job_id}", response_model=Job, summary="State, current stage, progress and error of a job")
def get_job(job_id: JobPublicId, url: DbUrl, organisation: Organisation) -> Job:
    return Job.model_validate(jobs.get_job(url, job_id, organisation))


@router.post(
    "/{job_id}/retry",
    response_model=Job,
    status_code=202,
    responses=error_responses(409),
    summary="Queue a failed job again",
)
def retry_job(job_id: JobPublicId, url: DbUrl, organisation: Organisation) -> Job:
    return Job.model_validate(jobs.retry_job(url, job_id, organisation))
