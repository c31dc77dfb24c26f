"""Tests of the cubic Hermite transfer path."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from planner import HermitePath, PathError


def _random_path(rng: np.random.Generator, k: int = 3, n: int = 3) -> HermitePath:
    qa, qb = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    return HermitePath(
        qa, qb, offsets=rng.normal(0, 0.1, (k, n)), tangent_offsets=rng.normal(0, 0.3, (k + 2, n))
    )


def test_zero_parameters_are_the_straight_line(rng: np.random.Generator) -> None:
    """All-zero parameters give q(s) = qa + s (qb - qa) exactly, q' = chord, q'' = 0."""
    qa, qb = rng.uniform(-2, 2, 3), rng.uniform(-2, 2, 3)
    s = np.linspace(0, 1, 101)
    for k in (0, 1, 3, 5):
        path = HermitePath(qa, qb, n_via=k)
        assert path.is_straight()
        assert_allclose(path(s), qa + s[:, None] * (qb - qa), atol=1e-14)
        assert_allclose(path(s, 1), np.tile(qb - qa, (101, 1)), atol=1e-13)
        assert_allclose(path(s, 2), 0.0, atol=1e-12)


def test_interpolates_knots_and_tangents(rng: np.random.Generator) -> None:
    """The path passes through its knot points with its knot tangents."""
    path = _random_path(rng)
    assert_allclose(path(path.knots), path.points, atol=1e-14)
    # Tangents from the segment that starts at each knot (the last from the end).
    assert_allclose(path(path.knots, 1), path.tangents, atol=1e-12)
    assert_allclose(path(0.0), path.q_start)
    assert_allclose(path(1.0), path.q_end)


def test_derivatives_match_finite_differences(rng: np.random.Generator) -> None:
    """q' and q'' agree with central differences away from the knots (rtol 1e-6)."""
    path = _random_path(rng)
    s = np.linspace(0.01, 0.99, 37)
    s = s[np.min(np.abs(s[:, None] - path.knots[None, :]), axis=1) > 1e-3]
    h = 1e-5
    fd1 = (path(s + h) - path(s - h)) / (2 * h)
    fd2 = (path(s + h) - 2 * path(s) + path(s - h)) / h**2
    assert_allclose(path(s, 1), fd1, rtol=1e-6, atol=1e-6)
    assert_allclose(path(s, 2), fd2, rtol=1e-4, atol=1e-3)


def test_sample_segments_matches_call(rng: np.random.Generator) -> None:
    """Segment sampling equals pointwise evaluation, with left limits of q'' at knot ends."""
    path = _random_path(rng, k=2)
    q, dq, ddq = path.sample_segments(10)
    s = np.linspace(0, 1, 31)
    assert_allclose(q[:, :-1].reshape(-1, 3), path(s[:-1]), atol=1e-13)
    assert_allclose(dq[:, :-1].reshape(-1, 3), path(s[:-1], 1), atol=1e-12)
    assert_allclose(ddq[:, :-1].reshape(-1, 3), path(s[:-1], 2), atol=1e-10)
    # The end of segment 0 is the left limit at knot 1/3: continuous q, q'; q'' from segment 0.
    s_left = 1 / 3 - 1e-9
    assert_allclose(ddq[0, -1], path(s_left, 2), rtol=1e-6, atol=1e-6)


def test_reversed_path_is_the_same_curve(rng: np.random.Generator) -> None:
    """reversed() traverses the same points backwards: r(s) = p(1 - s), r'(s) = -p'(1 - s)."""
    path = _random_path(rng)
    rev = path.reversed()
    s = np.linspace(0, 1, 57)
    assert_allclose(rev(s), path(1 - s), atol=1e-13)
    inner = s[(s > 0.01) & (s < 0.99)]
    assert_allclose(rev(inner, 1), -path(1 - inner, 1), atol=1e-11)
    assert_allclose(rev.reversed().to_vector(), path.to_vector())


def test_position_bounds_are_exact(rng: np.random.Generator) -> None:
    """The analytic extrema bound a dense sampling and are attained to 1e-6."""
    for _ in range(5):
        path = _random_path(rng)
        lo, hi = path.position_bounds()
        q = path(np.linspace(0, 1, 200_001))
        assert np.all(q.min(axis=0) >= lo - 1e-12)
        assert np.all(q.max(axis=0) <= hi + 1e-12)
        assert_allclose(q.min(axis=0), lo, atol=1e-6)
        assert_allclose(q.max(axis=0), hi, atol=1e-6)


def test_vector_round_trip(rng: np.random.Generator) -> None:
    """from_vector(to_vector()) rebuilds the same path."""
    path = _random_path(rng, k=2)
    again = HermitePath.from_vector(path.q_start, path.q_end, path.to_vector(), 2)
    assert_allclose(again.points, path.points)
    assert_allclose(again.tangents, path.tangents)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"q_start": [0.0, np.nan], "q_end": [0.0, 1.0]}, "q_start[1]"),
        ({"q_start": [0.0, 1.0], "q_end": [0.0]}, "q_end"),
        ({"q_start": [0.0], "q_end": [1.0], "offsets": np.zeros((2, 3))}, "offsets"),
        (
            {"q_start": [0.0], "q_end": [1.0], "n_via": 1, "tangent_offsets": np.zeros((2, 1))},
            "tangent_offsets",
        ),
    ],
)
def test_bad_paths_raise_path_error(kwargs: dict[str, object], field: str) -> None:
    """Malformed endpoints or parameters raise PathError naming the field."""
    with pytest.raises(PathError) as err:
        HermitePath(**kwargs)  # type: ignore[arg-type]
    assert err.value.field == field
    assert field.split("[")[0] in str(err.value)
