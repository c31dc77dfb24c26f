"""Planner work done for requests, in helper processes: loading robots, re-timing legs, plots.

Loading a URDF with pinocchio, re-timing a leg with toppra and drawing a plan with matplotlib
take from milliseconds to seconds of CPU, and a native library may crash on hostile input. None
of it runs in the server process: a small ``spawn`` process pool (:class:`HelperPool`) does it,
so that status reads stay fast while it works, and a crash or a hang costs one request (the pool
is replaced), never the server.

The module-level functions are what the helpers run; they return ``{"ok": ...}`` or
``{"error": <PlannerError.as_dict()>}`` instead of raising, since planner errors lose their
attributes when pickled.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import hashlib
import json
import logging
import math
import os
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Mapping
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

import numpy as np

import planner
from app.core.logging import configure_logging
from app.jobs.procs import spawn_context, watch_parent
from app.services.convert import planner_error_detail, robot_summary, samples_csv

__all__ = [
    "HelperError",
    "HelperPool",
    "check_reachable",
    "check_task",
    "inspect_robot",
    "leg_document",
    "leg_samples",
    "render_plot",
    "warm_up",
]

logger = logging.getLogger(__name__)

T = TypeVar("T")
Outcome = dict[str, Any]

SUBMIT_IK_BUDGET_S = 2.0
"""Most time a submission's reachability check spends on full IK runs, s (see
:func:`check_reachable`)."""

_QUICK_SEEDS = 3

_ROBOTS: OrderedDict[str, planner.Robot] = OrderedDict()
_ROBOT_CACHE_SIZE = 16


class HelperError(RuntimeError):
    """A helper process crashed or took longer than allowed on a request."""


# --------------------------------------------------------------------------------------------
# What the helpers run


def _init_helper(parent_pid: int, log_level: str) -> None:
    # Not die_with_parent: a request thread may start a helper and end long before it.
    watch_parent(parent_pid)
    configure_logging(log_level)


def _robot(spec: Mapping[str, Any]) -> planner.Robot:
    """The robot of a task's robot object (``builtin`` or ``urdf``), cached per process."""
    key = hashlib.sha256(json.dumps(spec, sort_keys=True).encode("utf-8")).hexdigest()
    robot = _ROBOTS.get(key)
    if robot is None:
        robot = planner.robot_from_spec(spec)
        _ROBOTS[key] = robot
        while len(_ROBOTS) > _ROBOT_CACHE_SIZE:
            _ROBOTS.popitem(last=False)
    else:
        _ROBOTS.move_to_end(key)
    return robot


def _load_error(exc: Exception) -> Outcome:
    if isinstance(exc, planner.PlannerError):
        return {"error": exc.as_dict()}
    return {
        "error": {
            "type": "RobotModelError",
            "message": f"the robot could not be loaded: {type(exc).__name__}: {exc}"[:2000],
            "field": "urdf",
        }
    }


def warm_up() -> bool:
    """Load the libraries a helper needs (pinocchio with the built-in arm)."""
    _robot({"builtin": planner.BUILTIN_ROBOTS[0]})
    return True


def inspect_robot(spec: Mapping[str, Any], with_urdf: bool = False) -> Outcome:
    """Load a robot object; ``{"ok": summary}`` (plus ``"urdf"``) or ``{"error": detail}``."""
    try:
        robot = _robot(spec)
    except Exception as exc:  # bad input must give a 422, whatever the loader raised
        return _load_error(exc)
    out: Outcome = {"ok": robot_summary(robot)}
    if with_urdf:
        out["urdf"] = robot.urdf
    return out


def check_task(doc: Mapping[str, Any]) -> Outcome:
    """Parse a task document, load its robot, check its joint configurations against the
    limits and that every position can be reached (:func:`check_reachable`).

    Returns ``{"ok": robot summary}`` or ``{"error": detail}`` (naming the field, point index,
    joint and value).
    """
    try:
        task = planner.Task.from_dict(doc)
    except planner.PlannerError as exc:
        return {"error": exc.as_dict()}
    try:
        robot = _robot(task.robot)
    except Exception as exc:
        out = _load_error(exc)
        err = out["error"]
        if err.get("field"):
            err["field"] = f"robot.{err['field']}"
        return out
    try:
        for k, p in enumerate(task.points):
            if p.q is not None:
                robot.check_configuration(np.asarray(p.q, dtype=float), field=f"points[{k}].q")
        if task.start_q is not None:
            robot.check_configuration(np.asarray(task.start_q, dtype=float), field="start.q")
    except planner.PlannerError as exc:
        detail = exc.as_dict()
        if detail.get("field", "").startswith("points["):
            detail["index"] = int(detail["field"][7:].split("]", 1)[0])
        else:  # start.q: the planner's index is the joint's; in the API an index is a point's
            detail.pop("index", None)
        return {"error": detail}
    try:
        unreachable = check_reachable(robot, task)
    except planner.PlannerError as exc:
        return {"error": planner_error_detail(exc)}
    if unreachable is not None:
        return {"error": unreachable}
    return {"ok": robot_summary(robot)}


def _gap(x_m: float) -> str:
    if not math.isfinite(x_m):
        return "infinitely far"
    return f"{x_m * 1e3:.3f} mm" if x_m < 1.0 else f"{x_m:.4g} m"


def check_reachable(
    robot: planner.Robot, task: planner.Task, budget_s: float = SUBMIT_IK_BUDGET_S
) -> dict[str, Any] | None:
    """The IK error of a task's unreachable position points (as the job would raise it), or
    ``None`` when every one can be reached.

    Each point is solved by the job's own solver (:func:`planner.solve_position_ik`, the task's
    IK options, the start configuration tried first, as :func:`planner.plan` does), first with
    only the first three random seeds of its run: a solution found from a prefix of the seeds is
    one the full run finds too, and for a reachable point three nearly always suffice (arm3:
    ~1 ms a point, against ~2 ms for all 24); a point they leave open gets the full run. Points
    are checked in order until ``budget_s`` has been spent: if it runs out (thousands of seeds,
    or hundreds of points out of reach at ~50 ms each), the error lists the unreachable points
    found so far and says so, and a task with none found is accepted (its job's IK then
    decides).

    Raises
    ------
    planner.IKError
        The IK options or policy are unusable (checked on the task's start, with no points).
    """
    params = task.options.ik
    start_q: np.ndarray[Any, np.dtype[np.float64]] | None = None
    if task.start_q is not None:
        start_q = np.asarray(task.start_q, dtype=float)
    elif task.points[task.start_point].q is not None:
        start_q = np.asarray(task.points[task.start_point].q, dtype=float)
    planner.solve_points(
        robot, np.empty((0, 3)), [], params, start_q=start_q, policy=task.options.ik_policy
    )
    positions = [(k, p.position) for k, p in enumerate(task.points) if p.position is not None]
    quick = dataclasses.replace(params, n_seeds=min(params.n_seeds, _QUICK_SEEDS))
    deadline = time.monotonic() + budget_s
    bad: list[tuple[int, float]] = []
    complete = True
    for k, pos in positions:
        if time.monotonic() > deadline:
            complete = False
            break
        res = planner.solve_position_ik(robot, pos, quick, seeds=start_q)
        if not res.solutions and params.n_seeds > quick.n_seeds:
            res = planner.solve_position_ik(robot, pos, params, seeds=start_q)
        if not res.solutions:
            bad.append((k, float(res.residual_m)))
    if not bad:
        return None
    ids = [task.points[k].id for k, _ in bad]
    listing = "; ".join(
        f"{task.points[k].id!r} (index {k}) is {_gap(g)} out of reach" for k, g in bad
    )
    n = len(positions)
    head = f"{len(bad)} of {n}" if complete else f"at least {len(bad)} of {n}"
    message = (
        f"{head} task points cannot be reached within the joint limits of {robot.name!r}: {listing}"
    )
    if not complete:
        message += f" (the check stopped after {budget_s:g} s; others may be out of reach too)"
    error = planner.IKError(
        message,
        unreachable=[{"id": task.points[k].id, "index": k, "gap_m": g} for k, g in bad],
        field=f"points[{bad[0][0]}].position",
        index=bad[0][0],
        value=ids,
    )
    return error.as_dict()


def leg_samples(
    robot_spec: Mapping[str, Any], leg: Mapping[str, Any], options: Mapping[str, Any], dt_s: float
) -> Outcome:
    """Re-time one leg of a result exactly and sample it every ``dt_s`` with torques."""
    try:
        robot = _robot(robot_spec)
        traj = planner.leg_trajectory(robot, {"legs": [dict(leg)], "options": options}, 0)
    except planner.PlannerError as exc:
        return {"error": exc.as_dict()}
    if traj is None:  # a zero-length leg: one sample, at rest
        zeros = [0.0] * robot.dof
        return {
            "ok": {
                "t": [0.0],
                "q": [list(map(float, leg["q_from"]))],
                "qd": [zeros],
                "qdd": [zeros],
                "tau": None,
            }
        }
    smp = planner.sample_with_torques(robot, traj, dt_s)
    return {"ok": smp.as_dict()}


def leg_document(
    task_json: str, result_json: str, job_id: str, k: int, dt_s: float, max_samples: int, fmt: str
) -> Outcome:
    """Leg ``k`` of a job's result, sampled every ``dt_s``, as JSON or CSV text.

    Returns ``{"ok": text}``, or ``{"error": detail, "status": 404 | 422}`` for a leg that does
    not exist or too many samples. Parsing and formatting happen here, not in the server.
    """
    result = json.loads(result_json)
    legs = result.get("legs") or []
    if not 0 <= k < len(legs):
        message = f"leg {k} does not exist: the plan has {len(legs)} leg(s)"
        if legs:
            message += f", 0 to {len(legs) - 1}"
        return {"error": {"type": "NotFound", "message": message, "field": "k"}, "status": 404}
    leg = legs[k]
    n = math.floor(float(leg["duration_s"]) / dt_s) + 2
    if n > max_samples:
        return {
            "error": {
                "type": "LimitError",
                "message": f"dt = {dt_s:g} s gives {n} samples of the {leg['duration_s']:.4g} s "
                f"leg, more than this service's bound of {max_samples} "
                "(CYCLETIME_MAX_TRAJECTORY_SAMPLES); use a larger dt",
                "field": "dt",
                "value": dt_s,
            },
            "status": 422,
        }
    robot_spec = json.loads(task_json)["robot"]
    out = leg_samples(robot_spec, leg, result.get("options") or {}, dt_s)
    if "error" in out:
        return {**out, "status": 422}
    smp = out["ok"]
    names = list(result.get("robot", {}).get("joint_names") or [])
    if fmt == "csv":
        return {"ok": samples_csv(names, smp)}
    doc = {
        "job_id": job_id,
        "leg": k,
        "from": leg["from"],
        "to": leg["to"],
        "duration_s": float(leg["duration_s"]),
        "dt_s": dt_s,
        "joint_names": names,
        **smp,
    }
    doc.setdefault("tau", None)
    return {"ok": json.dumps(doc, allow_nan=False, separators=(",", ":"))}


def render_plot(result_json: str) -> Outcome:
    """The plan picture (PNG bytes) of a result document."""
    from planner.plot import plot_plan

    try:
        return {"ok": plot_plan(json.loads(result_json))}
    except planner.PlannerError as exc:
        return {"error": exc.as_dict()}


# --------------------------------------------------------------------------------------------
# The pool


class HelperPool:
    """A ``spawn`` process pool for request-time planner work, replaced when it breaks.

    Parameters
    ----------
    processes
        Helper processes.
    timeout_s
        Default time limit of one call, s.
    log_level
        Log level of the helpers.
    """

    def __init__(self, processes: int, timeout_s: float, log_level: str = "INFO") -> None:
        self.processes = processes
        self.timeout_s = timeout_s
        self.log_level = log_level
        self._lock = threading.Lock()
        self._pool: cf.ProcessPoolExecutor | None = None
        self._generation = 0
        self.restarts = 0

    def _new_pool(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(
            max_workers=self.processes,
            mp_context=spawn_context(),
            initializer=_init_helper,
            initargs=(os.getpid(), self.log_level),
        )

    def start(self) -> None:
        """Start the helpers and have them load their libraries (in the background)."""
        with self._lock:
            if self._pool is None:
                self._pool = self._new_pool()
                for _ in range(self.processes):
                    self._pool.submit(warm_up)

    @property
    def running(self) -> bool:
        """True between :meth:`start` and :meth:`close`."""
        return self._pool is not None

    def call(self, fn: Callable[..., T], *args: Any, timeout_s: float | None = None) -> T:
        """Run ``fn(*args)`` in a helper and return its result (blocking this thread).

        Raises
        ------
        HelperError
            The helper crashed, or did not answer within the time limit (its pool is replaced),
            or the pool is closed.
        """
        with self._lock:
            pool, generation = self._pool, self._generation
        if pool is None:
            raise HelperError("the helper processes are not running")
        limit = self.timeout_s if timeout_s is None else timeout_s
        try:
            fut = pool.submit(fn, *args)
        except RuntimeError:  # broken, or shut down by a replacement meanwhile
            self._replace(generation)
            raise HelperError("the helper processes were restarting; try again") from None
        try:
            return fut.result(timeout=limit)
        except cf.TimeoutError:
            self._replace(generation)
            raise HelperError(f"the request took longer than {limit:g} s and was stopped") from None
        except (BrokenProcessPool, cf.CancelledError):
            self._replace(generation)
            raise HelperError("the helper process working on the request died") from None

    def _replace(self, generation: int) -> None:
        with self._lock:
            if generation != self._generation or self._pool is None:
                return  # already replaced by another request, or closed
            old = self._pool
            self._pool = self._new_pool()
            self._generation += 1
            self.restarts += 1
        logger.warning("helper processes replaced (restart %d)", self.restarts)
        _kill_pool(old)

    def close(self) -> None:
        """Stop the helpers (killing any still at work)."""
        with self._lock:
            old, self._pool = self._pool, None
            self._generation += 1
        if old is not None:
            _kill_pool(old)


def _kill_pool(pool: cf.ProcessPoolExecutor) -> None:
    # ProcessPoolExecutor cannot stop a running call; kill its processes (a private attribute,
    # read defensively) and let shutdown collect them.
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        with contextlib.suppress(Exception):
            p.kill()
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(2.0)
