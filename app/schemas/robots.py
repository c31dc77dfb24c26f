"""Response models of the robot routes."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, Field

__all__ = ["BundleOut", "RobotList", "RobotOut"]


class BundleOut(BaseModel):
    """A stored robot's mesh bundle: the collision meshes its URDF's ``package://`` paths name."""

    id: str = Field(description="SHA-256 of its files (content-addressed: shared by robots).")
    files: list[str] = Field(description="The STL and OBJ files extracted, relative paths.")
    bytes: int = Field(description="Their total size.")
    skipped: list[str] | None = Field(
        None,
        description="Files of the archive that are not STL or OBJ, not extracted (at most "
        "100; only in the answer of POST /v1/robots).",
    )
    checked_links: list[str] | None = Field(
        None,
        description="Links with collision geometry, their <collision> meshes all found in the "
        "bundle and read (POST only).",
    )
    unchecked_links: list[str] | None = Field(
        None,
        description="Links without collision geometry, not checked for clearance (POST only).",
    )


class RobotOut(BaseModel):
    """A robot as the planner sees it: active joints and their limits (SI units; null = none)."""

    id: str = Field(description="Stored robots: 32 hex digits; built-in ones: 'builtin:<name>'.")
    name: str
    builtin: bool
    dof: int
    joint_names: list[str]
    joint_types: list[str]
    q_lower: list[float | None] = Field(description="rad or m; null for continuous joints.")
    q_upper: list[float | None]
    v_lower: list[float] = Field(description="rad/s or m/s.")
    v_upper: list[float]
    tau_lower: list[float] = Field(description="N·m or N.")
    tau_upper: list[float]
    a_lower: list[float | None] = Field(description="rad/s² or m/s²; null when not limited.")
    a_upper: list[float | None]
    tool_frame: str
    locked_joints: dict[str, float]
    time_reversible: bool = Field(description="T_ij = T_ji (no friction, symmetric limits).")
    fingerprint: str = Field(description="Equal for equal models and limits.")
    options: dict[str, Any] = Field(description="The load options it was built with.")
    urdf_bytes: int
    created_at: datetime | None = Field(
        None, description="When it was stored: ISO 8601, UTC (null for built-ins)."
    )
    urdf: str | None = Field(None, description="The URDF text (with ?include_urdf=true).")
    mesh_bundle: BundleOut | None = Field(
        None, description="Its mesh bundle (null: stored without one)."
    )


class RobotList(BaseModel):
    """Built-in robots first, then the stored ones, oldest first."""

    robots: list[RobotOut]
