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
import hashlib
import json
import logging
import math
import os
import threading
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

import numpy as np

import planner
from app.core.logging import configure_logging
from app.jobs.meshes import load_meshes, mesh_refs
from app.jobs.procs import spawn_context, watch_parent
from app.jobs.store import read_mesh_data
from app.services.convert import robot_summary

__all__ = [
    "HelperError",
    "HelperPool",
    "check_task",
    "inspect_bundle",
    "inspect_mesh",
    "inspect_robot",
    "leg_document",
    "program_document",
    "render_plot",
    "render_view",
    "warm_up",
]

logger = logging.getLogger(__name__)

T = TypeVar("T")
Outcome = dict[str, Any]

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


def check_task(doc: Mapping[str, Any], db_path: str | None = None) -> Outcome:
    """Check a task document as its job would (:func:`planner.check_task`: parse, robot, joint
    configurations, IK options, reachability within :data:`planner.SUBMIT_IK_BUDGET_S`).
    The meshes it names by ``mesh_id`` are read from the store at ``db_path``.

    Returns ``{"ok": robot summary}`` or ``{"error": detail}`` (naming the task's field, point
    index, joint and value, as the job would).
    """
    try:
        refs = [m for _, m in mesh_refs(doc)]
        meshes = None
        if refs and db_path is not None:
            meshes = load_meshes(lambda m: read_mesh_data(db_path, m), refs)
        task = planner.Task.from_dict(doc, meshes=meshes)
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
        planner.check_task(task, robot=robot)
    except planner.PlannerError as exc:
        return {"error": _service_paths(exc.as_dict(), task.package_dirs)}
    return {"ok": robot_summary(robot)}


def _service_paths(error: dict[str, Any], bundle_dirs: Sequence[str]) -> dict[str, Any]:
    """A planner error in the service's words: a stored robot's mesh bundle folder is
    ``<mesh_bundle>`` (no server path in an answer), and a collision mesh that no folder holds
    asks for the robot's bundle."""
    message = str(error.get("message", ""))
    for d in bundle_dirs:
        message = message.replace(str(d), "<mesh_bundle>")
    message = message.replace(
        "(no package_dirs given)",
        "(the robot has no mesh bundle: store it with POST /v1/robots and its mesh_bundle, "
        "then name it by id)",
    )
    return {**error, "message": message}


def inspect_mesh(
    data: bytes, fmt: str | None, name: str, max_bytes: int, max_triangles: int
) -> Outcome:
    """Read an uploaded mesh with the planner's bounded reader
    (:func:`planner.cell.meshes.mesh_from_bytes`): ``{"ok": {"format", "triangles",
    "vertices", "bounds_m"}}`` or ``{"error": detail}`` (``field`` ``body``, the reason)."""
    try:
        found = fmt or planner.sniff_mesh_format(data)
        mesh = planner.mesh_from_bytes(
            data, name, fmt=fmt, max_bytes=max_bytes, max_triangles=max_triangles, field="body"
        )
    except planner.PlannerError as exc:
        return {"error": exc.as_dict()}
    lo, hi = mesh.bounds
    return {
        "ok": {
            "format": found,
            "triangles": mesh.n_triangles,
            "vertices": int(np.unique(mesh.triangles).size),
            "bounds_m": [lo.tolist(), hi.tolist()],
        }
    }


def inspect_bundle(
    spec: Mapping[str, Any], bundle_dir: str, max_bytes: int, max_triangles: int
) -> Outcome:
    """Check a robot's extracted mesh bundle against its URDF: every ``<collision>`` mesh is
    an STL or OBJ file of the bundle that the planner reads, as a job's collision geometry
    is built (:func:`planner.robot_geometry` with ``package_dirs``).

    Returns ``{"ok": {"checked_links": [...], "unchecked_links": [...]}}`` (the links with and
    without collision geometry) or ``{"error": detail}``, ``field`` ``mesh_bundle``, naming the
    link and the file.
    """
    try:
        robot = _robot(spec)
    except Exception as exc:
        return _load_error(exc)
    try:
        geometry = planner.robot_geometry(
            robot, package_dirs=[bundle_dir], max_mesh_bytes=max_bytes, max_triangles=max_triangles
        )
    except planner.PlannerError as exc:
        message = exc.message.replace(str(bundle_dir), "<mesh_bundle>")
        suffix = os.path.splitext(str(exc.value or ""))[1].lower()
        if suffix not in ("", ".stl", ".obj") and " not found" in message:
            # only STL and OBJ files are extracted: say why this one is not there
            where = message.split(": mesh ", 1)[0]
            message = (
                f"{where}: mesh {exc.value!r} is {suffix}; the planner reads STL and OBJ "
                "collision meshes (convert it, or give the link primitives)"
            )
        return _bundle_error(f"the mesh bundle does not fit the URDF: {message}", exc.value)
    links = sorted(set(geometry.bodies))
    return {"ok": {"checked_links": links, "unchecked_links": list(geometry.unchecked_links)}}


def _bundle_error(message: str, value: Any) -> Outcome:
    error: dict[str, Any] = {"type": "BundleError", "message": message[:2000]}
    error["field"] = "mesh_bundle"
    if value is not None:
        error["value"] = planner.json_safe(value)
    return {"error": error}


def leg_document(
    task_json: str,
    result_json: str,
    job_id: str,
    k: int,
    dt_s: float,
    max_samples: int,
    fmt: str,
    tool_pose: bool = False,
) -> Outcome:
    """Leg ``k`` of a job's result, sampled every ``dt_s``, as JSON or CSV text; with
    ``tool_pose``, the tool's position (m) and approach axis per sample too
    (:func:`planner.tool_pose`).

    Returns ``{"ok": text}``, or ``{"error": detail, "status": 404 | 422}`` for a leg that does
    not exist or too many samples. Parsing and formatting happen here, not in the server.
    """
    try:
        result = planner.PlanResult.from_dict(json.loads(result_json))
    except planner.PlannerError as exc:
        return {"error": exc.as_dict(), "status": 422}
    legs = result.legs
    if not 0 <= k < len(legs):
        message = f"leg {k} does not exist: the plan has {len(legs)} leg(s)"
        if legs:
            message += f", 0 to {len(legs) - 1}"
        error = {"type": "NotFound", "message": message, "field": "k", "index": k}
        return {"error": error, "status": 404}
    leg = legs[k]
    n = math.floor(leg.duration_s / dt_s) + 2
    if n > max_samples:
        return {
            "error": {
                "type": "LimitError",
                "message": f"dt = {dt_s:g} s gives {n} samples of the {leg.duration_s:.4g} s "
                f"leg, more than this service's bound of {max_samples} "
                "(CYCLETIME_MAX_TRAJECTORY_SAMPLES); use a larger dt",
                "field": "dt",
                "value": dt_s,
            },
            "status": 422,
        }
    try:
        robot = _robot(json.loads(task_json)["robot"])
        traj = planner.leg_trajectory(robot, result, k)
    except planner.PlannerError as exc:
        return {"error": exc.as_dict(), "status": 422}
    if traj is None:  # a zero-length leg: one sample, at rest
        zeros = [0.0] * robot.dof
        smp: dict[str, Any] = {
            "t": [0.0],
            "q": [list(leg.q_from)],
            "qd": [zeros],
            "qdd": [zeros],
            "tau": None,
        }
    else:
        smp = planner.sample_with_torques(robot, traj, dt_s).as_dict()
    if tool_pose:
        pose = planner.tool_pose(robot, smp["q"], approach_axis=result.options.tool.approach_axis)
        smp["tool_position_m"] = pose.position_m.tolist()
        smp["tool_approach"] = pose.approach.tolist()
    names = list(result.robot.joint_names)
    if fmt == "csv":
        kinds = ("q", "qd", "qdd") if smp.get("tau") is None else ("q", "qd", "qdd", "tau")
        text = planner.samples_csv(
            names,
            smp["t"],
            {k: smp[k] for k in kinds},
            tool_position_m=smp.get("tool_position_m"),
            tool_approach=smp.get("tool_approach"),
        )
        return {"ok": text}
    doc = {
        "job_id": job_id,
        "leg": k,
        "from": leg.from_id,
        "to": leg.to_id,
        "duration_s": leg.duration_s,
        "dt_s": dt_s,
        "joint_names": names,
        **smp,
    }
    doc.setdefault("tau", None)
    return {"ok": json.dumps(doc, allow_nan=False, separators=(",", ":"))}


def render_plot(result_json: str, task_json: str | None = None) -> Outcome:
    """The plan picture (PNG bytes) of a result document; with the job's task, the 3-D views
    draw the tool paths the legs sweep (the task's robot), else chords."""
    try:
        result = planner.PlanResult.from_dict(json.loads(result_json))
        robot = _robot(json.loads(task_json)["robot"]) if task_json is not None else None
        return {"ok": planner.plot_plan(result, robot=robot)}
    except planner.PlannerError as exc:
        return {"error": exc.as_dict()}


def render_view(result_json: str, task_json: str, db_path: str | None = None) -> Outcome:
    """The 3-D page (HTML text) of a job: :func:`planner.view_plan` with the task's robot and
    its ``cell`` objects. A cell mesh named by ``mesh_id`` is read from the store at
    ``db_path`` (left out without one); a stored robot's meshes are read from its mesh bundle
    (the folder the service wrote, the only one a task's ``package_dirs`` can name), else the
    robot is drawn from its URDF's primitive shapes or as capsules."""
    try:
        result = planner.PlanResult.from_dict(json.loads(result_json))
        task = json.loads(task_json)
        robot = _robot(task["robot"])
        objects = [o for o in task.get("cell") or [] if isinstance(o, dict)]
        refs = [m for _, m in mesh_refs({"cell": objects})]
        if refs and db_path is not None:
            meshes = load_meshes(lambda m: read_mesh_data(db_path, m), refs)
            cell = planner.cell_from_dict(objects, meshes=meshes)
        else:
            cell = planner.cell_from_dict([o for o in objects if o.get("type") != "mesh"])
        dirs = task["robot"].get("package_dirs") or []
        return {"ok": planner.view_plan(result, robot, cell=cell, package_dirs=dirs)}
    except planner.PlannerError as exc:
        return {"error": exc.as_dict()}


def program_document(
    task_json: str, result_json: str, fmt: str, period_s: float, max_samples: int
) -> Outcome:
    """A job's whole cycle as a controller program: URScript or CSV text
    (:func:`planner.cycle_setpoints` at ``period_s``).

    Returns ``{"ok": text}`` or ``{"error": detail}`` (a robot that URScript cannot drive,
    more set-points than ``max_samples``, a leg that cannot be re-timed).
    """
    try:
        result = planner.PlanResult.from_dict(json.loads(result_json))
        robot = _robot(json.loads(task_json)["robot"])
        setpoints = planner.cycle_setpoints(
            robot, result, planner.ExportParams(period_s=period_s), max_samples=max_samples
        )
        return {"ok": setpoints.urscript() if fmt == "urscript" else setpoints.csv()}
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
        return planner.process_pool(
            self.processes,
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
