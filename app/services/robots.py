"""Robots of the service: the built-in ones, stored ones, and a task's robot resolved to a model.

A task names its robot as ``{"builtin": ...}``, ``{"urdf": ..., options}`` or ``{"id": ...}``
(a stored robot, or ``builtin:<name>``). At submission the robot is *snapshotted* into the job:
a stored robot's URDF and options are copied into the job's task, so that deleting or replacing
the robot later never changes a job. A stored robot's mesh bundle is referred to by its folder
(``robot.package_dirs``: ``bundles/<sha256>/`` of the data directory, content-addressed, never
changed and kept while a job or a robot uses it).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any

import planner
from app.core.config import Settings
from app.core.errors import NotFoundError
from app.jobs.store import JobStore
from app.schemas.planning import RobotSpec
from app.services.convert import BUILTIN_PREFIX, robot_object
from app.services.limits import LimitError
from app.services.offload import HelperPool, inspect_robot

__all__ = ["BuiltinRobots", "ResolvedRobot", "check_urdf_size", "resolve_robot"]


class BuiltinRobots:
    """Summaries of the built-in robots, loaded once (in a helper) on first use."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._cache: dict[str, dict[str, Any]] = {}

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the built-in robots."""
        return planner.BUILTIN_ROBOTS

    def get(self, name: str, helpers: HelperPool) -> dict[str, Any]:
        """``{"ok": summary, "urdf": text}`` of a built-in robot."""
        with self._lock:
            hit = self._cache.get(name)
        if hit is not None:
            return hit
        out = helpers.call(inspect_robot, {"builtin": name}, True)
        if "error" in out:  # pragma: no cover - the shipped robots load
            raise RuntimeError(f"built-in robot {name!r} does not load: {out['error']}")
        with self._lock:
            self._cache[name] = out
        return out


@dataclass(frozen=True, slots=True)
class ResolvedRobot:
    """A task's robot object ready for the planner, and where it came from."""

    spec: dict[str, Any]
    robot_id: str | None
    name: str


def check_urdf_size(urdf: str, settings: Settings, field: str) -> None:
    """Raise a 413 :class:`LimitError` when the URDF text is over ``CYCLETIME_MAX_URDF_BYTES``."""
    size = len(urdf.encode("utf-8"))
    if size > settings.max_urdf_bytes:
        raise LimitError(
            f"{field} is {size} bytes, more than this service's bound of "
            f"{settings.max_urdf_bytes} (CYCLETIME_MAX_URDF_BYTES)",
            field=field,
            value=size,
            status=413,
        )


def resolve_robot(spec: RobotSpec, *, store: JobStore, settings: Settings) -> ResolvedRobot:
    """The robot object of a task, a stored robot's URDF and options copied in.

    Raises
    ------
    NotFoundError
        422 when ``id`` names no stored robot.
    LimitError
        413 when an inline URDF is too large.
    """
    if spec.id is not None:
        if spec.id.startswith(BUILTIN_PREFIX):
            name = spec.id[len(BUILTIN_PREFIX) :]
            return ResolvedRobot({"builtin": name}, spec.id, spec.name or name)
        rec = store.get_robot(spec.id)
        if rec is None:
            raise NotFoundError(
                f"robot.id {spec.id!r} is not a stored robot (GET /v1/robots lists them)",
                field="robot.id",
                value=spec.id,
                status=422,
            )
        obj: dict[str, Any] = {"urdf": rec.urdf, **rec.options, "name": spec.name or rec.name}
        for key in ("tool_geometry", "srdf"):  # the cell parts a task adds to a stored robot
            if getattr(spec, key) is not None:
                obj[key] = getattr(spec, key)
        if rec.bundle is not None:  # its collision meshes, where the planner reads them
            obj["package_dirs"] = [str(settings.bundles_dir / rec.bundle["id"])]
        return ResolvedRobot(obj, rec.id, spec.name or rec.name)
    if spec.urdf is not None:
        check_urdf_size(spec.urdf, settings, "robot.urdf")
    obj = robot_object(spec)
    return ResolvedRobot(obj, None, spec.name or spec.builtin or "")
