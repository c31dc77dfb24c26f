"""Order constraints (precedence, contiguous groups, group order) in every sequencer.

Held-Karp is compared with brute force exactly; the GA and the GTSP with the exact optimum on
seeded random instances (the rates they must reach are stated in each test); every order any
of them returns is checked against the constraints.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from planner.exceptions import SequencingError
from planner.sequencing.constraints import OrderConstraints, Violation
from planner.sequencing.exact import brute_force, feasible_rows, held_karp, order_cost
from planner.sequencing.gtsp import GTSPParams, exhaustive_gtsp, solve_gtsp
from planner.sequencing.sequencer import GAParams, solve_sequence

FAST = GAParams(population_size=8, no_improvement_generations=15, ils_iterations=20)


def _robot_like(rng: np.random.Generator, n: int) -> np.ndarray:
    pts = rng.uniform(0.0, 1.0, size=(n, 3))
    d = np.linalg.norm(pts[:, None] - pts[None, :], axis=2)
    return 0.3 + 0.5 * np.sqrt(d) + 0.1 * np.maximum(0.0, pts[None, :, 2] - pts[:, None, 2])


def _random_constraints(
    rng: np.random.Generator, n: int, start: int, pairs: int | None = None
) -> OrderConstraints:
    """Random precedences (0..n-1 pairs), 0..2 groups of 2..3 nodes, maybe a group order;
    drawn again until consistent and allowing ``start`` first."""
    while True:
        count = int(rng.integers(0, n)) if pairs is None else pairs
        before = [tuple(int(x) for x in rng.choice(n, 2, replace=False)) for _ in range(count)]
        perm = rng.permutation(n).tolist()
        groups: list[tuple[int, ...]] = []
        k = 0
        for _ in range(int(rng.integers(0, 3))):
            size = int(rng.integers(2, 4))
            if k + size > n:
                break
            groups.append(tuple(perm[k : k + size]))
            k += size
        order = [(0, 1)] if len(groups) == 2 and rng.random() < 0.5 else []
        try:
            cons = OrderConstraints(n, before=before, groups=groups, group_order=order)  # type: ignore[arg-type]
            cons.check_start(start)
        except SequencingError:
            continue
        return cons


# ---------------------------------------------------------------------------------------------
# The constraint set: validation and helpers


def test_closure_is_transitive_and_lifted_over_groups() -> None:
    """1 < 2 < 3 and the group {3, 4}: 1 and 2 precede 4 too (the group is contiguous)."""
    cons = OrderConstraints(6, before=((1, 2), (2, 3)), groups=((3, 4),))
    closure = cons.closure()
    assert cons.predecessors(3) == (1, 2) and cons.predecessors(4) == (1, 2)
    assert closure[1, 3] and closure[1, 4] and closure[2, 4] and not closure[3, 4]
    assert cons.predecessors(0) == () and not cons.is_empty


def test_inputs_are_normalized() -> None:
    """Lists and numpy integers become tuples of int."""
    cons = OrderConstraints(np.int64(4), before=[[np.int64(1), 2]], groups=[[2, 3]])  # type: ignore[arg-type, list-item]
    assert cons == OrderConstraints(4, before=((1, 2),), groups=((2, 3),))
    assert OrderConstraints(3, groups=((1,),)).is_empty


@pytest.mark.parametrize(
    ("kwargs", "field", "value"),
    [
        ({"before": ((1, 2), (2, 3), (3, 1))}, "before", [1, 2, 3, 1]),
        ({"before": ((2, 2),)}, "before[0]", [2, 2]),
        ({"before": ((0, 1), (1, 9))}, "before[1]", 9),
        ({"before": ((0, 1, 2),)}, "before[0]", (0, 1, 2)),
        ({"groups": ((1, 2), (2, 3))}, "groups[1]", 2),
        ({"groups": ((1, 1),)}, "groups[0]", 1),
        ({"groups": ((),)}, "groups[0]", []),
        ({"groups": ((1, 7),)}, "groups[0]", 7),
        ({"groups": ((1,), (2,)), "group_order": ((0, 2),)}, "group_order[0]", 2),
        ({"groups": ((1,), (2,)), "group_order": ((0, 1), (1, 0))}, "group_order", [0, 1, 0]),
        # Only contiguity makes these contradict: 1 < 3 < 2 with {1, 2} contiguous.
        ({"before": ((1, 3), (3, 2)), "groups": ((1, 2),)}, "groups", [1, 2, 3]),
        # Group 0 before group 1, but a node of group 1 before one of group 0.
        (
            {"before": ((3, 1),), "groups": ((1, 2), (3, 4)), "group_order": ((0, 1),)},
            "groups",
            [1, 2, 3, 4],
        ),
    ],
)
def test_bad_constraints_name_field_and_nodes(kwargs: dict, field: str, value: object) -> None:
    """Each malformed or contradictory set raises SequencingError naming the field and nodes."""
    with pytest.raises(SequencingError) as info:
        OrderConstraints(6, **kwargs)
    assert info.value.field == field
    assert info.value.value == value
    assert field.split("[")[0] in str(info.value)


def test_start_that_cannot_be_first_is_named() -> None:
    """A start with predecessors (directly, or into its group) raises, naming them, in every
    solver."""
    cons = OrderConstraints(7, before=((1, 2),), groups=((2, 3),))
    with pytest.raises(SequencingError) as info:
        cons.check_start(3)
    assert info.value.field == "start" and info.value.value == [1]
    assert "groups[0]" in str(info.value)
    cost = np.ones((7, 7))
    for solve in (
        lambda: solve_sequence(cost, start=3, constraints=cons),
        lambda: solve_sequence(cost, start=3, constraints=cons, exact_max_n=0),
        lambda: held_karp(cost, start=3, constraints=cons),
        lambda: brute_force(cost, start=3, constraints=cons),
        lambda: solve_gtsp(cost, np.arange(7), start_cluster=3, closed=False, constraints=cons),
    ):
        with pytest.raises(SequencingError, match="start node 3") as info:
            solve()
        assert info.value.field == "start" and info.value.value == [1]


def test_constraints_over_another_size_raise() -> None:
    """Constraints must be over the matrix's nodes (the GTSP: over its clusters)."""
    cons = OrderConstraints(5, before=((1, 2),))
    with pytest.raises(SequencingError) as info:
        solve_sequence(np.ones((6, 6)), constraints=cons)
    assert info.value.field == "constraints.n" and info.value.value == 5
    with pytest.raises(SequencingError, match="constraints"):
        solve_sequence(np.ones((5, 5)), constraints=((1, 2),))  # type: ignore[arg-type]
    with pytest.raises(SequencingError, match="over 5 nodes"):
        solve_gtsp(np.ones((6, 6)), np.arange(6), start_cluster=0, closed=False, constraints=cons)
    solve_gtsp(np.ones((6, 6)), [0, 0, 1, 2, 3, 4], start_cluster=0, closed=False, constraints=cons)


def test_violations_and_feasibility() -> None:
    """violations lists each broken entry; is_feasible is its emptiness."""
    cons = OrderConstraints(
        6, before=((1, 2), (4, 5)), groups=((2, 3), (4, 5)), group_order=((1, 0),)
    )
    assert cons.is_feasible((0, 4, 5, 1, 2, 3))
    got = cons.violations((0, 2, 1, 4, 3, 5))
    assert got == (
        Violation("before", 0, (1, 2)),
        Violation("groups", 0, (2, 3)),
        Violation("groups", 1, (4, 5)),
        Violation("group_order", 0, (1, 0)),
    )
    assert str(got[0]) == "before[0]: node 1 must come before 2"
    with pytest.raises(SequencingError, match="permutation"):
        cons.violations((0, 1, 2))


def test_repair_is_feasible_close_and_identity_on_feasible(rng: np.random.Generator) -> None:
    """Repair gives a feasible order starting where the input does, returns a feasible order
    unchanged, and keeps the relative order of unconstrained nodes."""
    for _ in range(200):
        n = int(rng.integers(2, 12))
        cons = _random_constraints(rng, n, 0)
        perm = np.concatenate([[0], 1 + rng.permutation(n - 1)])
        fixed = cons.repair(perm)
        assert fixed[0] == 0 and sorted(fixed.tolist()) == list(range(n))
        assert cons.is_feasible(fixed)
        assert np.array_equal(cons.repair(fixed), fixed)
    free = OrderConstraints(8, before=((5, 2),))
    assert free.repair((0, 1, 2, 3, 4, 5, 6, 7)).tolist() == [0, 1, 3, 4, 5, 2, 6, 7]


def test_nearest_neighbour_is_feasible_and_greedy(rng: np.random.Generator) -> None:
    """The constrained nearest neighbour is feasible; unconstrained it is the plain greedy."""
    cost = _robot_like(rng, 30)
    for _ in range(20):
        cons = _random_constraints(rng, 30, 4, pairs=15)
        order = cons.nearest_neighbour(cost, 4)
        assert order[0] == 4 and cons.is_feasible(order)
    order = OrderConstraints(30).nearest_neighbour(cost, 0)
    for k in range(1, 30):
        rest = [x for x in range(30) if x not in order[:k]]
        assert order[k] == rest[int(np.argmin(cost[order[k - 1], rest]))]


def test_relabel_maps_the_constraints() -> None:
    """relabel(labels): new node k is old node labels[k]; feasibility maps along."""
    cons = OrderConstraints(5, before=((1, 3),), groups=((2, 4),))
    labels = [0, 3, 1, 4, 2]
    new = cons.relabel(labels)
    assert new.before == ((2, 1),) and new.groups == ((4, 3),)
    for perm in itertools.permutations(range(1, 5)):
        order = (0, *perm)
        assert new.is_feasible(order) == cons.is_feasible([labels[k] for k in order])


def test_feasible_rows_agrees_with_is_feasible(rng: np.random.Generator) -> None:
    """The vectorized check of the exhaustive searches is is_feasible on every permutation."""
    for _ in range(10):
        cons = _random_constraints(rng, 6, 0)
        orders = np.array([(0, *p) for p in itertools.permutations(range(1, 6))])
        want = [cons.is_feasible(o) for o in orders]
        assert feasible_rows(cons, orders).tolist() == want


# ---------------------------------------------------------------------------------------------
# Exact and heuristic solvers


@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("n", [6, 7, 8, 9])
def test_held_karp_equals_brute_force(rng: np.random.Generator, n: int, closed: bool) -> None:
    """With random precedences and groups, Held-Karp's cost equals brute force's (1e-12
    relative) and its order is feasible."""
    for _ in range(4 if n < 9 else 2):
        start = int(rng.integers(n))
        cons = _random_constraints(rng, n, start)
        cost = rng.uniform(0.1, 2.0, size=(n, n))
        order, total = held_karp(cost, start=start, closed=closed, constraints=cons)
        bf_order, bf_total = brute_force(cost, start=start, closed=closed, constraints=cons)
        assert order[0] == start and cons.is_feasible(order) and cons.is_feasible(bf_order)
        assert_allclose(total, bf_total, rtol=1e-12)
        assert_allclose(total, order_cost(cost, order, closed=closed), rtol=1e-12)


def test_constraints_change_the_optimum() -> None:
    """A chain 0 -> 1 -> 2 -> 3 cheap one way; 2 before 1 forces a dearer order."""
    cost = np.full((4, 4), 5.0)
    for a, b in ((0, 1), (1, 2), (2, 3)):
        cost[a, b] = 1.0
    cons = OrderConstraints(4, before=((2, 1),))
    assert held_karp(cost) == ((0, 1, 2, 3), 3.0)
    order, total = held_karp(cost, constraints=cons)
    assert cons.is_feasible(order) and total == min(
        order_cost(cost, (0, *p), closed=False)
        for p in itertools.permutations((1, 2, 3))
        if cons.is_feasible((0, *p))
    )
    assert solve_sequence(cost, constraints=cons).order == order


def test_ga_finds_the_constrained_optimum() -> None:
    """The GA (forced, FAST settings) on 96 seeded instances of n = 6..9, open and closed:
    always feasible, and Held-Karp's optimum (1e-9 relative) on at least 90 (94 %; it found
    95 when written)."""
    rng = np.random.default_rng(3)
    hits = 0
    for k in range(96):
        n = 6 + k % 4
        closed = bool(k % 2)
        start = int(rng.integers(n))
        cons = _random_constraints(rng, n, start)
        cost = _robot_like(rng, n)
        res = solve_sequence(
            cost, start=start, closed=closed, exact_max_n=0, params=FAST, constraints=cons
        )
        assert res.method == "memetic-ga" and res.order[0] == start
        assert cons.is_feasible(res.order)
        _, best = held_karp(cost, start=start, closed=closed, constraints=cons)
        assert res.cost_s >= best * (1 - 1e-12)
        hits += res.cost_s <= best * (1 + 1e-9)
    assert hits >= 90


@pytest.mark.parametrize("closed", [False, True])
def test_ga_stays_feasible_on_larger_instances(rng: np.random.Generator, closed: bool) -> None:
    """At n = 60 with dense precedences and groups, cold and warm (an infeasible warm order is
    repaired; both warm searches), every GA order is feasible."""
    n = 60
    cost = _robot_like(rng, n)
    perm = 1 + rng.permutation(n - 1)
    groups = [tuple(int(x) for x in perm[5 * g : 5 * g + 5]) for g in range(5)]
    grouped = set(perm[:25].tolist())
    free = [int(x) for x in perm[25:]]
    before = [(free[k], int(j)) for k in range(4) for j in rng.choice(perm, 6, replace=False)]
    before = [(a, b) for a, b in before if a != b and b not in free[:4]]
    cons = OrderConstraints(n, before=before, groups=groups, group_order=((0, 1), (1, 2)))
    assert grouped
    res = solve_sequence(cost, closed=closed, params=FAST, constraints=cons)
    assert cons.is_feasible(res.order)
    free_res = solve_sequence(cost, closed=closed, params=FAST)
    assert res.cost_s >= free_res.cost_s * (1 - 1e-3)  # constraints cost time (GA noise aside)
    for search in ("ga", "ils"):
        warm = solve_sequence(
            cost,
            closed=closed,
            params=GAParams(
                population_size=8,
                no_improvement_generations=5,
                ils_iterations=20,
                warm_search=search,
            ),
            initial=free_res.order,  # infeasible: repaired first
            constraints=cons,
        )
        assert cons.is_feasible(warm.order)


def test_no_constraints_is_unchanged(rng: np.random.Generator) -> None:
    """constraints=None and a set that constrains nothing give identical results."""
    cost = _robot_like(rng, 25)
    for closed in (False, True):
        a = solve_sequence(cost, start=3, closed=closed, params=FAST)
        b = solve_sequence(
            cost, start=3, closed=closed, params=FAST, constraints=OrderConstraints(25)
        )
        assert a.order == b.order and a.cost_s == b.cost_s and a.history == b.history


# ---------------------------------------------------------------------------------------------
# The generalized TSP: constraints over the clusters


def _clustered(seed: int, m: int, kmax: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    k = rng.integers(1, kmax + 1, size=m)
    cl = np.repeat(np.arange(m), k)
    pts = np.repeat(rng.random((m, 3)), k, axis=0) + 0.3 * rng.random((len(cl), 3))
    cost = np.linalg.norm(pts[:, None] - pts[None], axis=-1) * (
        1 + 0.3 * rng.random((len(cl),) * 2)
    )
    return cost, cl


def _gtsp_brute(cost: np.ndarray, cl: np.ndarray, closed: bool, cons: OrderConstraints) -> float:
    """Every feasible cluster order and every choice of candidates."""
    m = int(cl.max()) + 1
    groups = [np.flatnonzero(cl == c) for c in range(m)]
    best = math.inf
    for perm in itertools.permutations(range(1, m)):
        order = (0, *perm)
        if not cons.is_feasible(order):
            continue
        for pick in itertools.product(*(groups[c] for c in order)):
            t = sum(cost[a, b] for a, b in itertools.pairwise(pick))
            if closed:
                t += cost[pick[-1], pick[0]]
            best = min(best, t)
    return best


@pytest.mark.parametrize("closed", [False, True])
def test_gtsp_exhaustive_equals_brute_force(closed: bool) -> None:
    """On 5..6 clusters of 1..3 candidates, the exhaustive GTSP with constraints equals the
    brute force over feasible orders and choices."""
    rng = np.random.default_rng(11)
    for seed in range(6):
        m = 5 + seed % 2
        cost, cl = _clustered(seed, m, 3)
        cons = _random_constraints(rng, m, 0)
        nodes, total = exhaustive_gtsp(cost, cl, 0, closed, None, cons)
        assert cons.is_feasible(cl[nodes])
        assert total == pytest.approx(_gtsp_brute(cost, cl, closed, cons), rel=1e-12)


def test_gtsp_alternating_finds_the_constrained_optimum() -> None:
    """The alternating GTSP (exhaustive off) on 24 seeded instances of 5..7 clusters: always
    feasible, and the exhaustive optimum (1e-9 relative) on at least 22 (it found 24 when
    written)."""
    rng = np.random.default_rng(5)
    hits = 0
    for seed in range(24):
        m = 5 + seed % 3
        closed = bool(seed % 2)
        cost, cl = _clustered(100 + seed, m, 3)
        cons = _random_constraints(rng, m, 0)
        _, best = exhaustive_gtsp(cost, cl, 0, closed, None, cons)
        res = solve_gtsp(
            cost,
            cl,
            start_cluster=0,
            closed=closed,
            gtsp=GTSPParams(exhaustive=False),
            params=FAST,
            constraints=cons,
        )
        assert cons.is_feasible(cl[list(res.order)])
        hits += res.cost_s <= best * (1 + 1e-9)
    assert hits >= 22


def test_gtsp_larger_instance_is_feasible_and_warm() -> None:
    """40 clusters of 1..4 candidates: the cold and the warm solve (from an infeasible
    order) honour the constraints."""
    cost, cl = _clustered(7, 40, 4)
    cons = OrderConstraints(
        40,
        before=((1, 5), (1, 9), (2, 30), (12, 11)),
        groups=((3, 4, 5, 6), (10, 20, 30)),
        group_order=((0, 1),),
    )
    for closed in (False, True):
        free = solve_gtsp(cost, cl, start_cluster=0, closed=closed, params=FAST)
        res = solve_gtsp(cost, cl, start_cluster=0, closed=closed, params=FAST, constraints=cons)
        assert cons.is_feasible(cl[list(res.order)]) and res.cost_s >= free.cost_s * 0.999
        warm = solve_gtsp(
            cost,
            cl,
            start_cluster=0,
            closed=closed,
            params=FAST,
            constraints=cons,
            initial=free.order,
        )
        assert cons.is_feasible(cl[list(warm.order)])


def test_constrained_local_search_keeps_feasibility(rng: np.random.Generator) -> None:
    """The compiled local search from a feasible tour (start at position 0) keeps it feasible
    with the start first, reports its exact length, and with complete candidate lists leaves
    no feasible improving segment exchange (brute-force check)."""
    from planner.sequencing.sequencer import _kernels, _neighbour_lists

    kernels = _kernels()
    for trial in range(60):
        n = int(rng.integers(4, 14))
        cost = _robot_like(rng, n) if trial % 2 else rng.uniform(size=(n, n))
        np.fill_diagonal(cost, 0.0)
        ranked = cost.copy()
        np.fill_diagonal(ranked, np.inf)
        neigh = _neighbour_lists(ranked, n - 1)
        start = int(rng.integers(n))
        cons = _random_constraints(rng, n, start)
        perm = [start, *rng.permutation([x for x in range(n) if x != start]).tolist()]
        tour = cons.repair(perm)
        before = order_cost(cost, tour, closed=True)
        prec, gid = cons.kernel_arrays()
        if cons.is_empty:
            gid = np.full(n, -1, dtype=np.int64)  # still the constrained path
        after = kernels.local_search(cost, neigh, tour, 1e-12, prec, gid)
        assert tour[0] == start and cons.is_feasible(tour)
        assert_allclose(after, order_cost(cost, tour, closed=True), rtol=1e-9)
        assert after <= before + 1e-12
        for i, j, k in itertools.combinations(range(1, n + 1), 3):
            moved = np.concatenate([tour[:i], tour[j:k], tour[i:j], tour[k:]])
            if cons.is_feasible(moved):
                assert order_cost(cost, moved, closed=True) >= after - 1e-9
