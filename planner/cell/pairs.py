"""Collision as a constraint of one transfer: a picklable description of a task's collision world
and the checks a transfer search makes against it.

Pair computations run in worker processes. They cannot be handed a
:class:`~planner.cell.clearance.CollisionWorld` (pinocchio and coal objects do not pickle); they
are handed a :class:`CollisionSpec` — the robot (which pickles by its source), the cell objects,
the tool shapes, the package folders, the SRDF text, the margin and the contact rule — and build
the world from it once per process (:meth:`CollisionSpec.world`, cached by
:attr:`CollisionSpec.fingerprint`, like the robot). The fingerprint is the world's content: the
robot's, every cell and tool object's (a mesh by its file's SHA-256), the robot's collision
geometry as built (every geometry's name, joint, placement and bounding box, so a link mesh
found in another folder with other content changes it), the margin, the self-collision switch
and the contact radius.

A :class:`PairCollision` is one transfer's constraint: the spec and the two ends (an
:class:`EndContact` for a task point: the object it lies on, its position and the joint
direction that lifts the tool away from it; ``None`` for a start configuration). Its
:meth:`PairCollision.key` goes into the pair's content key.

**The contact rule** (the same as :meth:`planner.collision.TaskCollision.verify_leg`'s): the
tool bodies may touch the ``on`` object of an end point while the tool tip stays within the
contact radius of that point, from that end; every other pair keeps the margin everywhere.

**Checks.** :meth:`PairCollision.proxy` measures the clearance at a few samples of a candidate
path (cheap, not a proof: the search's penalty); :meth:`PairCollision.check` proves a path clear
with :meth:`~planner.cell.clearance.CollisionWorld.check_path` on the curve itself (its
guarantee: nothing between the samples is missed).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.cell.clearance import Allowance, CollisionWorld, PathClearance
from planner.cell.robot_geometry import TOOL_BODY, RobotGeometry, robot_geometry
from planner.cell.shapes import CellObject, MeshShape
from planner.kinematics.chain import Kinematics
from planner.kinematics.robot import frame_id
from planner.types import FloatArray

if TYPE_CHECKING:
    from planner.kinematics.robot import Robot

__all__ = [
    "CollisionSpec",
    "EndContact",
    "MatrixCollision",
    "PairCollision",
    "lift_direction",
    "tool_bodies",
]

END_BAND_S = np.array([0.001, 0.002, 0.0035, 0.005, 0.0075, 0.01, 0.014, 0.02, 0.028, 0.04,
                       0.055, 0.075, 0.1])  # fmt: skip
"""Path parameters near an end that :meth:`PairCollision.proxy` may sample (from each end)."""
WINDOW_S = np.linspace(0.0, 0.12, 241)
"""The fine grid near each end on which :meth:`PairCollision.check` finds the contact windows."""
WINDOW_SHRINK = 0.95
"""The transfer's contact windows use this share of the contact radius: narrower than the
rule, so that the verification's own windows (found on its 1 ms samples) contain them."""
END_BAND_RADII = 6.0
"""... those whose tool tip is within this many contact radii of the end point."""

_WORLD_CACHE: dict[str, tuple[CollisionWorld, tuple[str, ...]]] = {}
_PROXY_CACHE: dict[str, CollisionWorld] = {}
_WORLD_CACHE_SIZE = 4


def tool_bodies(robot: Robot, geometry: RobotGeometry) -> tuple[str, ...]:
    """The tool's bodies: the ``tool_geometry`` shapes and the links fixed to the tool frame's
    joint (the flange), sorted."""
    joint = int(robot.model.frames[frame_id(robot.model, robot.tool_frame)].parentJoint)
    objs = geometry.model.geometryObjects
    flange = {b for b, g in zip(geometry.bodies, objs, strict=True) if int(g.parentJoint) == joint}
    return tuple(sorted({TOOL_BODY} | flange))


def _object_content(o: CellObject) -> dict[str, Any]:
    out = o.as_dict()
    if isinstance(o.shape, MeshShape):
        out["mesh_sha256"] = o.shape.mesh.id
        out.pop("file", None)  # where it was read does not matter, its bytes do
    return out


def _geometry_content(geometry: RobotGeometry) -> list[Any]:
    out: list[Any] = []
    for g in geometry.model.geometryObjects:
        geo = g.geometry
        geo.computeLocalAABB()
        box = geo.aabb_local
        out.append(
            [
                g.name,
                int(g.parentJoint),
                [float(x).hex() for x in np.asarray(g.placement.homogeneous).ravel()],
                type(geo).__name__,
                [float(x).hex() for x in (*np.asarray(box.min_), *np.asarray(box.max_))],
            ]
        )
    out.append(sorted(geometry.self_pairs))
    return out


@dataclass(frozen=True, eq=False)
class CollisionSpec:
    """What a worker needs to rebuild a task's collision world (see the module docstring).

    Build with :meth:`from_world` (which seeds this process's cache with the world itself).
    """

    robot: Robot
    cell: tuple[CellObject, ...]
    tool_geometry: tuple[CellObject, ...]
    package_dirs: tuple[str, ...]
    srdf: str | None
    margin: float
    self_collision: bool
    contact_radius: float
    fingerprint: str

    @classmethod
    def from_world(
        cls,
        world: CollisionWorld,
        *,
        tool_geometry: Sequence[CellObject],
        package_dirs: Sequence[str],
        srdf: str | None,
        self_collision: bool,
        contact_radius: float,
    ) -> CollisionSpec:
        """The spec of a world built from these inputs (its fingerprint from the world)."""
        blob = json.dumps(
            {
                "robot": world.robot.fingerprint,
                "cell": [_object_content(o) for o in world.cell],
                "tool": [_object_content(o) for o in tool_geometry],
                "geometry": _geometry_content(world.geometry),
                "srdf": srdf,
                "margin": float(world.margin).hex(),
                "self_collision": bool(self_collision),
                "contact_radius": float(contact_radius).hex(),
            },
            sort_keys=True,
        )
        spec = cls(
            world.robot,
            tuple(world.cell),
            tuple(tool_geometry),
            tuple(str(d) for d in package_dirs),
            srdf,
            float(world.margin),
            bool(self_collision),
            float(contact_radius),
            hashlib.sha256(blob.encode("utf-8")).hexdigest(),
        )
        _remember(spec.fingerprint, (world, tool_bodies(world.robot, world.geometry)))
        return spec

    def proxy_world(self) -> CollisionWorld:
        """The world of the search's proxy: the robot and the tool against the cell only (no
        self pairs: a transfer rarely changes them, and the exact check covers them)."""
        hit = _PROXY_CACHE.get(self.fingerprint)
        if hit is None:
            world, _ = self.world()
            if not world.self_pairs_checked:
                hit = world
            else:
                hit = CollisionWorld(world.geometry, self.cell, margin=self.margin,
                                     self_collision=False)  # fmt: skip
            if len(_PROXY_CACHE) >= _WORLD_CACHE_SIZE:
                _PROXY_CACHE.pop(next(iter(_PROXY_CACHE)))
            _PROXY_CACHE[self.fingerprint] = hit
        return hit

    def world(self) -> tuple[CollisionWorld, tuple[str, ...]]:
        """This process's world of the spec and its tool bodies (built on first use)."""
        hit = _WORLD_CACHE.get(self.fingerprint)
        if hit is not None:
            return hit
        geometry = robot_geometry(
            self.robot,
            package_dirs=self.package_dirs,
            tool_geometry=self.tool_geometry,
            srdf=self.srdf,
        )
        world = CollisionWorld(
            geometry, self.cell, margin=self.margin, self_collision=self.self_collision
        )
        out = (world, tool_bodies(self.robot, geometry))
        _remember(self.fingerprint, out)
        return out


def _remember(key: str, value: tuple[CollisionWorld, tuple[str, ...]]) -> None:
    if key not in _WORLD_CACHE and len(_WORLD_CACHE) >= _WORLD_CACHE_SIZE:
        _WORLD_CACHE.pop(next(iter(_WORLD_CACHE)))
    _WORLD_CACHE[key] = value


@dataclass(frozen=True, slots=True)
class EndContact:
    """One end of a transfer at a task point.

    Attributes
    ----------
    object
        The cell object the point lies on (its ``on``).
    point
        (3,) the point's tool position, m.
    lift
        (n_dof,) joint direction per metre that moves the tool tip away from the part along
        the point's approach axis (rad/m; :func:`lift_direction`), or ``None``.
    """

    object: str
    point: tuple[float, float, float]
    lift: tuple[float, ...] | None = None

    def key(self) -> list[Any]:
        """JSON-ready content (exact floats)."""
        return [
            self.object,
            [float(x).hex() for x in self.point],
            None if self.lift is None else [float(x).hex() for x in self.lift],
        ]


def lift_direction(robot: Robot, q: FloatArray, away: FloatArray) -> tuple[float, ...]:
    """(n_dof,) the joint direction that moves the tool tip by 1 m along ``away`` (3,) at ``q``
    with the least joint motion (damped least squares on the position Jacobian), rad/m."""
    kin = Kinematics(robot)
    _, j6 = kin.jacobian(np.asarray(q, dtype=float))
    jp = np.asarray(j6[:3], dtype=float)
    a = np.asarray(away, dtype=float)
    a = a / max(float(np.linalg.norm(a)), 1e-12)
    dq = jp.T @ np.linalg.solve(jp @ jp.T + 1e-4 * np.eye(3), a)
    return tuple(float(x) for x in dq)


@dataclass(frozen=True, eq=False)
class PairCollision:
    """One transfer's collision constraint (see the module docstring)."""

    spec: CollisionSpec
    start: EndContact | None = None
    end: EndContact | None = None
    _kin: list[Kinematics] = field(default_factory=list, init=False, repr=False, compare=False)

    def key(self) -> dict[str, Any]:
        """JSON-ready content for the pair's key: the world's fingerprint and the ends."""
        return {
            "world": self.spec.fingerprint,
            "start": None if self.start is None else self.start.key(),
            "end": None if self.end is None else self.end.key(),
        }

    def reversed(self) -> PairCollision:
        """The constraint of the transfer the other way."""
        return PairCollision(self.spec, self.end, self.start)

    def __reduce__(self) -> tuple[Any, ...]:
        return (PairCollision, (self.spec, self.start, self.end))

    @property
    def margin(self) -> float:
        """The clearance every checked pair keeps, m."""
        return self.spec.margin

    def _tcp(self, q: FloatArray) -> FloatArray:
        if not self._kin:
            self._kin.append(Kinematics(self.spec.robot))
        kin = self._kin[0]
        return np.array([kin.position(row) for row in q])

    def allowances(self, s: FloatArray, q: FloatArray) -> list[Allowance]:
        """The contact rule on samples ``q`` (m, n_dof) at increasing parameters ``s``: the tool
        may touch an end point's object over the leading (trailing) run of samples whose tool
        tip lies within the contact radius of that point (times :data:`WINDOW_SHRINK`)."""
        _, tool = self.spec.world()
        out: list[Allowance] = []
        if len(s) < 2 or (self.start is None and self.end is None):
            return out
        tcp = self._tcp(q)
        r = self.spec.contact_radius * WINDOW_SHRINK
        for end, at_end in ((self.start, False), (self.end, True)):
            if end is None:
                continue
            near = np.linalg.norm(tcp - np.asarray(end.point), axis=1) <= r
            if at_end:
                near = near[::-1]
            run = int(np.argmin(near)) if not near.all() else len(near)
            if run == 0:
                continue
            if at_end:
                lo = float(s[len(s) - run]) if run < len(s) else -math.inf
                out.append(Allowance(tool, end.object, lo, math.inf))
            else:
                hi = float(s[run - 1]) if run < len(s) else math.inf
                out.append(Allowance(tool, end.object, -math.inf, hi))
        return out

    def proxy(
        self, path: Callable[[FloatArray], FloatArray], interior: FloatArray
    ) -> tuple[float, tuple[str, str] | None]:
        """The smallest clearance minus the margin over samples of the curve ``path`` (q at an
        array of s in [0, 1]), m, and its body pair: negative means a sample within the margin.
        Not a proof. The samples: ``interior``, and near each end those of
        :data:`END_BAND_S` whose tool tip lies within :data:`END_BAND_RADII` contact radii of
        the end point (where the tool leaves and approaches the part)."""
        world = self.spec.proxy_world()
        ends = [(self.start, END_BAND_S), (self.end, 1.0 - END_BAND_S)]
        parts = [np.asarray(interior, dtype=float)]
        limit = END_BAND_RADII * max(self.spec.contact_radius, self.spec.margin)
        for end, band in ends:
            if end is None:
                continue
            tcp = self._tcp(path(band))
            r = np.linalg.norm(tcp - np.asarray(end.point), axis=1)
            parts.append(band[r <= limit])
        s = np.unique(np.concatenate(parts))
        q = path(s)
        c = world.clearance(q, s=s, allow=self.allowances(s, q))
        k = int(np.argmin(c.distance))
        return float(c.distance[k]) - self.margin, c.closest(k)

    def windows(self, path: Callable[[FloatArray], FloatArray]) -> list[Allowance]:
        """The contact windows of the curve ``path`` (q at an array of s), found on the fine
        grid :data:`WINDOW_S` near each end (a check's own samples are too coarse to find where
        the tool tip leaves the contact radius)."""
        fine = np.concatenate([WINDOW_S, 1.0 - WINDOW_S[::-1]])
        return self.allowances(fine, np.asarray(path(fine), dtype=float))

    def check(
        self,
        s: FloatArray,
        q: FloatArray,
        path: Callable[[float], FloatArray],
        dq_ds: FloatArray,
        *,
        allow: Sequence[Allowance] | None = None,
        max_checks: int = 20_000,
    ) -> PathClearance:
        """Prove the curve ``path`` (q at s), sampled as ``q`` at ``s``, with ``|dq/ds| <=
        dq_ds`` per joint over the samples' span, clear (the contact rule applied: ``allow``,
        default :meth:`windows`): the guarantee of
        :meth:`~planner.cell.clearance.CollisionWorld.check_path`."""
        world, _ = self.spec.world()
        if allow is None:
            allow = self.windows(lambda x: np.array([path(float(v)) for v in x]))
        return world.check_path(q, s=s, path=path, dq_ds=dq_ds, allow=allow, max_checks=max_checks)


@dataclass(frozen=True, eq=False)
class MatrixCollision:
    """The collision constraints of a matrix's pairs: the spec and every configuration's end
    (``None`` for a start configuration)."""

    spec: CollisionSpec
    ends: tuple[EndContact | None, ...]

    def pair(self, i: int, j: int) -> PairCollision:
        """The constraint of the transfer from configuration ``i`` to ``j``."""
        return PairCollision(self.spec, self.ends[i], self.ends[j])
