"""``/v1/jobs/{job_id}/view``: a succeeded job's cycle in 3-D, one self-contained HTML page.

The page (:func:`planner.view_plan`, built in a helper process) shows the robot, the task's cell
objects, the points with their axes and the tool path of every leg, and replays the cycle in
the browser; it loads nothing from anywhere, so it works offline and can be saved as a file.
"""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Response

from app.api.deps import HelpersDep, SettingsDep, StoreDep
from app.api.errors import HELPER_RESPONSES
from app.api.routes.common import NON_JSON, NOT_READY, succeeded
from app.services.offload import render_view

__all__ = ["router"]

router = APIRouter(prefix="/jobs", tags=["jobs"])


@router.get(
    "/{job_id}/view",
    response_class=NON_JSON,
    responses={
        200: {
            "content": {"text/html": {"schema": {"type": "string"}}},
            "description": "The cycle in 3-D: one HTML page that works offline.",
        },
        **NOT_READY,
        **HELPER_RESPONSES,
    },
)
def get_view(job_id: str, store: StoreDep, helpers: HelpersDep, settings: SettingsDep) -> Response:
    """The cycle in 3-D: the robot replaying the verified legs with play/pause, speed and a
    scrubber, the points, their axes and the tool paths coloured by leg time (HTML)."""
    _, result = succeeded(store, job_id)
    task = store.get_task_text(job_id)
    assert task is not None
    out = helpers.call(render_view, result, task, str(settings.db_path))
    if "error" in out:
        raise HTTPException(422, detail=out["error"])
    return Response(content=out["ok"], media_type="text/html; charset=utf-8")
