"""The ``cycletime`` command.

Subcommands:

* ``transfer`` — the fastest rest-to-rest transfer between two joint configurations.
* ``plan`` — plan a whole task document: the minimum-cycle-time order and its verified legs.
* ``example`` — print a built-in example task (``plate``, ``door``, ``panel-N``, ``ur5-panel``).
* ``plot`` — draw a plan result: points and swept tool paths in 3-D, limit usage over the cycle.
* ``view`` — a plan result as one offline HTML page: the robot replaying the cycle in 3-D.
* ``export`` — a plan result as a controller program: URScript (``servoj`` at the controller
  period) or CSV joint set-points.
* ``robot inspect`` — what a URDF holds: joints and limits, frames, the tool chain, mass.
* ``serve`` — run the REST service (settings from ``CYCLETIME_*`` environment variables).

Bad input exits with status 2 and a one-line message on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import sys
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from app.core.version import version
from planner import PlanCallbacks, PlanProgress

if TYPE_CHECKING:
    from planner import PlanResult, Robot, Task

__all__ = ["main"]

_VALUE_OPTIONS = ("--from", "--to")


def _floats(text: str, name: str) -> list[float]:
    try:
        vals = [float(x) for x in text.replace(" ", "").split(",") if x != ""]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{name}: expected comma-separated numbers (rad), got {text!r}"
        ) from None
    if not vals:
        raise argparse.ArgumentTypeError(f"{name}: no values given")
    return vals


def _lock(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        if not sep or not name:
            raise ValueError
        return name, float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--lock expects NAME=VALUE, got {text!r}") from None


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cycletime",
        description="Minimum cycle time planning for drilling and spot-welding robots.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    parser.add_argument(
        "--version", action="version", version=f"cycletime {version()}", help="print the version"
    )
    sub = parser.add_subparsers(dest="command", required=True)
    tr = sub.add_parser(
        "transfer",
        help="fastest rest-to-rest transfer between two configurations",
        description="Optimize the Hermite transfer path between two joint configurations and "
        "print the optimized and straight-line times [s] and the verification.",
    )
    tr.add_argument("--robot", default="arm3", help="built-in robot name or URDF file [arm3]")
    tr.add_argument(
        "--from",
        dest="q_from",
        required=True,
        metavar="Q",
        help="start configuration, comma-separated [rad or m]",
    )
    tr.add_argument(
        "--to",
        dest="q_to",
        required=True,
        metavar="Q",
        help="goal configuration, comma-separated [rad or m]",
    )
    _joint_arguments(tr)
    tr.add_argument(
        "--dt",
        type=float,
        default=0.004,
        help="trajectory sampling step for --json [s] (default 0.004)",
    )
    tr.add_argument("--n-via", type=int, default=None, help="number of Hermite via points")
    tr.add_argument("--evaluations", type=int, default=None, help="search budget")
    tr.add_argument("--json", action="store_true", help="print one JSON object")

    pl = sub.add_parser(
        "plan",
        help="plan a task (JSON task document) for minimum cycle time",
        description="Plan a task: IK of the points, the T_ij matrix of optimized transfers, "
        "the GA / Held-Karp sequence, the baselines and the verified legs. Prints a summary "
        "(cycle times [s], savings [%], stage timings) on stderr and writes the result. "
        "A robot.urdf_file in the task is read relative to the task file's directory.",
    )
    pl.add_argument("task", help="task JSON file, or example:NAME for a built-in example")
    pl.add_argument("-o", "--output", help="write the result JSON here (default: stdout)")
    pl.add_argument(
        "--workers",
        type=int,
        default=None,
        help="worker processes for the T_ij fill (default: one per core; 1 = serial)",
    )
    pl.add_argument(
        "--trajectories", action="store_true", help="include every leg's sampled trajectory"
    )
    pl.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")

    ex = sub.add_parser("example", help="print a built-in example task document")
    ex.add_argument(
        "name",
        help="example name: plate, door, panel-N (N holes, e.g. panel-245), ur5-panel or "
        "ur5-panel-N (six-axis drilling along the surface normals)",
    )

    pt = sub.add_parser(
        "plot", help="draw a plan result to a PNG", description="Draw a result JSON of `plan`."
    )
    pt.add_argument("result", help="result JSON file written by `cycletime plan`")
    pt.add_argument("-o", "--output", default="plan.png", help="PNG file [plan.png]")
    pt.add_argument("--dpi", type=int, default=110, help="resolution [dots per inch]")
    _robot_arguments(pt, "to draw the swept tool paths (default: chords between the points)")

    vw = sub.add_parser(
        "view",
        help="a plan result as a 3-D page (HTML) replaying the cycle",
        description="Write one self-contained HTML page (works offline) that shows the robot, "
        "the cell, the points with their axes and the tool path of every leg, and replays the "
        "cycle (the verified legs, dwell included) with play/pause, speed and a scrubber.",
    )
    vw.add_argument("result", help="result JSON file written by `cycletime plan`")
    vw.add_argument("-o", "--output", default="cycle.html", help="HTML file [cycle.html]")
    vw.add_argument(
        "--package-dir",
        action="append",
        default=[],
        metavar="DIR",
        help="folder that the URDF's package:// mesh paths resolve against (repeatable; the "
        "URDF's own folder and its ancestors named like the package are tried too)",
    )
    vw.add_argument(
        "--cell",
        metavar="JSON",
        help="the cell's objects to draw: a JSON list, or a task document with a 'cell' "
        "(default: the --task file's cell)",
    )
    _robot_arguments(vw, "the plan was made with")

    xp = sub.add_parser(
        "export",
        help="write a plan result as a URScript program or CSV set-points",
        description="Replay a plan's whole cycle (legs as planned and verified, dwell "
        "included) as joint set-points every --period seconds: a URScript program (one servoj "
        "per controller period, after a movej to the start; UR e-Series 0.002 s, CB3 0.008 s) "
        "or CSV (t [s], q [rad or m], qd [rad/s or m/s], tool position [m] and approach axis, "
        "segment) for any other controller.",
    )
    xp.add_argument("result", help="result JSON file written by `cycletime plan`")
    xp.add_argument(
        "--format", choices=("urscript", "csv"), default="urscript", help="output [urscript]"
    )
    xp.add_argument(
        "--period",
        type=float,
        default=0.002,
        help="set-point period [s] (default 0.002, UR e-Series; 0.008 for a CB3)",
    )
    xp.add_argument(
        "--joints",
        metavar="J1,J2,...",
        help="the controller's joints in its order (default: the URDF's, locked ones at their "
        "values)",
    )
    xp.add_argument("-o", "--output", help="write the program here (default: stdout)")
    _robot_arguments(xp, "the plan was made with")

    rb = sub.add_parser(
        "robot",
        help="look at a robot model",
        description="Look at a robot model before writing a task for it.",
    )
    rb_sub = rb.add_subparsers(dest="robot_command", required=True)
    ri = rb_sub.add_parser(
        "inspect",
        help="joints, limits, frames, tool chain and mass of a URDF",
        description="Print a URDF's joints (type, position limits [rad or m], effort [N·m or N] "
        "and velocity [rad/s or m/s] limits as the URDF gives them, whether active, whether on "
        "the chain from the root link to the tool frame), its frames (what --tool and a task's "
        "tool_frame may name), the default active joints and the total mass.",
    )
    ri.add_argument("urdf", metavar="URDF", help="URDF file, or a built-in robot name (arm3)")
    ri.add_argument("--tool", metavar="FRAME", help="tool frame (default: the last link)")
    ri.add_argument(
        "--active", metavar="J1,J2", help="comma-separated active joints to check and mark"
    )
    ri.add_argument("--json", action="store_true", help="print one JSON object")

    sv = sub.add_parser(
        "serve",
        help="run the REST service",
        description="Serve the REST API (OpenAPI docs at /docs) with uvicorn. Settings come from "
        "CYCLETIME_* environment variables (CYCLETIME_DATA_DIR, CYCLETIME_WORKERS, "
        "CYCLETIME_API_KEY, ...).",
    )
    sv.add_argument("--host", default="127.0.0.1", help="interface to listen on [127.0.0.1]")
    sv.add_argument("--port", type=int, default=8000, help="TCP port [8000]")
    return parser


def _joint_arguments(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """--active / --lock / --tool: which joints move, which are locked, the tool frame."""
    parser.add_argument("--active", help="comma-separated names of the active joints")
    parser.add_argument(
        "--lock",
        action="append",
        type=_lock,
        default=[],
        metavar="NAME=VALUE",
        help="lock a joint at a value [rad or m] (repeatable)",
    )
    parser.add_argument("--tool", help="tool frame name")


def _robot_arguments(parser: argparse.ArgumentParser, what: str) -> None:
    """--task / --robot / --active / --lock / --tool: the robot of a plan result."""
    g = parser.add_argument_group(
        "robot",
        f"The robot {what}: the task file that was planned (--task), or a built-in robot name "
        "or URDF with the same joints, locks and tool as planned. A plan of a built-in robot "
        "with its default options needs none of these.",
    )
    g.add_argument("--task", help="task JSON file of the plan (its robot is used)")
    g.add_argument("--robot", help="built-in robot name or URDF file")
    _joint_arguments(g)


def _join_negative_values(argv: list[str]) -> list[str]:
    """Let ``--from -0.5,1`` work: argparse would read the value as an option."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        tok = argv[i]
        if tok in _VALUE_OPTIONS and i + 1 < len(argv):
            out.append(f"{tok}={argv[i + 1]}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out


def _fail(message: str) -> int:
    print(f"cycletime: error: {message}", file=sys.stderr)
    return 2


def _transfer(args: argparse.Namespace) -> int:
    import numpy as np

    from planner import (
        BUILTIN_ROBOTS,
        TransferParams,
        load_builtin_robot,
        load_robot,
        optimize_transfer,
    )

    q_from = _floats(args.q_from, "--from")
    q_to = _floats(args.q_to, "--to")
    if not (math.isfinite(args.dt) and 1e-4 <= args.dt <= 1.0):
        return _fail(f"--dt must be within [0.0001, 1] s, got {args.dt!r}")
    options: dict[str, Any] = {
        "active_joints": args.active.split(",") if args.active else None,
        "locked_joints": dict(args.lock) or None,
        "tool_frame": args.tool,
    }
    if args.robot in BUILTIN_ROBOTS:
        robot = load_builtin_robot(args.robot, **options)
    else:
        robot = load_robot(args.robot, **options)
    kw: dict[str, Any] = {}
    if args.n_via is not None:
        kw["n_via"] = args.n_via
    if args.evaluations is not None:
        kw["max_evaluations"] = args.evaluations
    params = TransferParams(**kw)
    res = optimize_transfer(robot, np.array(q_from), np.array(q_to), params)
    if not res.ok:
        return _fail(res.message)
    ver = res.timing.verification
    if args.json:
        out: dict[str, Any] = {
            "robot": robot.name,
            "joint_names": list(robot.joint_names),
            "q_from": q_from,
            "q_to": q_to,
            "duration_s": res.duration_s,
            "line_duration_s": res.line_duration_s,
            "saving": res.saving,
            "n_via": res.n_via,
            "params": res.params.tolist(),
            "evaluations": res.evaluations,
            "wall_time_s": res.wall_time_s,
            "verification": ver.as_dict() if ver else None,
        }
        traj = res.timing.trajectory
        if traj is not None:
            out["trajectory"] = traj.sample(args.dt).as_dict()
        else:
            out["trajectory"] = {
                "t": [0.0],
                "q": [q_from],
                "qd": [[0.0] * robot.dof],
                "qdd": [[0.0] * robot.dof],
            }
        json.dump(out, sys.stdout)
        sys.stdout.write("\n")
        return 0
    print(f"robot        {robot.name} ({', '.join(robot.joint_names)})")
    print(
        f"optimized    {res.duration_s:.4f} s   (K = {res.n_via}, "
        f"{res.evaluations} evaluations, {res.wall_time_s:.3f} s wall)"
    )
    print(f"straight     {res.line_duration_s:.4f} s")
    print(f"saving       {100 * res.saving:.2f} %")
    if ver is not None:
        print(
            f"verified     {'yes' if ver.ok else 'NO'} at {1e3 * ver.dt_s:g} ms: "
            f"max torque {100 * ver.max_torque_ratio:.2f} %, "
            f"max velocity {100 * ver.max_velocity_ratio:.2f} % of the limits"
        )
    return 0


class _ProgressBar(PlanCallbacks):
    """The plan's callbacks for a terminal: one progress bar on stderr over the whole plan
    (:class:`planner.PlanProgress`: the share of the plan done, which never goes back, the
    stage, the time left), one redrawn line when stderr is a terminal, else sparse lines."""

    def __init__(self, enabled: bool) -> None:
        super().__init__()
        self.enabled = enabled
        self.tty = sys.stderr.isatty()
        self.last = -1.0
        self.shown_stage = ""

    def on_plan_progress(self, progress: PlanProgress) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        done = progress.stage == "done"
        changed = progress.stage != self.shown_stage
        if not done and not changed and now - self.last < (0.2 if self.tty else 5.0):
            return
        self.last, self.shown_stage = now, progress.stage
        width = 30
        filled = round(width * progress.fraction)
        bar = "#" * filled + "-" * (width - filled)
        stage = progress.stage
        if progress.round and stage in ("matrix", "sequencing"):
            stage = f"{stage} (round {progress.round})"
        pairs = ""
        if progress.pairs_total:
            pairs = f", {progress.pairs_done}/{progress.pairs_total} pairs"
        left = "" if progress.eta_s is None or done else f", ~{_duration(progress.eta_s)} left"
        line = (
            f"cycletime: [{bar}] {100 * progress.fraction:3.0f} % {stage}{pairs}, "
            f"{_duration(progress.elapsed_s)}{left}"
        )
        if self.tty:
            print("\r" + line.ljust(100), end="", file=sys.stderr, flush=True)
            if done:
                print(file=sys.stderr, flush=True)
        else:
            print(line, file=sys.stderr, flush=True)


def _duration(s: float) -> str:
    """Seconds as ``42 s`` or ``3 min 05 s``."""
    s = max(s, 0.0)
    if s < 60.0:
        return f"{s:.0f} s"
    m, sec = divmod(round(s), 60)
    return f"{m} min {sec:02d} s"


def _load_task(arg: str) -> Task:
    """The task of ``plan``'s argument: a JSON file (its ``robot.urdf_file`` read relative to
    the file's directory) or ``example:NAME``."""
    from planner import Task, example_task

    if arg.startswith("example:"):
        return Task.from_dict(example_task(arg.split(":", 1)[1]))
    with open(arg, encoding="utf-8") as fh:
        try:
            doc = json.load(fh)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{arg}: not valid JSON: {exc}") from None
    return Task.from_dict(doc, base_dir=os.path.dirname(os.path.abspath(arg)))


def _plan(args: argparse.Namespace) -> int:
    from planner import Task, make_executor, plan

    task = _load_task(args.task)
    if args.trajectories:
        doc = task.as_dict()
        doc["options"]["output"]["trajectories"] = True
        task = Task.from_dict(doc)
    if args.workers is not None and args.workers < 1:
        return _fail(f"--workers must be >= 1, got {args.workers}")
    bar = _ProgressBar(not args.no_progress)
    executor = make_executor(args.workers)
    try:
        result = plan(task, executor=executor, callbacks=bar)
    finally:
        executor.shutdown(wait=True, cancel_futures=True)
    text = json.dumps(result.as_dict(), allow_nan=False)
    if args.output:
        with open(args.output, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    else:
        sys.stdout.write(text + "\n")
    print(result.summary(), file=sys.stderr)
    order = " ".join(result.order)
    print(f"  order: {order}", file=sys.stderr)
    if args.output:
        print(f"  result written to {args.output}", file=sys.stderr)
    return 0


def _example(args: argparse.Namespace) -> int:
    from planner import example_task

    json.dump(example_task(args.name), sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


def _load_result(path: str) -> PlanResult:
    from planner import PlanResult

    with open(path, encoding="utf-8") as fh:
        try:
            doc = json.load(fh)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not valid JSON: {exc}") from None
    return PlanResult.from_dict(doc)


def _result_robot(args: argparse.Namespace, result: PlanResult, *, required: bool) -> Robot | None:
    """The robot of a plan result, from --task or --robot (with --active, --lock, --tool), or
    the built-in robot the result names when its fingerprint matches; ``None`` if none given
    and not ``required``."""
    from planner import BUILTIN_ROBOTS, load_builtin_robot, load_robot, robot_from_spec

    if args.task and args.robot:
        raise ValueError("give --task or --robot, not both")
    if args.task:
        if args.active or args.lock or args.tool:
            raise ValueError("--active, --lock and --tool go with --robot; --task has its robot")
        return robot_from_spec(_load_task(args.task).robot)
    options: dict[str, Any] = {
        "active_joints": args.active.split(",") if args.active else None,
        "locked_joints": dict(args.lock) or None,
        "tool_frame": args.tool,
    }
    if args.robot:
        if args.robot in BUILTIN_ROBOTS:
            return load_builtin_robot(args.robot, **options)
        return load_robot(args.robot, **options)
    if result.robot.name in BUILTIN_ROBOTS:
        robot = load_builtin_robot(result.robot.name, **options)
        if robot.fingerprint == result.robot.fingerprint:
            return robot
    if required:
        raise ValueError(
            f"the result's robot {result.robot.name!r} is not a built-in robot with its default "
            "options: name the task file that was planned (--task TASK.json) or the robot "
            "(--robot URDF --active ... --lock ... --tool ...)"
        )
    return None


def _plot(args: argparse.Namespace) -> int:
    from planner import save_plan_plot

    result = _load_result(args.result)
    robot = _result_robot(args, result, required=False)
    save_plan_plot(result, args.output, dpi=args.dpi, robot=robot)
    print(f"cycletime: plan picture written to {args.output}", file=sys.stderr)
    return 0


def _view(args: argparse.Namespace) -> int:
    from planner import BUILTIN_ROBOTS, view_plan

    result = _load_result(args.result)
    robot = _result_robot(args, result, required=True)
    assert robot is not None
    urdf_dir: str | None = None
    cell_doc: Any = None
    cell_dir: str | None = None
    if args.robot and args.robot not in BUILTIN_ROBOTS:
        urdf_dir = os.path.dirname(os.path.abspath(args.robot))
    if args.task and not args.task.startswith("example:"):
        with open(args.task, encoding="utf-8") as fh:
            task_doc = json.load(fh)
        cell_dir = os.path.dirname(os.path.abspath(args.task))
        urdf_file = (task_doc.get("robot") or {}).get("urdf_file")
        if isinstance(urdf_file, str):
            urdf_dir = os.path.dirname(os.path.join(cell_dir, urdf_file))
        cell_doc = task_doc.get("cell")
    if args.cell:
        with open(args.cell, encoding="utf-8") as fh:
            try:
                cell_doc = json.load(fh)
            except json.JSONDecodeError as exc:
                raise ValueError(f"{args.cell}: not valid JSON: {exc}") from None
        if isinstance(cell_doc, dict):
            cell_doc = cell_doc.get("cell", [])
        cell_dir = os.path.dirname(os.path.abspath(args.cell))
    page = view_plan(
        result,
        robot,
        cell=cell_doc or (),
        cell_dir=cell_dir,
        package_dirs=args.package_dir,
        urdf_dir=urdf_dir,
    )
    with open(args.output, "w", encoding="utf-8") as fh:
        fh.write(page)
    print(
        f"cycletime: 3-D view of the {result.cycle_time_s:.3f} s cycle "
        f"({len(page) / 1e6:.2f} MB, opens offline in a browser) written to {args.output}",
        file=sys.stderr,
    )
    return 0


def _export(args: argparse.Namespace) -> int:
    from planner import ExportParams, cycle_setpoints

    result = _load_result(args.result)
    robot = _result_robot(args, result, required=True)
    assert robot is not None
    joints = [j for j in args.joints.replace(" ", "").split(",") if j] if args.joints else None
    params = ExportParams(period_s=args.period, joints=tuple(joints) if joints else None)
    setpoints = cycle_setpoints(robot, result, params)
    text = setpoints.urscript() if args.format == "urscript" else setpoints.csv()
    if args.output:
        with open(args.output, "w", encoding="utf-8") as fh:
            fh.write(text)
        print(
            f"cycletime: {args.format} of the {setpoints.cycle_time_s:.3f} s cycle, "
            f"{setpoints.n_samples} set-points every {setpoints.period_s:g} s "
            f"({', '.join(setpoints.joint_names)}), written to {args.output}",
            file=sys.stderr,
        )
    else:
        sys.stdout.write(text)
    return 0


def _limit(x: float | None) -> str:
    return "-" if x is None else f"{x:g}"


def _robot(args: argparse.Namespace) -> int:
    from planner import BUILTIN_ROBOTS, inspect_robot, load_builtin_robot

    if args.robot_command != "inspect":
        return _fail(f"unknown robot command {args.robot_command!r}")
    urdf = load_builtin_robot(args.urdf).urdf if args.urdf in BUILTIN_ROBOTS else args.urdf
    active = [a for a in args.active.replace(" ", "").split(",") if a] if args.active else None
    info = inspect_robot(urdf, tool_frame=args.tool, active_joints=active)
    if args.json:
        json.dump(info.as_dict(), sys.stdout)
        sys.stdout.write("\n")
        return 0
    print(f"robot        {info.name} (root link {info.root_link})")
    print(f"total mass   {info.total_mass_kg:.6g} kg")
    print(f"tool frame   {info.tool_frame}{'' if args.tool else ' (default: the last link)'}")
    rows = [
        (
            j.name,
            j.type + (" (mimic)" if j.mimic else ""),
            _limit(j.lower),
            _limit(j.upper),
            _limit(j.effort),
            _limit(j.velocity),
            "yes" if j.active else "",
            "yes" if j.on_tool_chain else "",
        )
        for j in info.joints
    ]
    head = ("joint", "type", "lower", "upper", "effort", "velocity", "active", "tool chain")
    widths = [max(len(r[k]) for r in [head, *rows]) for k in range(len(head))]
    print("joints       (limits as the URDF gives them: rad or m, N·m or N, rad/s or m/s)")
    for r in [head, *rows]:
        cells = [
            c.ljust(w) if k < 2 or k > 5 else c.rjust(w)
            for k, (c, w) in enumerate(zip(r, widths, strict=True))
        ]
        print("  " + "  ".join(cells).rstrip())
    print(f"frames       {', '.join(info.frames)}")
    print(
        f"default active joints  {', '.join(info.default_active_joints) or 'none'} "
        "(the movable joints on the chain to the tool frame, mimic joints excepted)"
    )
    if active is not None:
        print(f"active joints          {', '.join(info.active_joints)}")
    if info.active_off_chain:
        print(
            f"note: active joint(s) {', '.join(info.active_off_chain)} are not on the chain to "
            f"{info.tool_frame}: they move no task point (lock them, or name another --tool)"
        )
    return 0


def _serve(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    if not 0 < args.port < 65536:
        return _fail(f"--port must be in 1..65535, got {args.port}")
    try:
        from app.serve import serve

        return serve(args.host, args.port)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(x) for x in first.get("loc", ())) or "settings"
        return _fail(f"bad setting CYCLETIME_{where.upper()}: {first.get('msg')}")


_COMMANDS = {
    "transfer": _transfer,
    "plan": _plan,
    "example": _example,
    "plot": _plot,
    "view": _view,
    "export": _export,
    "robot": _robot,
    "serve": _serve,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``cycletime`` console script; returns the exit status."""
    from planner import PlannerError

    raw = list(sys.argv[1:] if argv is None else argv)
    parser = _parser()
    try:
        args = parser.parse_args(_join_negative_values(raw))
    except SystemExit as exc:
        return int(exc.code or 0)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    try:
        command = _COMMANDS.get(args.command)
        if command is not None:
            return command(args)
    except argparse.ArgumentTypeError as exc:
        return _fail(str(exc))
    except PlannerError as exc:
        return _fail(str(exc))
    except (OSError, ValueError) as exc:
        return _fail(str(exc))
    except KeyboardInterrupt:
        return _fail("interrupted")
    return _fail(f"unknown command {args.command!r}")


if __name__ == "__main__":
    raise SystemExit(main())
