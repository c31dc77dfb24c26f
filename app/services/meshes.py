"""Stored meshes: uploads (``POST /v1/meshes``) and the ``mesh_id`` references of a task.

An upload is the raw bytes of an STL (binary or ASCII) or OBJ file. Its format comes from
``?format=stl|obj``, else from the ``Content-Type`` (:data:`CONTENT_TYPES`; a generic
``application/octet-stream`` lets the planner sniff it); any other content type is a 415. The
bytes are read by the planner's bounded reader (:func:`planner.cell.meshes.mesh_from_bytes`) in
a helper process, never in the server, and stored content-addressed: the id is the SHA-256 of
the bytes, so the same file always gets the same id.

A task's cell objects and ``robot.tool_geometry`` shapes name stored meshes by ``mesh_id``
(:func:`app.jobs.meshes.mesh_refs`). The server parses the task to check and store it without
ever reading a mesh's triangles: each stored mesh stands in as the box of its bounds
(:func:`stand_in_meshes`, same id; the task's document keeps the ``mesh_id``). The processes
that use the geometry, a helper's submission check and the job's planning process, load the
real meshes from the store (:func:`app.jobs.meshes.load_meshes`, cached per process).
"""

from __future__ import annotations

import email.message
from collections.abc import Mapping
from typing import Any

import numpy as np

from app.core.errors import NotFoundError, ServiceError
from app.jobs.meshes import mesh_refs
from app.jobs.models import MeshRecord
from app.jobs.store import JobStore
from planner import MESH_FORMATS, Mesh

__all__ = [
    "CONTENT_TYPES",
    "UnsupportedMeshError",
    "check_mesh_refs",
    "stand_in_meshes",
    "upload_format",
]

CONTENT_TYPES: dict[str, str | None] = {
    "model/stl": "stl",
    "model/x.stl-binary": "stl",
    "model/x.stl-ascii": "stl",
    "application/sla": "stl",
    "application/vnd.ms-pki.stl": "stl",
    "model/obj": "obj",
    "application/octet-stream": None,
}
"""Content types of a mesh upload and the format each means (None: sniffed from the bytes)."""


class UnsupportedMeshError(ServiceError):
    """A mesh upload in a format the service does not read (415)."""

    default_status = 415
    error_type = "UnsupportedMediaType"


def upload_format(content_type: str | None, query_format: str | None) -> str | None:
    """The format of an upload (``"stl"``, ``"obj"``, or None: sniff it).

    Raises
    ------
    UnsupportedMeshError
        415: ``?format=`` is not ``stl`` or ``obj``, or the content type is not one of
        :data:`CONTENT_TYPES` (a missing one with no ``?format=`` included).
    """
    if query_format is not None:
        fmt = query_format.strip().lower()
        if fmt not in MESH_FORMATS:
            raise UnsupportedMeshError(
                f"format {query_format[:40]!r} is not one of {', '.join(MESH_FORMATS)}",
                field="format",
                value=query_format[:40],
            )
        return fmt
    accepted = ", ".join(CONTENT_TYPES)
    if content_type is None:
        raise UnsupportedMeshError(
            f"a mesh upload needs a Content-Type ({accepted}) or ?format=stl|obj",
            field="Content-Type",
        )
    message = email.message.Message()
    message["content-type"] = content_type
    kind = message.get_content_type()
    if kind not in CONTENT_TYPES:
        raise UnsupportedMeshError(
            f"unsupported content type {content_type[:100]!r}: a mesh upload is the raw bytes "
            f"of an STL or OBJ file, sent as one of {accepted} (or with ?format=stl|obj)",
            field="Content-Type",
            value=content_type[:100],
        )
    return CONTENT_TYPES[kind]


def check_mesh_refs(doc: Mapping[str, Any], store: JobStore) -> dict[str, MeshRecord]:
    """The records of the meshes a task names by id.

    Raises
    ------
    NotFoundError
        422 naming the first ``mesh_id`` that is not a stored mesh (its field path and id).
    """
    refs = mesh_refs(doc)
    if not refs:
        return {}
    records = store.get_meshes([m for _, m in refs])
    for where, mesh_id in refs:
        if mesh_id not in records:
            raise NotFoundError(
                f"{where} {mesh_id[:80]!r} is not a stored mesh (upload it with POST "
                "/v1/meshes; GET /v1/meshes lists them)",
                field=where,
                value=mesh_id[:80],
                status=422,
            )
    return records


_BOX_TRIANGLES = np.array(
    [[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
     [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]],
    dtype=np.int64,
)  # fmt: skip


def stand_in_meshes(records: Mapping[str, MeshRecord]) -> dict[str, Mesh]:
    """Each stored mesh as the box of its bounds, under its id: enough to parse and check a
    task document in the server (which never needs the triangles). Never plan with them."""
    out: dict[str, Mesh] = {}
    for mesh_id, rec in records.items():
        lo, hi = (np.asarray(c, dtype=float) for c in rec.bounds)
        hi = np.maximum(hi, lo + 1e-9)  # a flat mesh's box keeps a nonzero area
        corners = np.array([[(lo, hi)[(k >> a) & 1][a] for a in range(3)] for k in range(8)])
        corners.setflags(write=False)
        tris = _BOX_TRIANGLES.copy()
        tris.setflags(write=False)
        out[mesh_id] = Mesh(f"stored mesh {mesh_id[:12]} (its bounds)", corners, tris, mesh_id)
    return out
