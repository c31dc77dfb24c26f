"""The fixed (one-per-point) choice when the collision filter drops it: the nearest kept
candidate on its own branch (another spin) first, and one branch elected for every point."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from planner.candidates import PointCandidates
from planner.collision import subset_candidates

POS = np.array([[0.5, 0.0, 0.2], [0.5, 0.1, 0.2], [0.5, 0.2, 0.2]])
V_MAX = np.array([1.0, 1.0, 1.0])


def _cands(branches: tuple[str, ...], q: list[list[float]], fixed: int = 0) -> PointCandidates:
    return PointCandidates(
        q=np.asarray(q, dtype=float),
        branch=branches,
        fixed=fixed,
        fallback=False,
        given=False,
        n_solutions=len(q),
        spin_deg=np.array([0.0, 120.0, 0.0, 240.0][: len(q)]),
    )


def test_a_dropped_choice_moves_to_its_own_branch_first() -> None:
    """The other branch is nearer in max |dq| (0.8 rad against 2.1), but the same branch at
    another spin is chosen; the choice is marked a fallback."""
    c = _cands(("front/elbow-up/wrist-noflip", "front/elbow-up/wrist-noflip",
                "front/elbow-down/wrist-noflip"),
               [[0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 2.1], [0, 0.8, -0.8, 0, 0, 0]])  # fmt: skip
    out = subset_candidates(c, np.array([1, 2]))
    assert out.fixed == 0 and out.branch[out.fixed] == c.branch[0]
    assert out.fallback is True
    assert out.spin_deg is not None and out.spin_deg[out.fixed] == 120.0


def test_without_its_branch_the_nearest_kept_one_is_chosen() -> None:
    c = _cands(("a", "b", "c"), [[0, 0, 0], [0, 1.5, 0], [0, 0.5, 0]])
    out = subset_candidates(c, np.array([1, 2]))
    assert out.fixed == 1 and out.branch[out.fixed] == "c" and out.fallback is True


def test_a_kept_choice_stays() -> None:
    c = _cands(("a", "a", "b"), [[0, 0, 0], [0, 1.5, 0], [0, 0.5, 0]], fixed=1)
    out = subset_candidates(c, np.array([0, 1]))
    assert out.fixed == 1 and out.fallback is False


def test_the_branch_clear_at_most_points_is_elected_for_all() -> None:
    """Branch A (the policy's) collides at two of three points, B is clear at all three and C
    at two: every point's fixed choice moves to B, its candidate at the original choice's spin
    (0 deg: the same tool pose, though the one at 120 deg is nearer in joint space); the ones
    that changed branch are fallbacks."""
    from planner.collision import _reelect_branch

    labels = ("A", "B", "B", "C")
    q = [[0, 0, 0], [0, 1.0, 0], [0, 1.2, 0], [0, 0.3, 0]]
    before = [_cands(labels, q) for _ in range(3)]
    after = [
        subset_candidates(before[0], np.array([0, 1, 2, 3])),  # A still clear here
        subset_candidates(before[1], np.array([1, 2, 3])),
        subset_candidates(before[2], np.array([2])),  # only the farther B
    ]
    assert after[1].branch[after[1].fixed] == "C"  # the nearest clear one
    out = _reelect_branch(before, after, set(), POS[: len(after)], V_MAX)
    assert [o.branch[o.fixed] for o in out] == ["B", "B", "B"]
    assert out[0].fixed == 2 and out[1].fixed == 1 and out[2].fixed == 0
    assert [o.spin_deg[o.fixed] for o in out] == [0.0, 0.0, 0.0]  # type: ignore[index]
    assert [o.fallback for o in out] == [True, True, True]


def test_without_its_spin_the_elected_branch_gives_the_nearest_spin() -> None:
    """On the elected branch the spin nearest the original one wins (350 deg is 10 deg from
    0, across the wrap), before the joint distance."""
    from planner.collision import _reelect_branch

    labels = ("A", "B", "B", "B")
    q = [[0, 0, 0], [0, 0.1, 0], [0, 2.0, 0], [0, 0.2, 0]]
    spins = np.array([0.0, 90.0, 350.0, 180.0])
    before = [replace(_cands(labels, q), spin_deg=spins) for _ in range(2)]
    after = [subset_candidates(b, np.array([1, 2, 3])) for b in before]
    out = _reelect_branch(before, after, set(), POS[: len(after)], V_MAX)
    assert [o.spin_deg[o.fixed] for o in out] == [350.0, 350.0]  # type: ignore[index]


def test_a_branch_clear_everywhere_keeps_the_policy_choices() -> None:
    from planner.collision import _reelect_branch

    labels = ("A", "B", "B")
    q = [[0, 0, 0], [0, 1.0, 0], [0, 1.2, 0]]
    before = [_cands(labels, q) for _ in range(2)]
    after = [subset_candidates(b, np.array([0, 2])) for b in before]
    out = _reelect_branch(before, after, set(), POS[: len(after)], V_MAX)
    assert [(o.fixed, o.fallback) for o in out] == [(0, False), (0, False)]


def test_a_tie_goes_to_the_smoothest_branch() -> None:
    """B and C are clear at every point and neither was the policy's: C, whose configurations
    change least from point to point (0.1 rad against 0.9), is elected."""
    from planner.collision import _reelect_branch

    labels = ("A", "B", "C")
    before = [
        _cands(labels, [[0, 0, 0], [0, 0.2 + 0.9 * k, 0], [0, 2.0 + 0.1 * k, 0]]) for k in range(3)
    ]
    after = [subset_candidates(b, np.array([1, 2])) for b in before]
    out = _reelect_branch(before, after, set(), POS, V_MAX)
    assert [o.branch[o.fixed] for o in out] == ["C", "C", "C"]
