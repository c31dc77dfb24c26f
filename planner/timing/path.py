"""Joint-space transfer paths: the path protocol and the cubic Hermite path of the paper.

A path maps the path parameter s in [0, 1] to joint coordinates q(s) (rad or m per joint).
:class:`HermitePath` interpolates q_start -> q_end through K via points with cubic Hermite
segments on the uniform knots s_k = k / (K + 1). Its parameters are

* ``offsets`` (K, n): via-point offsets from the straight joint line, rad (or m);
* ``tangent_offsets`` (K + 2, n): deviations of the knot tangents dq/ds from the chord
  q_end - q_start (the two end tangents included), rad per unit s.

All-zero parameters give exactly the straight joint line q_start + s (q_end - q_start): cubic
Hermite interpolation reproduces linear data exactly.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, cast, runtime_checkable

import numpy as np

from planner.exceptions import PathError
from planner.types import FloatArray

__all__ = ["HermitePath", "PathLike", "hermite_basis"]


@runtime_checkable
class PathLike(Protocol):
    """A geometric joint path on s in [0, 1]."""

    @property
    def dof(self) -> int:
        """Number of joints."""
        ...

    def __call__(self, s: FloatArray | float, order: int = 0) -> FloatArray:
        """Evaluate q(s) (order 0), q'(s) (1) or q''(s) (2); shape (len(s), dof) or (dof,)."""
        ...


def hermite_basis(t: FloatArray, order: int) -> FloatArray:
    """Cubic Hermite basis (h00, h10, h01, h11) or its derivatives at local t in [0, 1].

    Returns
    -------
    (len(t), 4) array.
    """
    t = np.asarray(t, dtype=float)
    t2 = t * t
    if order == 0:
        cols = (2 * t2 * t - 3 * t2 + 1, t2 * t - 2 * t2 + t, -2 * t2 * t + 3 * t2, t2 * t - t2)
    elif order == 1:
        cols = (6 * t2 - 6 * t, 3 * t2 - 4 * t + 1, -6 * t2 + 6 * t, 3 * t2 - 2 * t)
    elif order == 2:
        cols = (12 * t - 6, 6 * t - 4, -12 * t + 6, 6 * t - 2)
    else:
        raise PathError(f"order must be 0, 1 or 2, got {order!r}", field="order", value=order)
    return np.stack(cols, axis=-1)


def _as_vector(x: FloatArray, name: str, n: int | None = None) -> FloatArray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim != 1 or (n is not None and arr.shape[0] != n):
        want = f"({n},)" if n is not None else "a vector"
        raise PathError(f"{name}: expected shape {want}, got {arr.shape}", field=name)
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        i = int(bad[0])
        raise PathError(
            f"{name}[{i}] is not finite: {arr[i]!r}",
            field=f"{name}[{i}]",
            index=i,
            value=float(arr[i]),
        )
    return arr


@dataclass(frozen=True, eq=False)
class HermitePath:
    """Cubic Hermite joint path through K via points (see the module docstring).

    Parameters
    ----------
    q_start, q_end
        (n,) end configurations, rad or m.
    offsets
        (K, n) via-point offsets from the straight line; default zeros with K = ``n_via``.
    tangent_offsets
        (K + 2, n) knot tangent deviations from the chord; default zeros.
    n_via
        K, used only when ``offsets`` is not given.
    """

    q_start: FloatArray
    q_end: FloatArray
    offsets: FloatArray | None = None
    tangent_offsets: FloatArray | None = None
    n_via: int = 0
    _points: FloatArray = field(init=False, repr=False)
    _tangents: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        qa = _as_vector(self.q_start, "q_start")
        qb = _as_vector(self.q_end, "q_end", qa.shape[0])
        n = qa.shape[0]
        k = self.n_via
        if self.offsets is not None:
            off = np.asarray(self.offsets, dtype=float)
            if off.ndim != 2 or off.shape[1] != n:
                raise PathError(
                    f"offsets: expected shape (K, {n}), got {off.shape}", field="offsets"
                )
            k = off.shape[0]
        else:
            if not isinstance(k, int) or k < 0:
                raise PathError(f"n_via must be an integer >= 0, got {k!r}", field="n_via")
            off = np.zeros((k, n))
        if self.tangent_offsets is not None:
            tan = np.asarray(self.tangent_offsets, dtype=float)
            if tan.shape != (k + 2, n):
                raise PathError(
                    f"tangent_offsets: expected shape ({k + 2}, {n}), got {tan.shape}",
                    field="tangent_offsets",
                )
        else:
            tan = np.zeros((k + 2, n))
        if not (np.all(np.isfinite(off)) and np.all(np.isfinite(tan))):
            raise PathError("path parameters must be finite", field="params")
        chord = qb - qa
        frac = np.arange(1, k + 1)[:, None] / (k + 1)
        points = np.vstack([qa, qa + frac * chord + off, qb])
        tangents = chord + tan
        for name, val in (
            ("q_start", qa),
            ("q_end", qb),
            ("offsets", off),
            ("tangent_offsets", tan),
            ("n_via", k),
            ("_points", points),
            ("_tangents", tangents),
        ):
            object.__setattr__(self, name, val)

    @property
    def _off(self) -> FloatArray:
        return cast(FloatArray, self.offsets)

    @property
    def _tan(self) -> FloatArray:
        return cast(FloatArray, self.tangent_offsets)

    # -- construction -----------------------------------------------------------------------

    @classmethod
    def from_vector(
        cls,
        q_start: FloatArray,
        q_end: FloatArray,
        x: FloatArray,
        n_via: int,
        *,
        free_tangents: bool = True,
    ) -> HermitePath:
        """Build a path from a flat parameter vector (see :meth:`to_vector`)."""
        n = np.asarray(q_start).shape[0]
        x = np.asarray(x, dtype=float)
        n_off = n_via * n
        n_tan = (n_via + 2) * n if free_tangents else 0
        if x.shape != (n_off + n_tan,):
            raise PathError(
                f"parameter vector: expected {n_off + n_tan} values, got {x.shape}",
                field="params",
            )
        off = x[:n_off].reshape(n_via, n)
        if not free_tangents:
            return cls(q_start, q_end, offsets=off)
        return cls(q_start, q_end, offsets=off, tangent_offsets=x[n_off:].reshape(n_via + 2, n))

    def to_vector(self, *, free_tangents: bool = True) -> FloatArray:
        """Flat parameters: offsets (K n values) then, if free, tangent offsets ((K+2) n)."""
        parts = [self._off.ravel()]
        if free_tangents:
            parts.append(self._tan.ravel())
        return np.concatenate(parts)

    # -- geometry ---------------------------------------------------------------------------

    @property
    def dof(self) -> int:
        """Number of joints."""
        return int(self.q_start.shape[0])

    @property
    def n_segments(self) -> int:
        """K + 1 cubic segments."""
        return self.n_via + 1

    @property
    def knots(self) -> FloatArray:
        """(K + 2,) knot parameters s_k."""
        return np.linspace(0.0, 1.0, self.n_via + 2)

    @property
    def points(self) -> FloatArray:
        """(K + 2, n) path points at the knots."""
        return self._points

    @property
    def tangents(self) -> FloatArray:
        """(K + 2, n) dq/ds at the knots."""
        return self._tangents

    @property
    def path_interval(self) -> FloatArray:
        """[0, 1]."""
        return np.array([0.0, 1.0])

    def is_straight(self) -> bool:
        """True when every parameter is zero (the straight joint line)."""
        return not (np.any(self._off) or np.any(self._tan))

    def _segment_coefficients(self) -> FloatArray:
        """(K + 1, 4, n) Hermite control data [P_k, h M_k, P_k+1, h M_k+1] per segment."""
        h = 1.0 / self.n_segments
        P, M = self._points, self._tangents
        return np.stack([P[:-1], h * M[:-1], P[1:], h * M[1:]], axis=1)

    def __call__(self, s: FloatArray | float, order: int = 0) -> FloatArray:
        """Evaluate q(s), q'(s) or q''(s); s outside [0, 1] is clipped.

        At an interior knot, q'' is taken from the segment that starts there.
        """
        scalar = np.ndim(s) == 0
        ss = np.clip(np.atleast_1d(np.asarray(s, dtype=float)), 0.0, 1.0)
        nseg = self.n_segments
        idx = np.minimum((ss * nseg).astype(np.int64), nseg - 1)
        t = ss * nseg - idx
        basis = hermite_basis(t, order)  # (m, 4)
        coef = self._segment_coefficients()[idx]  # (m, 4, n)
        out = np.einsum("mk,mkn->mn", basis, coef) * float(nseg) ** order
        return np.asarray(out[0] if scalar else out, dtype=float)

    def eval(self, s: FloatArray | float) -> FloatArray:
        """q(s)."""
        return self(s, 0)

    def evald(self, s: FloatArray | float) -> FloatArray:
        """q'(s)."""
        return self(s, 1)

    def evaldd(self, s: FloatArray | float) -> FloatArray:
        """q''(s)."""
        return self(s, 2)

    def sample_segments(self, per_segment: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """q, q', q'' on a uniform grid of ``per_segment`` intervals in each segment.

        Both ends of every segment are included, so interior knots appear twice: once as the end
        of the segment before (left limits of q'') and once as the start of the next.

        Returns
        -------
        q, dq, ddq
            (K + 1, per_segment + 1, n) each.
        """
        t = np.linspace(0.0, 1.0, per_segment + 1)
        coef = self._segment_coefficients()
        nseg = float(self.n_segments)
        out = []
        for order in (0, 1, 2):
            basis = hermite_basis(t, order)
            out.append(np.einsum("tk,skn->stn", basis, coef) * nseg**order)
        return out[0], out[1], out[2]

    def position_bounds(self) -> tuple[FloatArray, FloatArray]:
        """Exact minimum and maximum of each joint over the whole path.

        Each segment's cubic is minimized and maximized analytically (roots of its derivative).

        Returns
        -------
        (n,) minima and (n,) maxima, rad or m.
        """
        coef = self._segment_coefficients()  # (S, 4, n)
        # Power basis q(t) = c0 + c1 t + c2 t^2 + c3 t^3 from Hermite data.
        p0, m0, p1, m1 = coef[:, 0], coef[:, 1], coef[:, 2], coef[:, 3]
        c1 = m0
        c2 = -3 * p0 - 2 * m0 + 3 * p1 - m1
        c3 = 2 * p0 + m0 - 2 * p1 + m1
        lo = np.minimum(p0.min(axis=0), p1.min(axis=0))
        hi = np.maximum(p0.max(axis=0), p1.max(axis=0))
        # Roots of c1 + 2 c2 t + 3 c3 t^2 in (0, 1).
        A, B, C = 3 * c3, 2 * c2, c1
        with np.errstate(divide="ignore", invalid="ignore"):
            disc = B * B - 4 * A * C
            sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
            quad = np.abs(A) > 1e-14
            r1 = np.where(quad, (-B + sq) / (2 * A), np.where(np.abs(B) > 0, -C / B, np.nan))
            r2 = np.where(quad, (-B - sq) / (2 * A), np.nan)
        for r in (r1, r2):
            ok = (r > 0) & (r < 1)
            rt = np.where(ok, r, 0.0)
            val = p0 + c1 * rt + c2 * rt**2 + c3 * rt**3
            lo = np.minimum(lo, np.where(ok, val, np.inf).min(axis=0))
            hi = np.maximum(hi, np.where(ok, val, -np.inf).max(axis=0))
        return lo, hi

    def reversed(self) -> HermitePath:
        """The same geometric path traversed from q_end to q_start (s -> 1 - s)."""
        return HermitePath(
            self.q_end,
            self.q_start,
            offsets=self._off[::-1].copy(),
            tangent_offsets=-self._tan[::-1].copy(),
        )

    def length(self, samples: int = 64) -> float:
        """Approximate Euclidean joint-space arc length."""
        q = self(np.linspace(0.0, 1.0, samples * self.n_segments + 1))
        return float(np.sum(np.linalg.norm(np.diff(q, axis=0), axis=1)))
