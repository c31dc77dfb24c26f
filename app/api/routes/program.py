"""``/v1/jobs/{job_id}/program``: a succeeded job's whole cycle as a program a controller runs.

URScript (``servoj`` every controller period after a ``movej`` to the start) or CSV joint
set-points at any period, from :func:`planner.cycle_setpoints`; built in a helper process.
"""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query, Response

from app.api.deps import HelpersDep, SettingsDep, StoreDep
from app.api.errors import HELPER_RESPONSES, helper_error
from app.api.routes.common import NON_JSON, NOT_READY, succeeded
from app.core.config import Settings
from app.jobs.store import JobStore
from app.services.offload import HelperPool, program_document

__all__ = ["router"]

router = APIRouter(prefix="/jobs", tags=["jobs"])

_MEDIA_TYPES = {"urscript": "text/plain", "csv": "text/csv"}
_SUFFIXES = {"urscript": "script", "csv": "csv"}

_CSV_COLUMNS = (
    "columns t_s, q_<joint> rad or m, qd_<joint> rad/s or m/s, tool_x_m, tool_y_m, tool_z_m, "
    "approach_x, approach_y, approach_z, segment"
)

PeriodS = Annotated[
    float,
    Query(
        ge=1e-4,
        le=1.0,
        description="Set-point period, s: the controller period for URScript (0.002 e-Series, "
        "0.008 CB3), any step for CSV.",
    ),
]


@router.get(
    "/{job_id}/program",
    response_class=NON_JSON,
    responses={
        200: {
            "description": "The cycle as a URScript program (a UR arm's 6 joints): a `movej` "
            "to the start, then one `servoj` per period, dwell included.",
            "content": {"text/plain": {"schema": {"type": "string"}}},
        },
        **NOT_READY,
        **HELPER_RESPONSES,
    },
)
def get_program(
    job_id: str,
    settings: SettingsDep,
    store: StoreDep,
    helpers: HelpersDep,
    period_s: PeriodS = 0.002,
    format: Annotated[Literal["urscript", "csv"], Query(include_in_schema=False)] = "urscript",
) -> Response:
    """The whole cycle replayed every period_s (legs as verified, dwell included), as URScript.

    The same set-points as CSV: `GET /v1/jobs/{job_id}/program.csv`. (`?format=csv` here gives
    the CSV too; a generated client uses the CSV route, which answers one media type.)
    """
    return _program(job_id, format, period_s, settings, store, helpers)


@router.get(
    "/{job_id}/program.csv",
    response_class=NON_JSON,
    responses={
        200: {
            "description": f"The cycle's joint set-points at any period, as CSV ({_CSV_COLUMNS}).",
            "content": {"text/csv": {"schema": {"type": "string"}}},
        },
        **NOT_READY,
        **HELPER_RESPONSES,
    },
)
def get_program_csv(
    job_id: str,
    settings: SettingsDep,
    store: StoreDep,
    helpers: HelpersDep,
    period_s: PeriodS = 0.002,
) -> Response:
    """The whole cycle's joint set-points every period_s, with the tool pose, as CSV."""
    return _program(job_id, "csv", period_s, settings, store, helpers)


def _program(
    job_id: str,
    format: Literal["urscript", "csv"],
    period_s: float,
    settings: Settings,
    store: JobStore,
    helpers: HelperPool,
) -> Response:
    _, result = succeeded(store, job_id)
    task = store.get_task_text(job_id)
    assert task is not None
    out = helpers.call(
        program_document, task, result, format, period_s, settings.max_trajectory_samples
    )
    if "error" in out:
        raise helper_error(out)
    return Response(
        content=out["ok"],
        media_type=_MEDIA_TYPES[format],
        headers={"Content-Disposition": f'attachment; filename="{job_id}.{_SUFFIXES[format]}"'},
    )
