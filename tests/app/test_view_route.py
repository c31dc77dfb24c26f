"""Tests of GET /v1/jobs/{job_id}/view: the 3-D page of a succeeded job (HTML), 409 before."""

from __future__ import annotations

import copy
import json
import re
from typing import Any

from app.schemas.planning import EXAMPLE_TASK
from tests.app.conftest import Paused


def _data(page: str) -> dict[str, Any]:
    m = re.search(r'<script type="application/json" id="cycle-data">(.*?)</script>', page, re.S)
    assert m is not None
    out: dict[str, Any] = json.loads(m.group(1))
    return out


def test_view_of_a_succeeded_job(api: Paused) -> None:
    """200 text/html: one page whose animation lasts the job's cycle time, with every leg."""
    r = api.client.get(f"/v1/jobs/{api.finished_id}/view")
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "text/html; charset=utf-8"
    data = _data(r.text)
    assert abs(data["duration_s"] - api.result["cycle_time_s"]) < 1e-6
    assert len(data["legs"]) == len(api.result["legs"])
    assert data["geometry"] == "collision shapes"  # the built-in arm: collision primitives
    assert not re.search(r"<script[^>]*\bsrc=", r.text)


def test_view_of_a_queued_job_is_409(api: Paused) -> None:
    """A job without a result answers 409, like its result."""
    jid = api.client.post("/v1/jobs", json=copy.deepcopy(EXAMPLE_TASK)).json()["id"]
    r = api.client.get(f"/v1/jobs/{jid}/view")
    assert r.status_code == 409
    detail = r.json()["detail"]
    assert detail["type"] == "Conflict" and detail["field"] == "job_id" and detail["value"] == jid
    assert detail["message"] == f"job {jid} is queued: it has no result"


def test_view_of_an_unknown_job_is_404(api: Paused) -> None:
    jid = "0" * 32
    r = api.client.get(f"/v1/jobs/{jid}/view")
    assert r.status_code == 404
    assert r.json() == {
        "detail": {
            "type": "NotFound",
            "message": f"no job with id {jid!r}",
            "field": "job_id",
            "value": jid,
        }
    }


def test_view_is_in_the_schema(api: Paused) -> None:
    """The route is documented as text/html with the not-ready answer."""
    op = api.client.get("/openapi.json").json()["paths"]["/v1/jobs/{job_id}/view"]["get"]
    assert "text/html" in op["responses"]["200"]["content"]
    assert "409" in op["responses"]
