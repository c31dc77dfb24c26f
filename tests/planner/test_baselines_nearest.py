"""The OLP baseline's configurations (:func:`planner.baselines.nearest_configurations`): along
the tool-path order, each point's candidate nearest the one before in joint distance."""

from __future__ import annotations

import numpy as np

from planner.baselines import nearest_configurations
from planner.nodes import Nodes
from planner.sequencing.sequencer import SequenceResult

V = np.array([1.0, 2.0])


def _nodes() -> Nodes:
    # The start (cluster 0), then three points with two candidates each: the fixed choice
    # (the first of each) alternates between branches, the nearest choice follows one.
    q = np.array(
        [
            [0.0, 0.0],  # start
            [3.0, 0.0], [0.2, 0.1],  # p1: the far branch first
            [0.3, 0.3], [3.1, 0.2],  # p2
            [2.9, 0.4], [0.5, 0.4],  # p3: the far one and the near one
        ]
    )  # fmt: skip
    clusters = np.array([0, 1, 1, 2, 2, 3, 3])
    return Nodes(
        ids=tuple(f"n{k}" for k in range(len(q))),
        q=q,
        positions=np.zeros((len(q), 3)),
        start=0,
        ik=(),
        clusters=clusters,
        cluster_ids=("start", "p1", "p2", "p3"),
        fixed=np.array([0, 1, 3, 5]),
    )


def _seq(order: tuple[int, ...]) -> SequenceResult:
    return SequenceResult(order=order, cost_s=0.0, method="held-karp", optimal=True)


def test_each_point_takes_its_candidate_nearest_the_one_before() -> None:
    nodes = _nodes()
    out = nearest_configurations(nodes, _seq((0, 1, 3, 5)), -V, V)
    assert out.order == (0, 2, 3, 6)
    # The order of the points is kept, whichever candidates it came with.
    back = nearest_configurations(nodes, _seq((0, 5, 4, 1)), -V, V)
    assert [nodes.cluster_of(v) for v in back.order] == [0, 3, 2, 1]
    assert back.order == (0, 6, 3, 2)


def test_joint_distance_is_the_slowest_joints_time() -> None:
    nodes = _nodes()
    slow = np.array([10.0, 0.1])  # joint 1 is slow: the far branch of joint 0 is near in time
    out = nearest_configurations(nodes, _seq((0, 1, 3, 5)), -slow, slow)
    assert out.order == (0, 1, 4, 5)  # at p3 both take 2 s: the lower index
    # A tie goes to the lower node index.
    tie = Nodes(
        ids=("s", "a", "b"),
        q=np.array([[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0]]),
        positions=np.zeros((3, 3)),
        start=0,
        ik=(),
        clusters=np.array([0, 1, 1]),
        cluster_ids=("start", "p"),
        fixed=np.array([0, 2]),
    )
    assert nearest_configurations(tie, _seq((0, 2)), -V, V).order == (0, 1)


def test_without_clusters_the_order_is_its_own_choice() -> None:
    nodes = Nodes(ids=("a", "b"), q=np.zeros((2, 2)), positions=np.zeros((2, 3)), start=0, ik=())
    seq = _seq((0, 1))
    assert nearest_configurations(nodes, seq, -V, V) is seq
