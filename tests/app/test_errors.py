"""One error body for every 4xx and 5xx: ``{"detail": {"type", "message", ...}}``, documented
as ``ErrorResponse`` in the OpenAPI schema."""

from __future__ import annotations

from typing import Any

from fastapi.testclient import TestClient

from app.api.deps import get_store
from app.api.errors import HTTP_ERROR_TYPES
from app.schemas.errors import ErrorResponse
from tests.app.conftest import Paused

ERROR_REF = "#/components/schemas/ErrorResponse"


def _detail(r: Any, status: int, type_: str) -> dict[str, Any]:
    assert r.status_code == status, r.text
    body = r.json()
    ErrorResponse.model_validate(body)
    assert set(body) == {"detail"} and body["detail"]["type"] == type_, body
    assert isinstance(body["detail"]["message"], str) and body["detail"]["message"]
    return dict(body["detail"])


def test_plain_http_errors_have_the_one_shape(api: Paused) -> None:
    """The framework's own 404 and 405, a bad Content-Length, unparsable and too deeply nested
    JSON: each the one shape, its type by status (unparsable JSON stays a 422)."""
    _detail(api.client.get("/v1/nowhere"), 404, "NotFound")
    _detail(api.client.put("/v1/jobs"), 405, "MethodNotAllowed")
    headers = {"content-type": "application/json", "content-length": "x"}
    bad = _detail(api.client.post("/v1/jobs", content=b"{}", headers=headers), 400, "BadRequest")
    assert bad["field"] == "Content-Length"
    r = api.client.post("/v1/jobs", content=b"{nope", headers={"content-type": "application/json"})
    invalid = _detail(r, 422, "ValidationError")
    assert invalid["issues"][0]["type"] == "json_invalid"
    deep = b"[" * 100_000 + b"]" * 100_000
    r = api.client.post("/v1/jobs", content=deep, headers={"content-type": "application/json"})
    assert r.status_code in (400, 413, 422), r.text
    _detail(r, r.status_code, r.json()["detail"]["type"])


def test_an_unexpected_error_is_a_500_internal_error(api: Paused) -> None:
    """A bug (here: a store that raises) is a 500 InternalError that says nothing more."""

    def broken() -> None:
        raise RuntimeError("boom")

    api.app.dependency_overrides[get_store] = broken
    client = TestClient(api.app, raise_server_exceptions=False)
    detail = _detail(client.get(f"/v1/jobs/{api.finished_id}/result"), 500, "InternalError")
    assert detail == {"type": "InternalError", "message": "internal server error"}


def test_every_documented_error_is_the_error_response(api: Paused) -> None:
    """Every 4xx/5xx a /v1 route documents is an ErrorResponse, whose detail names its type."""
    spec = api.app.openapi()
    for path, ops in spec["paths"].items():
        if not path.startswith("/v1"):
            continue
        for method, op in ops.items():
            for status, response in op["responses"].items():
                if int(status) < 400:
                    continue
                schema = response["content"]["application/json"]["schema"]
                assert schema == {"$ref": ERROR_REF}, (method, path, status)
    detail = spec["components"]["schemas"]["ErrorDetail"]
    assert detail["required"] == ["type", "message"]
    assert {"field", "index", "joint", "value", "issues"} <= set(detail["properties"])
    assert set(HTTP_ERROR_TYPES.values()) >= {"NotFound", "Conflict", "Unauthorized"}
