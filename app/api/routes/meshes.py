"""``/v1/meshes``: store STL and OBJ meshes, content-addressed, for tasks to name by ``mesh_id``.

The body of ``POST /v1/meshes`` is the file itself (not JSON): its format is ``?format=stl|obj``
or its ``Content-Type`` (:data:`app.services.meshes.CONTENT_TYPES`). Its size is bounded by
``CYCLETIME_MAX_MESH_BYTES`` before it is read (a declared ``Content-Length`` over it is refused
at once, a chunked body as soon as it passes it: :class:`app.api.body_limit.BodyLimitMiddleware`),
its triangles by ``CYCLETIME_MAX_MESH_TRIANGLES``; the planner's reader checks it in a helper
process. The id is the SHA-256 of the bytes: the same file uploaded again answers 200 with the
same id (201 the first time).
"""

from __future__ import annotations

import hashlib
import time
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, Request, Response, status
from fastapi.concurrency import run_in_threadpool

from app.api.deps import HelpersDep, SettingsDep, StoreDep
from app.api.errors import HELPER_RESPONSES, helper_error, http_error
from app.core.config import Settings
from app.jobs.models import MeshRecord
from app.jobs.store import JobStore
from app.schemas.errors import ErrorResponse
from app.schemas.jobs import LIST_LIMIT_DEFAULT, LIST_LIMIT_MAX
from app.schemas.meshes import MeshList, MeshOut
from app.services import convert
from app.services.meshes import upload_format
from app.services.offload import HelperPool, inspect_mesh

__all__ = ["router"]

router = APIRouter(prefix="/meshes", tags=["meshes"])

_NOT_FOUND: dict[int | str, dict[str, Any]] = {
    404: {"model": ErrorResponse, "description": "No stored mesh with this id."}
}
_BINARY = {"schema": {"type": "string", "format": "binary"}}

UPLOAD_BODY: dict[str, Any] = {
    "requestBody": {
        "required": True,
        "description": "The STL (binary or ASCII) or OBJ file's bytes. Its format is "
        "?format=stl|obj, else the Content-Type's: model/stl, application/sla: STL; model/obj: "
        "OBJ; application/octet-stream (as documented here, for generated clients): "
        "recognized from the bytes. At most CYCLETIME_MAX_MESH_BYTES bytes and "
        "CYCLETIME_MAX_MESH_TRIANGLES triangles.",
        "content": {"application/octet-stream": _BINARY},
    }
}
"""The documented body: one media type (generated clients know octet-stream), the others the
route takes named in the description (:data:`app.services.meshes.CONTENT_TYPES`)."""


def _no_mesh(mesh_id: str) -> HTTPException:
    return http_error(
        404, f"no stored mesh with id {mesh_id[:80]!r}", field="mesh_id", value=mesh_id[:80]
    )


def _store_upload(
    data: bytes,
    fmt: str | None,
    name: str,
    settings: Settings,
    store: JobStore,
    helpers: HelperPool,
) -> tuple[MeshRecord, bool]:
    """Read the upload in a helper, then store it (blocking: run in a worker thread)."""
    out = helpers.call(
        inspect_mesh,
        data,
        fmt,
        name or "body",
        settings.max_mesh_bytes,
        settings.max_mesh_triangles,
    )
    if "error" in out:
        raise helper_error(out)
    info = out["ok"]
    rec = MeshRecord(
        id=hashlib.sha256(data).hexdigest(),
        name=name,
        format=info["format"],
        bytes=len(data),
        triangles=int(info["triangles"]),
        vertices=int(info["vertices"]),
        bounds=info["bounds_m"],
        created_at=time.time(),
    )
    return store.put_mesh(rec, data)


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=MeshOut,
    openapi_extra=UPLOAD_BODY,
    responses={
        200: {"model": MeshOut, "description": "The same bytes were stored before: its record."},
        413: {"model": ErrorResponse, "description": "Over CYCLETIME_MAX_MESH_BYTES."},
        415: {"model": ErrorResponse, "description": "Not an STL or OBJ content type."},
        422: {
            "model": ErrorResponse,
            "description": "Empty, unreadable, non-finite vertices, too many triangles.",
        },
        **HELPER_RESPONSES,
    },
)
async def upload_mesh(
    request: Request,
    response: Response,
    settings: SettingsDep,
    store: StoreDep,
    helpers: HelpersDep,
    format: Annotated[
        str | None, Query(description="'stl' or 'obj' (default: by the Content-Type).")
    ] = None,
    name: Annotated[
        str, Query(max_length=128, description="A name for the mesh, for listings and messages.")
    ] = "",
) -> MeshOut:
    """Store a mesh (the body is the file); answers its id, the SHA-256 of the bytes."""
    fmt = upload_format(request.headers.get("content-type"), format)
    data = await request.body()  # within CYCLETIME_MAX_MESH_BYTES (the body limit)
    if len(data) > settings.max_mesh_bytes:  # a bound lowered after the app started
        raise http_error(
            413,
            f"the mesh is {len(data)} bytes, more than this service's bound of "
            f"{settings.max_mesh_bytes} (CYCLETIME_MAX_MESH_BYTES)",
            field="body",
            value=len(data),
        )
    rec, created = await run_in_threadpool(_store_upload, data, fmt, name, settings, store, helpers)
    response.status_code = status.HTTP_201_CREATED if created else status.HTTP_200_OK
    response.headers["Location"] = f"/v1/meshes/{rec.id}"
    return convert.mesh_out(rec)


@router.get("", response_model=MeshList)
def list_meshes(
    store: StoreDep,
    limit: Annotated[
        int, Query(ge=1, le=LIST_LIMIT_MAX, description="Most meshes to list.")
    ] = LIST_LIMIT_DEFAULT,
    offset: Annotated[int, Query(ge=0, le=10_000_000, description="Meshes to skip.")] = 0,
) -> MeshList:
    """List the stored meshes, the most recent first."""
    meshes = [convert.mesh_out(r) for r in store.list_meshes(limit=limit, offset=offset)]
    return MeshList(meshes=meshes, total=store.count_meshes(), limit=limit, offset=offset)


@router.get("/{mesh_id}", response_model=MeshOut, responses=_NOT_FOUND)
def get_mesh(mesh_id: str, store: StoreDep) -> MeshOut:
    """A stored mesh's record, by id."""
    rec = store.get_mesh(mesh_id)
    if rec is None:
        raise _no_mesh(mesh_id)
    return convert.mesh_out(rec)


@router.delete(
    "/{mesh_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    responses={
        **_NOT_FOUND,
        409: {"model": ErrorResponse, "description": "A queued or running job uses it."},
    },
)
def delete_mesh(mesh_id: str, store: StoreDep) -> Response:
    """Delete a stored mesh. Refused while a queued or running job names it (its planning
    process reads it); finished jobs keep their results."""
    if store.get_mesh(mesh_id) is None:
        raise _no_mesh(mesh_id)
    users = store.jobs_using(mesh_id)
    if users:
        raise http_error(
            409,
            f"mesh {mesh_id!r} is used by {len(users)} queued or running job(s) "
            f"({', '.join(users[:5])}): delete it once they have ended",
            field="mesh_id",
            value=mesh_id,
        )
    if not store.delete_mesh(mesh_id):
        raise _no_mesh(mesh_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
