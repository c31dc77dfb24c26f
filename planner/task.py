"""A whole task: from a robot and its drilling / spot-welding points to the minimum-cycle-time plan.

The task document (JSON; the CLI reads it from a file, the REST API takes it as a request body)::

    {
      "robot":  {"builtin": "arm3"}  or  {"urdf": "<robot ...>", "active_joints": [...],
                 "locked_joints": {"name": value}, "tool_frame": "...", "limits": {...}},
      "points": [{"id": "h1", "position": [x, y, z]},     # tool-frame origin, base frame, m
                 {"id": "h2", "q": [q1, q2, q3]}],        # a joint configuration, rad
      "start":  {"q": [...]} or {"point": "h1"} or null,  # default: the first point
      "return_to_start": false,                           # open path (default) or closed tour
      "dwell_s": 0.0,                                     # process time at each point, s
      "options": {"transfer": {...}, "sequencer": {...}, "ik": {...}, "output": {...}}
    }

:func:`plan` runs the stages — IK, the T_ij fill (over any executor), sequencing, baselines,
and the re-timed, verified legs — and returns a :class:`PlanResult` whose :meth:`~PlanResult.
as_dict` is the result document. Every leg of the plan is re-timed with toppra and verified
against the limits at a fine time step; the result says whether all passed.

The baselines show what the plan is worth: (a) *conventional* — the order of the shortest tool
path (a Euclidean TSP over the tool positions, same solver) with straight joint-line moves;
(b) *conventional_optimized* — that order with optimized transfers; (c) *minimum_time* — this
plan. Savings of (c) over (a) and (b) are in percent.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.exceptions import PlannerError, TaskError, TransferError
from planner.transfer import TransferParams
from planner.types import FloatArray

if TYPE_CHECKING:
    from planner.ik import IKParams
    from planner.matrix import PairOutcome, PairStore, TransferMatrix
    from planner.robot import Robot
    from planner.sequencer import GAParams, SequenceResult
    from planner.timing import Trajectory

__all__ = [
    "START_ID",
    "PlanOptions",
    "PlanResult",
    "Task",
    "TaskPoint",
    "leg_trajectory",
    "plan",
    "robot_from_spec",
]

logger = logging.getLogger(__name__)

START_ID = "start"
"""Node id of a start given as a joint configuration (no point may use it then)."""

MAX_ID_LENGTH = 128
_TASK_KEYS = {"robot", "points", "start", "return_to_start", "dwell_s", "options", "name"}
_ROBOT_KEYS = {"builtin", "urdf", "id", "name", "active_joints", "locked_joints", "tool_frame",
               "limits"}  # fmt: skip
_OPTION_KEYS = {"transfer", "sequencer", "ik", "output"}
_OUTPUT_KEYS = {"trajectories", "trajectory_dt_s", "usage_samples"}
STAGES = ("ik", "matrix", "sequencing", "baselines", "legs")
"""The stages of :func:`plan`, in order (reported to ``on_stage``)."""


# --------------------------------------------------------------------------------------------
# The task document


@dataclass(frozen=True, slots=True)
class TaskPoint:
    """One task point: a tool position (m) or a joint configuration (rad)."""

    id: str
    position: tuple[float, float, float] | None = None
    q: tuple[float, ...] | None = None


@dataclass(frozen=True, slots=True)
class PlanOptions:
    """Everything in a task's ``options``, with defaults.

    Attributes
    ----------
    transfer
        Settings of every transfer (``options.transfer``).
    sequencer
        Genetic-algorithm settings (``options.sequencer``; its ``exact_max_n`` is kept apart).
    exact_max_n
        Largest node count solved exactly by Held-Karp instead of the GA.
    ik
        IK settings (``options.ik``; its ``policy`` is kept apart).
    ik_policy
        Which IK solution each point uses: ``"consistent"`` (one branch, nearest the start),
        ``"nearest"``, or ``"branch:<label>"``.
    trajectories
        Include every leg's sampled trajectory in the result (``options.output``).
    trajectory_dt_s
        Sampling step of those trajectories, s.
    usage_samples
        Samples per leg of the torque/velocity usage profile in the result.
    """

    transfer: TransferParams
    sequencer: GAParams
    exact_max_n: int
    ik: IKParams
    ik_policy: str = "consistent"
    trajectories: bool = False
    trajectory_dt_s: float = 0.004
    usage_samples: int = 60

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None) -> PlanOptions:
        """Parse ``options``; unknown keys and bad values raise :class:`TaskError`."""
        from planner.ik import IKParams
        from planner.sequencer import GAParams

        data = _mapping(data or {}, "options")
        _no_unknown(data, _OPTION_KEYS, "options")
        transfer = _sub(data, "transfer", TransferParams.from_dict)
        seq = dict(_mapping(data.get("sequencer") or {}, "options.sequencer"))
        exact_max_n = seq.pop("exact_max_n", 12)
        if (
            not isinstance(exact_max_n, int)
            or isinstance(exact_max_n, bool)
            or not (0 <= exact_max_n <= 16)
        ):
            raise TaskError(
                f"options.sequencer.exact_max_n must be an integer in [0, 16], got {exact_max_n!r}",
                field="options.sequencer.exact_max_n",
                value=exact_max_n,
            )
        sequencer = _sub({"sequencer": seq}, "sequencer", GAParams.from_dict, "options.sequencer")
        ik_doc = dict(_mapping(data.get("ik") or {}, "options.ik"))
        policy = ik_doc.pop("policy", "consistent")
        if not isinstance(policy, str) or not (
            policy in ("consistent", "nearest") or policy.startswith("branch:")
        ):
            raise TaskError(
                "options.ik.policy must be 'consistent', 'nearest' or 'branch:<label>', "
                f"got {policy!r}",
                field="options.ik.policy",
                value=policy,
            )
        ik = _sub({"ik": ik_doc}, "ik", IKParams.from_dict, "options.ik")
        out = _mapping(data.get("output") or {}, "options.output")
        _no_unknown(out, _OUTPUT_KEYS, "options.output")
        traj = out.get("trajectories", False)
        if not isinstance(traj, bool):
            raise TaskError(
                f"options.output.trajectories must be true or false, got {traj!r}",
                field="options.output.trajectories",
                value=traj,
            )
        dt = _number(out.get("trajectory_dt_s", 0.004), "options.output.trajectory_dt_s")
        if not 1e-4 <= dt <= 1.0:
            raise TaskError(
                f"options.output.trajectory_dt_s must be in [0.0001, 1] s, got {dt!r}",
                field="options.output.trajectory_dt_s",
                value=dt,
            )
        usage = out.get("usage_samples", 60)
        if not isinstance(usage, int) or isinstance(usage, bool) or not 2 <= usage <= 2000:
            raise TaskError(
                f"options.output.usage_samples must be an integer in [2, 2000], got {usage!r}",
                field="options.output.usage_samples",
                value=usage,
            )
        return cls(transfer, sequencer, exact_max_n, ik, policy, traj, dt, usage)

    def as_dict(self) -> dict[str, Any]:
        """The ``options`` object, every default filled in."""
        return {
            "transfer": self.transfer.as_dict(),
            "sequencer": {**self.sequencer.as_dict(), "exact_max_n": self.exact_max_n},
            "ik": {**self.ik.as_dict(), "policy": self.ik_policy},
            "output": {
                "trajectories": self.trajectories,
                "trajectory_dt_s": self.trajectory_dt_s,
                "usage_samples": self.usage_samples,
            },
        }


@dataclass(frozen=True, slots=True)
class Task:
    """A parsed, validated task document (see the module docstring).

    Attributes
    ----------
    robot
        The robot object as given (``builtin`` or ``urdf`` plus load options, or ``id``).
    points
        The task points, in input order.
    start_kind
        ``"point"`` (the start is one of the points) or ``"q"`` (a separate configuration).
    start_point
        Index of the start point when ``start_kind == "point"``.
    start_q
        (n_dof,) start configuration when ``start_kind == "q"``, rad.
    return_to_start
        Closed tour (True) or open path (False).
    dwell_s
        Process time at each point, s.
    options
        :class:`PlanOptions`.
    name
        Optional task name.
    """

    robot: Mapping[str, Any]
    points: tuple[TaskPoint, ...]
    start_kind: str
    start_point: int
    start_q: tuple[float, ...] | None
    return_to_start: bool
    dwell_s: float
    options: PlanOptions
    name: str = ""

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> Task:
        """Parse and validate a task document.

        Raises
        ------
        TaskError
            A missing, unknown or mistyped field; the message and ``field`` name it (with the
            point index, e.g. ``points[3].position``) and give the value.
        """
        doc = _mapping(doc, "task")
        _no_unknown(doc, _TASK_KEYS, "task")
        robot = _mapping(doc.get("robot"), "robot")
        _no_unknown(robot, _ROBOT_KEYS, "robot")
        kinds = [k for k in ("builtin", "urdf", "id") if k in robot]
        if len(kinds) != 1:
            raise TaskError(
                "robot must have exactly one of 'builtin', 'urdf' or 'id'",
                field="robot",
                value=sorted(robot),
            )
        raw_points = doc.get("points")
        if not isinstance(raw_points, list) or not raw_points:
            raise TaskError(
                "points must be a non-empty list of {id, position} or {id, q} objects",
                field="points",
                value=type(raw_points).__name__ if not isinstance(raw_points, list) else [],
            )
        points: list[TaskPoint] = []
        ids: dict[str, int] = {}
        positions: dict[tuple[float, ...], int] = {}
        configs: dict[tuple[float, ...], int] = {}
        q_len: tuple[int, str] | None = None  # every q has the robot's dof: the first one's
        for k, raw in enumerate(raw_points):
            where = f"points[{k}]"
            p = _mapping(raw, where)
            _no_unknown(p, {"id", "position", "q"}, where)
            pid = p.get("id")
            if not isinstance(pid, str) or not pid or len(pid) > MAX_ID_LENGTH:
                raise TaskError(
                    f"{where}.id must be a non-empty string of at most {MAX_ID_LENGTH} characters,"
                    f" got {pid!r}",
                    field=f"{where}.id",
                    index=k,
                    value=pid if isinstance(pid, str | int | float) else repr(pid),
                )
            if pid in ids:
                raise TaskError(
                    f"{where}.id {pid!r} repeats points[{ids[pid]}].id",
                    field=f"{where}.id",
                    index=k,
                    value=pid,
                )
            ids[pid] = k
            has_pos, has_q = p.get("position") is not None, p.get("q") is not None
            if has_pos == has_q:
                raise TaskError(
                    f"{where} ({pid!r}) needs exactly one of 'position' (m) or 'q' (rad)",
                    field=where,
                    index=k,
                    value=pid,
                )
            if has_pos:
                pos = _vector(p["position"], f"{where}.position", k, length=3)
                key = tuple(round(x, 9) for x in pos)
                if key in positions:
                    j = positions[key]
                    raise TaskError(
                        f"{where}.position {list(pos)} repeats points[{j}].position "
                        f"({points[j].id!r}); each point is visited once",
                        field=f"{where}.position",
                        index=k,
                        value=list(pos),
                    )
                positions[key] = k
                points.append(TaskPoint(pid, (pos[0], pos[1], pos[2]), None))
            else:
                q = _vector(p["q"], f"{where}.q", k)
                _same_length(q, q_len, f"{where}.q", k)
                q_len = q_len or (len(q), f"{where}.q")
                if q in configs:
                    j = configs[q]
                    raise TaskError(
                        f"{where}.q repeats points[{j}].q ({points[j].id!r})",
                        field=f"{where}.q",
                        index=k,
                        value=list(q),
                    )
                configs[q] = k
                points.append(TaskPoint(pid, None, q))
        start = doc.get("start")
        start_kind, start_point, start_q = "point", 0, None
        if start is not None:
            start = _mapping(start, "start")
            _no_unknown(start, {"q", "point"}, "start")
            if ("q" in start) == ("point" in start):
                raise TaskError(
                    "start must be {'q': [...]} or {'point': id} (or null for the first point)",
                    field="start",
                    value=sorted(start),
                )
            if "point" in start:
                sid = start["point"]
                if sid not in ids:
                    raise TaskError(
                        f"start.point {sid!r} is not the id of a point",
                        field="start.point",
                        value=sid if isinstance(sid, str) else repr(sid),
                    )
                start_point = ids[sid]
            else:
                if START_ID in ids:
                    raise TaskError(
                        f"points[{ids[START_ID]}].id {START_ID!r} is reserved for a start "
                        "configuration given as start.q",
                        field=f"points[{ids[START_ID]}].id",
                        index=ids[START_ID],
                        value=START_ID,
                    )
                start_kind = "q"
                start_q = _vector(start["q"], "start.q", None)
                _same_length(start_q, q_len, "start.q", None)
        closed = doc.get("return_to_start", False)
        if not isinstance(closed, bool):
            raise TaskError(
                f"return_to_start must be true or false, got {closed!r}",
                field="return_to_start",
                value=repr(closed),
            )
        dwell = _number(doc.get("dwell_s", 0.0), "dwell_s")
        if not 0.0 <= dwell <= 3600.0:
            raise TaskError(
                f"dwell_s must be in [0, 3600] s, got {dwell!r}", field="dwell_s", value=dwell
            )
        name = doc.get("name", "")
        if not isinstance(name, str):
            raise TaskError(f"name must be a string, got {name!r}", field="name", value=repr(name))
        return cls(
            robot=dict(robot),
            points=tuple(points),
            start_kind=start_kind,
            start_point=start_point,
            start_q=start_q,
            return_to_start=closed,
            dwell_s=dwell,
            options=PlanOptions.from_dict(doc.get("options")),
            name=name,
        )

    @property
    def n_points(self) -> int:
        """Number of task points."""
        return len(self.points)

    def as_dict(self) -> dict[str, Any]:
        """The task document, every default filled in."""
        start: dict[str, Any]
        if self.start_kind == "q":
            start = {"q": list(self.start_q or ())}
        else:
            start = {"point": self.points[self.start_point].id}
        pts = [
            {"id": p.id, "position": list(p.position)}
            if p.position is not None
            else {"id": p.id, "q": list(p.q or ())}
            for p in self.points
        ]
        out: dict[str, Any] = {
            "robot": dict(self.robot),
            "points": pts,
            "start": start,
            "return_to_start": self.return_to_start,
            "dwell_s": self.dwell_s,
            "options": self.options.as_dict(),
        }
        if self.name:
            out["name"] = self.name
        return out


def robot_from_spec(spec: Mapping[str, Any]) -> Robot:
    """Load the robot a task's ``robot`` object describes (``builtin`` or ``urdf``).

    ``{"id": ...}`` (a robot stored by the service) must be resolved by the caller first.
    """
    from planner.robot import load_builtin_robot, load_robot

    spec = _mapping(spec, "robot")
    opts: dict[str, Any] = {}
    for key in ("active_joints", "locked_joints", "tool_frame", "limits"):
        if spec.get(key) is not None:
            opts[key] = spec[key]
    if "builtin" in spec:
        name = spec["builtin"]
        if not isinstance(name, str):
            raise TaskError(
                f"robot.builtin must be a string, got {name!r}",
                field="robot.builtin",
                value=repr(name),
            )
        return load_builtin_robot(name, **opts)
    if "urdf" in spec:
        text = spec["urdf"]
        if not isinstance(text, str) or "<" not in text:
            raise TaskError(
                "robot.urdf must be the URDF XML text", field="robot.urdf", value=repr(text)[:80]
            )
        return load_robot(text, **opts)
    raise TaskError(
        "robot must have 'builtin' or 'urdf' (a stored robot 'id' is resolved by the service)",
        field="robot",
        value=sorted(spec),
    )


# --------------------------------------------------------------------------------------------
# The result


@dataclass(frozen=True, eq=False)
class PlanResult:
    """A planned task. :meth:`as_dict` is the result document.

    Attributes
    ----------
    nodes
        Node ids: the points in input order, preceded by :data:`START_ID` when the start is a
        separate configuration. ``matrix`` rows and columns follow them.
    order
        Node indices in visiting order, starting at the start (a closed tour does not repeat it).
    cycle_time_s
        Sum of the legs plus ``dwell_s`` at every point, s.
    legs
        One dict per leg of the plan (see the result document).
    matrix
        The T_ij fill.
    doc
        The result document.
    """

    nodes: tuple[str, ...]
    order: tuple[int, ...]
    cycle_time_s: float
    legs: list[dict[str, Any]]
    matrix: TransferMatrix
    sequence: SequenceResult
    doc: dict[str, Any] = field(repr=False)

    @property
    def verified(self) -> bool:
        """True when every leg's trajectory passed the verification against the limits."""
        return bool(self.doc["verified"])

    def as_dict(self) -> dict[str, Any]:
        """The result document (JSON-ready: ``inf`` and ``nan`` become ``None``)."""
        return self.doc

    def summary(self) -> str:
        """A few lines for a terminal: cycle times, savings, stage timings."""
        d = self.doc
        b = d["baselines"]
        lines = [
            f"{len(d['points'])} points, {d['robot']['name']} ({d['sequencer']['method']}), "
            f"{'closed tour' if d['return_to_start'] else 'open path'}",
            f"  minimum-time plan           {_fmt_s(b['minimum_time']['cycle_time_s'])}",
            f"  conventional (tool path)    {_fmt_s(b['conventional']['cycle_time_s'])}"
            f"   saving {_fmt_pct(b['saving_vs_conventional_pct'])}",
            f"  tool-path order, optimized  {_fmt_s(b['conventional_optimized']['cycle_time_s'])}"
            f"   saving {_fmt_pct(b['saving_vs_conventional_optimized_pct'])}",
            f"  dwell {d['dwell_s']:.3f} s per point; legs verified: "
            f"{'yes' if d['verified'] else 'NO'}",
            "  stages: "
            + ", ".join(f"{k} {v:.2f} s" for k, v in d["timings_s"].items() if k != "total")
            + f" (total {d['timings_s']['total']:.2f} s)",
        ]
        if d["matrix"]["failures"]:
            lines.append(f"  {len(d['matrix']['failures'])} pair(s) failed (see matrix.failures)")
        return "\n".join(lines)


def _fmt_s(x: float | None) -> str:
    return "n/a" if x is None else f"{x:8.3f} s"


def _fmt_pct(x: float | None) -> str:
    return "n/a" if x is None else f"{x:5.1f} %"


# --------------------------------------------------------------------------------------------
# The pipeline


def plan(
    task: Task | Mapping[str, Any],
    *,
    robot: Robot | None = None,
    executor: cf.Executor | None = None,
    progress: Callable[[int, int], None] | None = None,
    cancel: Callable[[], bool] | None = None,
    known: Mapping[tuple[int, int], PairOutcome] | None = None,
    on_pair: Callable[[int, int, PairOutcome], None] | None = None,
    store: PairStore | None = None,
    on_stage: Callable[[str], None] | None = None,
) -> PlanResult:
    """Plan a task: IK, T_ij, sequencing, baselines and verified legs.

    Parameters
    ----------
    task
        A :class:`Task` or a task document.
    robot
        The robot, if already loaded (default: loaded from ``task.robot``).
    executor
        Where the transfer pairs run (default serially in this thread).
    progress
        ``progress(pairs_done, pairs_total)`` during the fill.
    cancel
        Polled between pairs; when it returns True the plan stops with
        :class:`concurrent.futures.CancelledError` after the pairs in flight.
    known, on_pair, store
        Outcomes already computed, keyed by node pair; a callback for every new one; a durable
        :class:`~planner.matrix.PairStore` keyed by content (see
        :func:`planner.matrix.fill_transfer_matrix`).
    on_stage
        ``on_stage(name)`` as each of :data:`STAGES` begins.

    Returns
    -------
    PlanResult

    Raises
    ------
    TaskError, RobotModelError, IKError
        Bad task, bad robot, unreachable points (one error listing all of them).
    TransferError
        No order avoids the pairs that failed.
    concurrent.futures.CancelledError
        ``cancel`` returned True.
    """
    from planner.ik import forward_position, solve_points
    from planner.matrix import fill_transfer_matrix
    from planner.sequencer import solve_sequence

    t_total = time.perf_counter()
    if not isinstance(task, Task):
        task = Task.from_dict(task)
    opts = task.options
    robot = robot or robot_from_spec(task.robot)
    timings: dict[str, float] = {}

    def stage(name: str) -> float:
        if on_stage:
            on_stage(name)
        return time.perf_counter()

    # ---- IK: one configuration per point.
    t0 = stage("ik")
    start_q: FloatArray | None = None
    if task.start_kind == "q":
        start_q = robot.check_configuration(np.asarray(task.start_q), field="start.q")
    n_pts = task.n_points
    q_pts = np.zeros((n_pts, robot.dof))
    ik_info: list[dict[str, Any]] = [{} for _ in range(n_pts)]
    for k, p in enumerate(task.points):
        if p.q is not None:
            q_pts[k] = robot.check_configuration(np.asarray(p.q), field=f"points[{k}].q")
            ik_info[k] = {"id": p.id, "q": q_pts[k].tolist(), "given": True, "n_solutions": 1}
    if task.start_kind == "point" and task.points[task.start_point].q is not None:
        start_q = q_pts[task.start_point]
    by_pos = [k for k, p in enumerate(task.points) if p.position is not None]
    if by_pos:
        positions = np.array([task.points[k].position for k in by_pos], dtype=float)
        choices = solve_points(
            robot,
            positions,
            [task.points[k].id for k in by_pos],
            opts.ik,
            start_q=start_q,
            policy=opts.ik_policy,
            index_offsets=by_pos,
        )
        for k, ch in zip(by_pos, choices, strict=True):
            q_pts[k] = ch.q
            ik_info[k] = {
                "id": task.points[k].id,
                "q": ch.q.tolist(),
                "given": False,
                "n_solutions": ch.n_solutions,
                "branch": ch.branch,
                "fallback": ch.fallback,
                "solutions": [s.tolist() for s in ch.all_q],
            }
    if task.start_kind == "q":
        assert start_q is not None
        q_nodes = np.vstack([start_q[None, :], q_pts])
        nodes = (START_ID, *(p.id for p in task.points))
        s_idx = 0
    else:
        q_nodes = q_pts
        nodes = tuple(p.id for p in task.points)
        s_idx = task.start_point
    pos_nodes = forward_position(robot, q_nodes)
    n = len(nodes)
    timings["ik"] = time.perf_counter() - t0

    # ---- T_ij over the pairs the plan can use.
    t0 = stage("matrix")
    closed = task.return_to_start
    # An open path never enters the start: those pairs are not needed.
    pairs = [(i, j) for i in range(n) for j in range(n) if i != j and (closed or j != s_idx)]
    matrix = fill_transfer_matrix(
        robot,
        q_nodes,
        opts.transfer,
        pairs=pairs,
        executor=executor,
        progress=progress,
        cancel=cancel,
        known=known,
        on_pair=on_pair,
        store=store,
    )
    if matrix.cancelled:
        raise cf.CancelledError("the plan was cancelled during the T_ij fill")
    timings["matrix"] = time.perf_counter() - t0

    # ---- Sequencing on T.
    t0 = stage("sequencing")
    cost = matrix.cost_matrix()
    seq = solve_sequence(
        cost, start=s_idx, closed=closed, params=opts.sequencer, exact_max_n=opts.exact_max_n
    )
    if not math.isfinite(seq.cost_s):
        fails = "; ".join(f"{nodes[i]}->{nodes[j]}: {why}" for i, j, why in matrix.failures[:10])
        raise TransferError(
            f"no visiting order avoids the {len(matrix.failures)} transfer(s) that failed: {fails}",
            field="points",
            value=len(matrix.failures),
        )
    timings["sequencing"] = time.perf_counter() - t0

    # ---- Baselines: the shortest tool path, with line moves and with optimized transfers.
    t0 = stage("baselines")
    dist = np.linalg.norm(pos_nodes[:, None, :] - pos_nodes[None, :, :], axis=-1)
    euclid = solve_sequence(
        dist, start=s_idx, closed=closed, params=opts.sequencer, exact_max_n=opts.exact_max_n
    )
    conv_legs = _leg_pairs(euclid.order, closed)
    conv_line = float(sum(matrix.line_duration_s[i, j] for i, j in conv_legs))
    conv_opt = float(sum(matrix.duration_s[i, j] for i, j in conv_legs))
    dwell_total = task.dwell_s * n_pts
    timings["baselines"] = time.perf_counter() - t0

    # ---- Legs: re-timed with toppra, verified, with usage profiles.
    t0 = stage("legs")
    legs = [_leg(robot, matrix, nodes, i, j, opts) for i, j in _leg_pairs(seq.order, closed)]
    timings["legs"] = time.perf_counter() - t0
    cycle = float(sum(leg["duration_s"] for leg in legs)) + dwell_total
    verified = all(leg["verification"] is None or leg["verification"]["ok"] for leg in legs)
    timings["total"] = time.perf_counter() - t_total

    minimum = cycle
    conv_cycle = conv_line + dwell_total
    conv_opt_cycle = conv_opt + dwell_total
    points_doc = []
    for k, p in enumerate(task.points):
        node = k + (1 if task.start_kind == "q" else 0)
        points_doc.append(
            {"id": p.id, "position": pos_nodes[node].tolist(), "q": q_nodes[node].tolist()}
        )
    doc: dict[str, Any] = {
        "name": task.name,
        "robot": {
            "name": robot.name,
            "fingerprint": robot.fingerprint,
            "joint_names": list(robot.joint_names),
            "tau_lower": robot.tau_lower.tolist(),
            "tau_upper": robot.tau_upper.tolist(),
            "v_lower": robot.v_lower.tolist(),
            "v_upper": robot.v_upper.tolist(),
            "time_reversible": robot.is_time_reversible,
        },
        "points": points_doc,
        "start": {
            "id": nodes[s_idx],
            "q": q_nodes[s_idx].tolist(),
            "position": pos_nodes[s_idx].tolist(),
        },
        "return_to_start": closed,
        "dwell_s": task.dwell_s,
        "order": [nodes[i] for i in seq.order],
        "cycle_time_s": cycle,
        "verified": verified,
        "legs": legs,
        "nodes": list(nodes),
        "matrix_s": _json_matrix(matrix.duration_s),
        "line_matrix_s": _json_matrix(matrix.line_duration_s),
        "matrix": {
            "pairs_total": matrix.pairs_total,
            "pairs_computed": matrix.pairs_computed,
            "pairs_reused": matrix.pairs_reused,
            "reversible": robot.is_time_reversible,
            "failures": [
                {"from": nodes[i], "to": nodes[j], "reason": why} for i, j, why in matrix.failures
            ],
        },
        "ik": ik_info,
        "sequencer": {
            "method": seq.method,
            "optimal": seq.optimal,
            "generations": seq.generations,
            "runtime_s": seq.runtime_s,
            "seed": seq.seed,
        },
        "baselines": {
            "conventional": {
                "order": [nodes[i] for i in euclid.order],
                "cycle_time_s": _finite_or_none(conv_cycle),
                "tool_path_length_m": float(euclid.cost_s),
                "legs": [
                    {
                        "from": nodes[i],
                        "to": nodes[j],
                        "duration_s": _finite_or_none(float(matrix.line_duration_s[i, j])),
                    }
                    for i, j in conv_legs
                ],
            },
            "conventional_optimized": {
                "order": [nodes[i] for i in euclid.order],
                "cycle_time_s": _finite_or_none(conv_opt_cycle),
            },
            "minimum_time": {"order": [nodes[i] for i in seq.order], "cycle_time_s": minimum},
            "saving_vs_conventional_pct": _saving(conv_cycle, minimum),
            "saving_vs_conventional_optimized_pct": _saving(conv_opt_cycle, minimum),
        },
        "timings_s": timings,
        "options": opts.as_dict(),
    }
    return PlanResult(nodes, tuple(seq.order), cycle, legs, matrix, seq, doc)


def _leg_pairs(order: Sequence[int], closed: bool) -> list[tuple[int, int]]:
    pairs = [(order[k], order[k + 1]) for k in range(len(order) - 1)]
    if closed and len(order) > 1:
        pairs.append((order[-1], order[0]))
    return pairs


def _leg(
    robot: Robot,
    matrix: TransferMatrix,
    nodes: Sequence[str],
    i: int,
    j: int,
    opts: PlanOptions,
) -> dict[str, Any]:
    """Re-time leg i -> j from its stored parameters, verify it, and describe it."""
    from planner.timing import sample_with_torques, time_path, verify_trajectory

    out, rev = matrix.outcome(i, j)
    (a, b) = (j, i) if rev else (i, j)
    qa, qb = matrix.configurations[a], matrix.configurations[b]
    duration = float(matrix.duration_s[i, j])
    leg: dict[str, Any] = {
        "from": nodes[i],
        "to": nodes[j],
        "q_from": matrix.configurations[i].tolist(),
        "q_to": matrix.configurations[j].tolist(),
        "duration_s": duration,
        "line_duration_s": out.line_duration_s,
        "saving_pct": _saving(out.line_duration_s, duration),
        "n_via": out.n_via,
        "params": [],
        "evaluations": out.evaluations,
        "reversed_from": nodes[j] + "->" + nodes[i] if rev else None,
        "verification": None,
    }
    if duration == 0.0:
        leg["usage"] = {"t_s": [], "torque_ratio": [], "velocity_ratio": []}
        return leg
    path = out.path(qa, qb)
    timing = time_path(robot, path, opts.transfer.timing)
    if not timing.ok or timing.trajectory is None:  # cannot happen for a stored ok outcome
        raise TransferError(
            f"leg {nodes[i]} -> {nodes[j]} could not be re-timed: {timing.message}",
            field="legs",
        )
    traj = timing.trajectory
    ver = timing.verification
    if rev:
        traj = traj.reversed()
        path = traj.path
        ver = verify_trajectory(robot, traj, opts.transfer.timing.verify_dt_s)
    if not math.isclose(traj.duration_s, duration, rel_tol=1e-9, abs_tol=1e-12):
        logger.warning(
            "leg %s -> %s re-timed to %.9f s, matrix has %.9f s",
            nodes[i],
            nodes[j],
            traj.duration_s,
            duration,
        )
    leg["params"] = path.to_vector().tolist()
    leg["verification"] = ver.as_dict() if ver is not None else None
    dt = max(traj.duration_s / (opts.usage_samples - 1), 1e-4)
    smp = sample_with_torques(robot, traj, dt)
    assert smp.tau is not None
    leg["usage"] = {
        "t_s": smp.t.tolist(),
        "torque_ratio": _usage(smp.tau, robot.tau_lower, robot.tau_upper).tolist(),
        "velocity_ratio": _usage(smp.qd, robot.v_lower, robot.v_upper).tolist(),
    }
    if opts.trajectories:
        leg["trajectory"] = sample_with_torques(robot, traj, opts.trajectory_dt_s).as_dict()
    return leg


def leg_trajectory(robot: Robot, result: Mapping[str, Any], k: int) -> Trajectory | None:
    """Rebuild the trajectory of leg ``k`` of a result document (``None`` for a zero-length leg).

    The leg is re-timed from its stored Hermite parameters with the result's own timing options,
    exactly as :func:`plan` timed it: the same duration, the same samples.

    Raises
    ------
    PlannerError
        ``k`` is not a leg index of the result, or the leg cannot be re-timed.
    """
    from planner.path import HermitePath
    from planner.timing import TimingParams, time_path

    legs = result.get("legs") or []
    if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k < len(legs):
        raise PlannerError(
            f"leg {k!r} does not exist: the plan has {len(legs)} leg(s), 0 to {len(legs) - 1}",
            field="k",
            index=k if isinstance(k, int) else None,
            value=k,
        )
    leg = legs[k]
    if leg["duration_s"] == 0.0:
        return None
    timing_doc = dict(result.get("options", {}).get("transfer", {}).get("timing", {}))
    timing = TimingParams(**timing_doc) if timing_doc else TimingParams()
    path = HermitePath.from_vector(
        np.asarray(leg["q_from"], dtype=float),
        np.asarray(leg["q_to"], dtype=float),
        np.asarray(leg["params"], dtype=float),
        int(leg["n_via"]),
        free_tangents=True,
    )
    rev = leg.get("reversed_from") is not None
    res = time_path(robot, path.reversed() if rev else path, timing, verify=False)
    if res.trajectory is None:
        raise PlannerError(f"leg {k} cannot be re-timed: {res.message}", field="k", index=k)
    return res.trajectory.reversed() if rev else res.trajectory


def _usage(x: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray:
    """|x| / limit per sample and joint (lower limit for negative values), rounded for JSON."""
    ratio = np.where(x >= 0.0, x / hi, x / lo)
    return np.asarray(np.round(np.abs(ratio), 5), dtype=np.float64)


def _saving(baseline: float, ours: float) -> float | None:
    if not (math.isfinite(baseline) and baseline > 0 and math.isfinite(ours)):
        return None
    return 100.0 * (baseline - ours) / baseline


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _json_matrix(m: FloatArray) -> list[list[float | None]]:
    return [[float(v) if math.isfinite(v) else None for v in row] for row in m]


# --------------------------------------------------------------------------------------------
# Validation helpers


def _mapping(x: Any, where: str) -> Mapping[str, Any]:
    if not isinstance(x, Mapping):
        raise TaskError(
            f"{where} must be an object, got {type(x).__name__}",
            field=where,
            value=type(x).__name__,
        )
    return x


def _no_unknown(x: Mapping[str, Any], allowed: set[str], where: str) -> None:
    extra = sorted(str(k) for k in x if k not in allowed)
    if extra:
        raise TaskError(
            f"{where}: unknown field(s) {', '.join(map(repr, extra))}; "
            f"allowed: {', '.join(sorted(allowed))}",
            field=f"{where}.{extra[0]}" if where != "task" else extra[0],
            value=extra[0],
        )


def _number(x: Any, where: str) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
        raise TaskError(f"{where} must be a finite number, got {x!r}", field=where, value=repr(x))
    return float(x)


def _vector(x: Any, where: str, index: int | None, length: int | None = None) -> tuple[float, ...]:
    if not isinstance(x, list | tuple) or not x or len(x) > 64:
        raise TaskError(
            f"{where} must be a list of numbers, got {x!r}"[:200],
            field=where,
            index=index,
            value=repr(x)[:80],
        )
    if length is not None and len(x) != length:
        raise TaskError(
            f"{where} must have {length} values, got {len(x)}",
            field=where,
            index=index,
            value=len(x),
        )
    out = []
    for k, v in enumerate(x):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise TaskError(
                f"{where}[{k}] must be a finite number, got {v!r}",
                field=f"{where}[{k}]",
                index=index,
                value=repr(v),
            )
        out.append(float(v))
    return tuple(out)


def _same_length(
    q: tuple[float, ...], first: tuple[int, str] | None, where: str, index: int | None
) -> None:
    if first is not None and len(q) != first[0]:
        raise TaskError(
            f"{where} has {len(q)} joint values but {first[1]} has {first[0]}",
            field=where,
            index=index,
            value=len(q),
        )


def _sub(
    data: Mapping[str, Any], key: str, parse: Callable[[Mapping[str, Any]], Any], where: str = ""
) -> Any:
    where = where or f"options.{key}"
    raw = _mapping(data.get(key) or {}, where)
    try:
        return parse(raw)
    except TaskError:
        raise
    except PlannerError as exc:
        fld = f"{where}.{exc.field}" if exc.field else where
        raise TaskError(f"{where}: {exc.message}", field=fld, value=exc.value) from exc
