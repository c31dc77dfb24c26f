"""``/v1/jobs/{job_id}/program``: a succeeded job's whole cycle as a program a controller runs.

URScript (``servoj`` every controller period after a ``movej`` to the start) or CSV joint
set-points at any period, from :func:`planner.cycle_setpoints`; built in a helper process.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, HTTPException, Query, Response

from app.api.deps import HelpersDep, SettingsDep, StoreDep
from app.api.routes.jobs import _NOT_READY, _succeeded
from app.services.offload import program_document

__all__ = ["router"]

router = APIRouter(prefix="/jobs", tags=["jobs"])

_MEDIA_TYPES = {"urscript": "text/plain", "csv": "text/csv"}
_SUFFIXES = {"urscript": "script", "csv": "csv"}

_PROGRAM_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {
        "description": "The program: URScript as `text/plain` (`format=urscript`), set-points "
        "as `text/csv` (`format=csv`; columns t_s, q_<joint> rad or m, qd_<joint> rad/s or "
        "m/s, tool_x_m, tool_y_m, tool_z_m, approach_x, approach_y, approach_z, segment).",
        "content": {
            "text/plain": {"schema": {"type": "string"}},
            "text/csv": {"schema": {"type": "string"}},
        },
    },
    **_NOT_READY,
}


@router.get(
    "/{job_id}/program",
    operation_id="get_program",
    response_class=Response,
    responses=_PROGRAM_RESPONSES,
)
def get_program(
    job_id: str,
    settings: SettingsDep,
    store: StoreDep,
    helpers: HelpersDep,
    format: Annotated[
        Literal["urscript", "csv"],
        Query(description="urscript (a UR arm's 6 joints) or csv (any controller)."),
    ] = "urscript",
    period_s: Annotated[
        float,
        Query(
            ge=1e-4,
            le=1.0,
            description="Set-point period, s: the controller period for URScript (0.002 "
            "e-Series, 0.008 CB3), any step for CSV.",
        ),
    ] = 0.002,
) -> Response:
    """The whole cycle replayed every period_s (legs as verified, dwell included)."""
    _, result = _succeeded(store, job_id)
    task = store.get_task_text(job_id)
    assert task is not None
    out = helpers.call(
        program_document, task, result, format, period_s, settings.max_trajectory_samples
    )
    if "error" in out:
        raise HTTPException(422, detail=out["error"])
    return Response(
        content=out["ok"],
        media_type=_MEDIA_TYPES[format],
        headers={"Content-Disposition": f'attachment; filename="{job_id}.{_SUFFIXES[format]}"'},
    )
