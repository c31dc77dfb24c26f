"""Clearance: signed distances between the robot, its tool and the cell, and a continuous check
along a joint path.

A :class:`CollisionWorld` joins a :class:`~planner.cell.robot_geometry.RobotGeometry` (the
links and the tool, their self pairs) and the cell's objects (static, in the base frame) into one
pinocchio ``GeometryModel`` whose pairs are: every moving robot or tool geometry against every
cell object, and the self pairs. (Geometries fixed to the base never move relative to the cell:
their pairs with it are not checked, and those in contact are listed in
:attr:`CollisionWorld.static_contacts`.)

* :meth:`CollisionWorld.clearance` gives, for a batch of configurations, the smallest distance
  over the pairs and the pair that has it. Distances are coal's: signed (negative, the
  penetration depth) between primitives and convex shapes, 0 for meshes in contact. A mesh is a
  surface: a body entirely inside a mesh object is not in contact with it; the continuous check
  never lets a body cross a surface, so a path that starts clear stays honest.
* :meth:`CollisionWorld.check_path` decides whether a whole path keeps the margin between its
  samples too (see its docstring for the guarantee).
* :class:`Allowance` lets given bodies touch a given cell object over a range of the path
  parameter (the tool against the point's own part while the tip is within its standoff).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.cell.robot_geometry import RobotGeometry
from planner.cell.shapes import CellObject
from planner.exceptions import TaskError
from planner.types import BoolArray, FloatArray, IntArray

if TYPE_CHECKING:
    import pinocchio as pin

__all__ = ["REFINE_BAND_M", "Allowance", "Clearance", "CollisionWorld", "PathClearance"]

REFINE_BAND_M = 0.02
"""A pair with a mesh is measured exactly when its lower bound is below the margin plus this,
m (beyond it, its lower bound stands for its distance)."""


@dataclass(frozen=True, slots=True)
class Allowance:
    """Pairs that may touch: each of ``bodies`` (link names or ``"tool"``) against the cell
    object ``object``, wherever the path parameter ``s`` lies in ``[s_min, s_max]``."""

    bodies: tuple[str, ...]
    object: str
    s_min: float = -math.inf
    s_max: float = math.inf


@dataclass(frozen=True, slots=True, eq=False)
class Clearance:
    """The clearance of a batch of m configurations.

    Attributes
    ----------
    distance
        (m,) m: the smallest distance over the checked pairs (``inf`` when none is checked).
    pair
        (m,) int: the index in :attr:`pairs` of the closest pair (-1 when none).
    pairs
        (body_a, body_b) of every pair, in world order.
    distances
        (m, n_pairs) m: every pair's distance (``inf`` where a pair is allowed to touch).
    """

    distance: FloatArray
    pair: IntArray
    pairs: tuple[tuple[str, str], ...] = field(repr=False)
    distances: FloatArray = field(repr=False)

    def closest(self, k: int) -> tuple[str, str] | None:
        """The closest body pair of configuration ``k`` (None when no pair is checked)."""
        p = int(self.pair[k])
        return self.pairs[p] if p >= 0 else None


@dataclass(frozen=True, slots=True)
class PathClearance:
    """The verdict of :meth:`CollisionWorld.check_path`.

    Attributes
    ----------
    clear
        True only when every point of the path keeps the margin (the guarantee).
    min_distance
        The smallest distance at the configurations evaluated, m.
    closest_pair
        Its body pair.
    s_min_distance
        Where along the path it was, in the path parameter.
    s_collision
        When not clear: the first parameter found where the margin is not kept (or cannot be
        proven within ``tol``); None when clear.
    bodies
        When not clear: the body pair there.
    reason
        ``"clear"``, ``"collision"`` (a configuration within the margin was found) or
        ``"undecided"`` (the distance stays within ``tol`` above the margin, or ``max_checks``
        was reached: not proven clear).
    n_checks
        Configurations evaluated (samples plus subdivisions).
    """

    clear: bool
    min_distance: float
    closest_pair: tuple[str, str] | None
    s_min_distance: float
    s_collision: float | None
    bodies: tuple[str, str] | None
    reason: str
    n_checks: int


class CollisionWorld:
    """The robot, its tool and the cell, with a margin (see the module docstring).

    Parameters
    ----------
    geometry
        The robot's collision geometry (links, tool, self pairs).
    cell
        The cell's objects.
    margin
        The clearance every pair must keep, m (``options.collision.margin_m``).
    self_collision
        False checks only the robot and the tool against the cell.
    """

    def __init__(
        self,
        geometry: RobotGeometry,
        cell: Sequence[CellObject] = (),
        *,
        margin: float = 0.0,
        self_collision: bool = True,
    ) -> None:
        import pinocchio as pin

        if not (math.isfinite(margin) and margin >= 0.0):
            raise TaskError(
                f"options.collision.margin_m must be a finite number ≥ 0, got {margin!r}",
                field="options.collision.margin_m",
                value=margin,
            )
        self.geometry = geometry
        self.robot = geometry.robot
        self.cell = tuple(cell)
        self.margin = float(margin)
        names = [o.name for o in self.cell]
        if len(set(names)) != len(names):
            raise TaskError("cell object names must be unique", field="cell", value=names)
        gm = geometry.model.copy()
        gm.removeAllCollisionPairs()
        n_robot = len(geometry.bodies)
        for obj in self.cell:
            pose = obj.pose
            placement = pin.SE3(np.ascontiguousarray(pose[:3, :3]), pose[:3, 3].copy())
            gm.addGeometryObject(
                pin.GeometryObject(f"cell/{obj.name}", 0, 0, placement, obj.geometry())
            )
        self.bodies: tuple[str, ...] = (*geometry.bodies, *names)
        objs = gm.geometryObjects
        pairs: list[tuple[int, int]] = []
        static: list[tuple[int, int]] = []
        for g in range(n_robot):
            for c in range(n_robot, n_robot + len(self.cell)):
                (static if int(objs[g].parentJoint) == 0 else pairs).append((g, c))
        self.self_pairs_checked = bool(self_collision and geometry.self_pairs)
        if self_collision:
            pairs.extend(geometry.self_pairs)
        for i, j in pairs:
            gm.addCollisionPair(pin.CollisionPair(i, j))
        self.model: pin.GeometryModel = gm
        self.pair_indices: tuple[tuple[int, int], ...] = tuple(pairs)
        self.pairs: tuple[tuple[str, str], ...] = tuple(
            (self.bodies[i], self.bodies[j]) for i, j in pairs
        )
        self._pin_model = self.robot.model
        self._data = self._pin_model.createData()
        # Pairs with a mesh (a BVH) are slow to measure exactly (0.1-1 ms against a few
        # thousand triangles): they are first bounded from below by a collision query with the
        # margin (~10 µs), and measured exactly only when that bound is within REFINE_BAND_M of
        # the margin, or they touch.
        import coal

        self._mesh_pair = np.array(
            [
                isinstance(objs[i].geometry, coal.BVHModelBase)
                or isinstance(objs[j].geometry, coal.BVHModelBase)
                for i, j in pairs
            ],
            dtype=bool,
        )
        self._gdata = gm.createData()  # exact distances of the other pairs
        self._gbound = gm.createData()  # lower bounds of the mesh pairs
        for p, is_mesh in enumerate(self._mesh_pair):
            (self._gdata if is_mesh else self._gbound).deactivateCollisionPair(p)
            self._gbound.collisionRequests[p].security_margin = self.margin
        self._mesh_cols = np.flatnonzero(self._mesh_pair)
        self._exact_cols = np.flatnonzero(~self._mesh_pair)
        # pin.computeDistances and computeCollisions leave each pair's GJK guess in its
        # request, and coal starts the next query from it: distances then depend on the
        # queries before (by up to ~1e-6 m, GJK's tolerance), and so would a plan on which
        # pairs a worker computed first. Every configuration starts from a fresh request's
        # guess instead (~13 us per configuration at 47 pairs; resetting the support hint
        # too was not needed on hulls, primitives or meshes and cost as much again).
        self._requests = [self._gdata.distanceRequests[int(c)] for c in self._exact_cols]
        self._requests += [self._gbound.collisionRequests[int(c)] for c in self._mesh_cols]
        self._guess = np.asarray(coal.DistanceRequest().cached_gjk_guess, dtype=float).copy()
        # Self pairs of hulled link meshes: the hulls' distance is refined on the meshes where
        # it breaks the margin (links that wrap around a joint: their hulls overlap where the
        # links do not). (column, geometry i, geometry j, exact i, exact j).
        exact = geometry.exact
        self._hull_self: list[tuple[int, int, int, Any, Any]] = []
        if exact:
            for c, (i, j) in enumerate(pairs):
                if i < n_robot and j < n_robot and (exact[i] is not None or exact[j] is not None):
                    gi = exact[i] if exact[i] is not None else objs[i].geometry
                    gj = exact[j] if exact[j] is not None else objs[j].geometry
                    self._hull_self.append((c, i, j, gi, gj))
        lever = np.vstack([geometry.lever, np.zeros((len(self.cell), self.robot.dof))])
        self._pair_lever: FloatArray = np.array(
            [lever[i] + lever[j] for i, j in pairs], dtype=float
        ).reshape(len(pairs), self.robot.dof)
        self.static_contacts: tuple[tuple[str, str], ...] = self._static_contacts(static)
        # The pair columns of every allowance seen (bodies, object) -> columns: the path check
        # asks for the same few on every interval.
        self._allow_cols: dict[tuple[tuple[str, ...], str], IntArray] = {}

    # ---- point checks --------------------------------------------------------------------

    def distances(self, q: FloatArray) -> FloatArray:
        """(m, n_pairs) distance of every pair at each of the (m, n_dof) configurations ``q``.

        Exact (coal's distance) for pairs of primitives and convex shapes, and for pairs with a
        mesh whose distance is below ``margin +`` :data:`REFINE_BAND_M` or that touch; beyond
        that band a mesh pair's value is a lower bound of its distance (coal's bounding-volume
        bound, typically 80-90 % of it). Every value is thus a lower bound, exact where it
        decides a margin.
        """
        import coal
        import pinocchio as pin

        qs = np.atleast_2d(np.asarray(q, dtype=float))
        if qs.shape[1] != self.robot.dof:
            raise TaskError(
                f"q: expected configurations of {self.robot.dof} joints, got shape {qs.shape}",
                field="q",
                value=list(qs.shape),
            )
        qp = self.robot.to_pinocchio_q(qs)
        out = np.empty((len(qs), len(self.pairs)))
        model, data, gm, gd, gb = (
            self._pin_model,
            self._data,
            self.model,
            self._gdata,
            self._gbound,
        )
        exact_cols, mesh_cols = self._exact_cols, self._mesh_cols
        dist_results, coll_results = gd.distanceResults, gb.collisionResults
        objs = gm.geometryObjects
        band = self.margin + REFINE_BAND_M
        margin = self.margin
        requests, guess = self._requests, self._guess
        for k in range(len(qs)):
            for r in requests:  # the same start for every configuration (see __init__)
                r.cached_gjk_guess = guess
            if len(exact_cols):
                pin.computeDistances(model, data, gm, gd, qp[k])
                out[k, exact_cols] = [dist_results[int(c)].min_distance for c in exact_cols]
                for col, gi_, gj_, gi, gj in self._hull_self:
                    if out[k, col] < margin:  # the hulls break the margin: the meshes
                        mi, mj = gd.oMg[gi_], gd.oMg[gj_]
                        out[k, col] = max(out[k, col], self._mesh_distance(gi, mi, gj, mj, band))
            if len(mesh_cols):
                pin.computeCollisions(model, data, gm, gb, qp[k], False)
                for c in mesh_cols:
                    res = coll_results[int(c)]
                    lb = res.distance_lower_bound
                    if res.isCollision() or lb < band:
                        i, j = self.pair_indices[int(c)]
                        mi, mj = gb.oMg[i], gb.oMg[j]
                        lb = coal.distance(
                            objs[i].geometry,
                            coal.Transform3s(mi.rotation, mi.translation),
                            objs[j].geometry,
                            coal.Transform3s(mj.rotation, mj.translation),
                            coal.DistanceRequest(),
                            coal.DistanceResult(),
                        )
                        if res.isCollision():
                            lb = min(lb, self.margin)
                    out[k, c] = lb
        return out

    def _mesh_distance(self, gi: Any, mi: Any, gj: Any, mj: Any, band: float) -> float:
        """The distance of two meshes (coal geometries at the placements ``mi``, ``mj``): a
        collision query with the margin first (its lower bound, ~10 µs), the exact distance
        only when that bound is within ``band`` or they touch."""
        import coal

        ti = coal.Transform3s(mi.rotation, mi.translation)
        tj = coal.Transform3s(mj.rotation, mj.translation)
        req = coal.CollisionRequest()
        req.security_margin = self.margin
        res = coal.CollisionResult()
        coal.collide(gi, ti, gj, tj, req, res)
        lb = float(res.distance_lower_bound)
        if not res.isCollision() and lb >= band:
            return lb
        d = float(coal.distance(gi, ti, gj, tj, coal.DistanceRequest(), coal.DistanceResult()))
        return min(d, self.margin) if res.isCollision() else d

    def clearance(
        self,
        q: FloatArray,
        *,
        s: FloatArray | None = None,
        allow: Sequence[Allowance] = (),
    ) -> Clearance:
        """The smallest distance and the closest pair at each of the (m, n_dof) configurations.

        ``allow`` lists pairs that may touch where the configuration's parameter ``s`` (default
        its index 0..m-1) lies in their range: their distance counts as ``inf`` there.
        """
        d = self.distances(q)
        ss = np.arange(len(d), dtype=float) if s is None else np.asarray(s, dtype=float)
        d = np.where(self._allowed(ss, allow), np.inf, d)
        return self._summary(d)

    # ---- path check ----------------------------------------------------------------------

    def check_path(
        self,
        q: FloatArray,
        *,
        s: FloatArray | None = None,
        path: Callable[[float], FloatArray] | None = None,
        dq_ds: FloatArray | None = None,
        allow: Sequence[Allowance] = (),
        margin: float | None = None,
        tol: float = 1e-4,
        max_checks: int = 100_000,
    ) -> PathClearance:
        """Decide whether every configuration of a joint path keeps the margin.

        The path is given by (m, n_dof) samples ``q`` at increasing parameters ``s`` (default
        0..m-1). Between two samples it is the straight joint line (what a controller executes
        between setpoints), or, with ``path`` (q at any s) and ``dq_ds`` (per-joint bounds of
        |dq/ds|), that curve.

        **Guarantee.** When the answer is ``clear``, every configuration of the path, between
        the samples too, has every checked pair at a distance greater than ``margin``. It rests
        on a bound of motion: between parameters a and b no point of a geometry g moves more
        than ``L_g = sum_j lever[g, j] Δ_j`` (:attr:`RobotGeometry.lever`), with ``Δ_j = |q_j(b)
        - q_j(a)|`` on a straight line or ``dq_ds[j] (b - a)`` on a curve, so a pair's distance
        is ``≥ max(d_a - L t, d_b - L (1 - t))`` along it (L the sum of the pair's two bounds),
        whose minimum is ``(d_a + d_b - L) / 2``. An interval is accepted when that exceeds the
        margin for every pair, else it is halved at its midpoint (a new distance evaluation),
        until accepted, or a configuration with a distance ≤ margin is found (``collision``), or
        the bound of the unproven interval falls below ``tol`` or ``max_checks`` evaluations are
        spent (``undecided``: reported not clear). Nothing between samples is missed. The distances
        used are lower bounds (:meth:`distances`: exact near the margin, a bounding-volume
        bound farther out for pairs with a mesh), which keeps the argument valid; the only
        approximation is coal's own numerical tolerance (GJK, ~1e-6 m). Link meshes taken as
        convex hulls (the default of :func:`~planner.cell.robot_geometry.robot_geometry`)
        contain the links, so their distances are lower bounds too. An allowed pair is ignored
        over an interval inside its range; the range's ends are inserted as samples, so no
        interval straddles them.
        """
        margin = self.margin if margin is None else float(margin)
        qs = np.atleast_2d(np.asarray(q, dtype=float))
        m = len(qs)
        ss = np.arange(m, dtype=float) if s is None else np.asarray(s, dtype=float).copy()
        if ss.shape != (m,) or (m > 1 and np.any(np.diff(ss) <= 0)):
            raise TaskError("s must be increasing, one value per sample", field="s")
        if path is not None and dq_ds is None:
            raise TaskError(
                "check_path: a curve (path) needs dq_ds, its |dq/ds| bounds", field="dq_ds"
            )
        rate = None if dq_ds is None else np.abs(np.asarray(dq_ds, dtype=float))

        def at(x: float) -> FloatArray:
            if path is not None:
                return np.asarray(path(x), dtype=float)
            k = int(np.clip(np.searchsorted(ss, x) - 1, 0, m - 2))
            t = (x - ss[k]) / (ss[k + 1] - ss[k])
            q_t: FloatArray = (1.0 - t) * qs[k] + t * qs[k + 1]
            return q_t

        # Allowance boundaries become samples.
        if allow and m > 1:
            cuts = sorted(
                {
                    v
                    for a in allow
                    for v in (a.s_min, a.s_max)
                    if math.isfinite(v) and ss[0] < v < ss[-1] and v not in ss
                }
            )
            if cuts:
                extra = np.array([at(c) for c in cuts])
                order = np.argsort(np.concatenate([ss, cuts]), kind="stable")
                qs = np.vstack([qs, extra])[order]
                ss = np.concatenate([ss, cuts])[order]
                m = len(qs)
        raw = self.distances(qs)
        masks = self._allowed(ss, allow)
        d = np.where(masks, np.inf, raw)
        n_checks = m
        best = _Best()
        best.update(d, ss, self.pairs)
        # The first sample that breaks the margin: the intervals from the one that ends there on
        # need no proof (the path is not clear).
        bad = np.flatnonzero(d.min(axis=1, initial=np.inf) <= margin)
        stop = max(int(bad[0]) - 1, 0) if len(bad) else m - 1
        for k in range(stop):
            result = self._interval(
                (ss[k], qs[k], raw[k]),
                (ss[k + 1], qs[k + 1], raw[k + 1]),
                at,
                rate,
                allow,
                margin,
                tol,
                max_checks - n_checks,
                best,
            )
            n_checks += result[1]
            if result[0] is not None:
                s_bad, pair, reason = result[0]
                return PathClearance(
                    False, best.d, best.pair, best.s, s_bad, pair, reason, n_checks
                )
        if len(bad):
            k = int(bad[0])
            p = int(np.argmin(d[k]))
            return PathClearance(
                False, best.d, best.pair, best.s, float(ss[k]), self.pairs[p], "collision", n_checks
            )
        return PathClearance(True, best.d, best.pair, best.s, None, None, "clear", n_checks)

    def _interval(
        self,
        a: tuple[float, FloatArray, FloatArray],
        b: tuple[float, FloatArray, FloatArray],
        at: Callable[[float], FloatArray],
        rate: FloatArray | None,
        allow: Sequence[Allowance],
        margin: float,
        tol: float,
        budget: int,
        best: _Best,
    ) -> tuple[tuple[float, tuple[str, str], str] | None, int]:
        """Prove one interval, depth first, left half first: (failure or None, evaluations)."""
        stack = [(a, b)]
        used = 0
        while stack:
            (sa, qa, da), (sb, qb, db) = stack.pop()
            step = rate * (sb - sa) if rate is not None else np.abs(qb - qa)
            bound = self._pair_lever @ step
            inside = self._allowed(np.array([sa, sb]), allow).all(axis=0)
            slack = np.where(inside, np.inf, da + db - bound - 2.0 * margin)
            if slack.min(initial=np.inf) > 0.0:
                continue
            worst = int(np.argmin(slack))
            if bound[worst] < tol or used >= budget:
                return (sa, self.pairs[worst], "undecided"), used
            sm = 0.5 * (sa + sb)
            qm = at(sm)
            dm = self.distances(qm)[0]
            used += 1
            dm_checked = np.where(self._allowed(np.array([sm]), allow)[0], np.inf, dm)
            best.update(dm_checked[None, :], np.array([sm]), self.pairs)
            if dm_checked.min(initial=np.inf) <= margin:
                return (sm, self.pairs[int(np.argmin(dm_checked))], "collision"), used
            stack.append(((sm, qm, dm), (sb, qb, db)))
            stack.append(((sa, qa, da), (sm, qm, dm)))
        return None, used

    # ---- helpers -------------------------------------------------------------------------

    def _allowed(self, s: FloatArray, allow: Sequence[Allowance] = ()) -> BoolArray:
        """(m, n_pairs) mask of the pairs allowed to touch at each parameter."""
        out = np.zeros((len(s), len(self.pairs)), dtype=bool)
        for a in allow:
            cols = self._allow_cols.get((a.bodies, a.object))
            if cols is None:
                if a.object not in {o.name for o in self.cell}:
                    raise TaskError(
                        f"allowance: {a.object!r} is not a cell object",
                        field="allow",
                        value=a.object,
                    )
                cols = np.asarray(
                    [
                        p
                        for p, (x, y) in enumerate(self.pairs)
                        if (x in a.bodies and y == a.object) or (y in a.bodies and x == a.object)
                    ],
                    dtype=np.int64,
                )
                self._allow_cols[(a.bodies, a.object)] = cols
            rows = (s >= a.s_min) & (s <= a.s_max)
            out[np.ix_(rows, cols)] = True
        return out

    def _summary(self, d: FloatArray) -> Clearance:
        if d.shape[1] == 0:
            m = len(d)
            return Clearance(np.full(m, np.inf), np.full(m, -1, dtype=np.int64), self.pairs, d)
        pair = np.argmin(d, axis=1).astype(np.int64)
        dist = d[np.arange(len(d)), pair]
        pair = np.where(np.isfinite(dist), pair, -1)
        return Clearance(dist, pair, self.pairs, d)

    def _static_contacts(self, static: list[tuple[int, int]]) -> tuple[tuple[str, str], ...]:
        import pinocchio as pin

        if not static:
            return ()
        gm = self.model.copy()
        gm.removeAllCollisionPairs()
        for i, j in static:
            gm.addCollisionPair(pin.CollisionPair(i, j))
        gd = gm.createData()
        q0 = self.robot.to_pinocchio_q(self.geometry.reference_q)
        pin.computeDistances(self._pin_model, self._pin_model.createData(), gm, gd, q0)
        return tuple(
            sorted(
                {
                    (self.bodies[i], self.bodies[j])
                    for (i, j), r in zip(static, gd.distanceResults, strict=True)
                    if r.min_distance <= self.margin
                }
            )
        )


class _Best:
    """The smallest distance seen, where and between which bodies."""

    def __init__(self) -> None:
        self.d = math.inf
        self.s = math.nan
        self.pair: tuple[str, str] | None = None

    def update(self, d: FloatArray, s: FloatArray, pairs: tuple[tuple[str, str], ...]) -> None:
        if d.size == 0:
            return
        k, p = np.unravel_index(int(np.argmin(d)), d.shape)
        if d[k, p] < self.d:
            self.d, self.s, self.pair = float(d[k, p]), float(s[k]), pairs[int(p)]
