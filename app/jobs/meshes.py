"""Stored meshes as the planner reads them, for the processes that plan: the ``mesh_id``
references of a task document (:func:`mesh_refs`) and the meshes they name, read from the store
once per process (:func:`load_meshes`: an id's content never changes)."""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from planner import Mesh, mesh_from_bytes

__all__ = ["load_meshes", "mesh_refs"]

_CACHE_BYTES = 256 * 1024 * 1024
"""Most bytes of parsed meshes a process keeps (vertices and triangles)."""
_cache: OrderedDict[str, Mesh] = OrderedDict()
_cache_lock = threading.Lock()


def mesh_refs(doc: Mapping[str, Any]) -> list[tuple[str, str]]:
    """``(field path, mesh id)`` of every ``mesh_id`` in a task document's ``cell`` and
    ``robot.tool_geometry`` (``cell[2].mesh_id``), in document order; values that are not
    strings are left to the planner's parse to refuse."""
    out: list[tuple[str, str]] = []
    robot = doc.get("robot")
    lists = [("cell", doc.get("cell"))]
    if isinstance(robot, Mapping):
        lists.append(("robot.tool_geometry", robot.get("tool_geometry")))
    for where, objects in lists:
        if not isinstance(objects, list):
            continue
        for i, obj in enumerate(objects):
            if isinstance(obj, Mapping) and isinstance(obj.get("mesh_id"), str):
                out.append((f"{where}[{i}].mesh_id", obj["mesh_id"]))
    return out


def load_meshes(fetch: Callable[[str], bytes | None], ids: Sequence[str]) -> dict[str, Mesh]:
    """The stored meshes ``ids`` read by the planner, cached in this process; ``fetch(id)``
    gives a mesh's bytes (:meth:`JobStore.mesh_data`, :func:`app.jobs.store.read_mesh_data`).
    An id that is not stored (deleted since) is left out, so that the task's parse names its
    field. Stored meshes were checked against the bounds when uploaded."""
    out: dict[str, Mesh] = {}
    for mesh_id in dict.fromkeys(ids):
        with _cache_lock:
            hit = _cache.get(mesh_id)
            if hit is not None:
                _cache.move_to_end(mesh_id)
        if hit is None:
            data = fetch(mesh_id)
            if data is None:
                continue
            hit = mesh_from_bytes(
                data, f"stored mesh {mesh_id[:12]}", max_bytes=len(data), max_triangles=len(data)
            )
            _remember(mesh_id, hit)
        out[mesh_id] = hit
    return out


def _remember(mesh_id: str, mesh: Mesh) -> None:
    with _cache_lock:
        _cache[mesh_id] = mesh
        total = sum(m.vertices.nbytes + m.triangles.nbytes for m in _cache.values())
        while len(_cache) > 1 and total > _CACHE_BYTES:
            _, old = _cache.popitem(last=False)
            total -= old.vertices.nbytes + old.triangles.nbytes
