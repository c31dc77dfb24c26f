"""Response models of the mesh routes."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, Field

__all__ = ["MeshList", "MeshOut"]


class MeshOut(BaseModel):
    """A stored mesh, as the planner reads it (in the file's units: a cell object's ``scale``
    makes them metres)."""

    mesh_id: str = Field(description="SHA-256 hex digest of the file's bytes (its id).")
    name: str = Field(description="The name given at upload (?name=), or ''.")
    format: str = Field(description="'stl' (binary or ASCII) or 'obj'.")
    triangles: int = Field(description="Triangles (zero-area ones dropped).")
    vertices: int = Field(
        description="Vertices the triangles use (a binary STL repeats shared corners)."
    )
    bounds_m: list[list[float]] = Field(
        description="[[x, y, z] lower, [x, y, z] upper] corners of its axis-aligned box, in "
        "the file's units (m when scale is 1)."
    )
    bytes: int = Field(description="Size of the file.")
    created_at: datetime = Field(description="When it was first stored: ISO 8601, UTC.")


class MeshList(BaseModel):
    """Stored meshes, the most recent first."""

    meshes: list[MeshOut]
    total: int = Field(description="Stored meshes in all.")
    limit: int
    offset: int
