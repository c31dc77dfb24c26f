"""The ``cycletime`` command.

Subcommands:

* ``transfer`` — the fastest rest-to-rest transfer between two joint configurations.

Bad input exits with status 2 and a one-line message on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from collections.abc import Sequence
from typing import Any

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
    tr.add_argument("--active", help="comma-separated names of the active joints")
    tr.add_argument(
        "--lock",
        action="append",
        type=_lock,
        default=[],
        metavar="NAME=VALUE",
        help="lock a joint at a value [rad or m] (repeatable)",
    )
    tr.add_argument("--tool", help="tool frame name")
    tr.add_argument(
        "--dt",
        type=float,
        default=0.004,
        help="trajectory sampling step for --json [s] (default 0.004)",
    )
    tr.add_argument("--n-via", type=int, default=None, help="number of Hermite via points")
    tr.add_argument("--evaluations", type=int, default=None, help="search budget")
    tr.add_argument("--json", action="store_true", help="print one JSON object")
    return parser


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
        if args.command == "transfer":
            return _transfer(args)
    except argparse.ArgumentTypeError as exc:
        return _fail(str(exc))
    except PlannerError as exc:
        return _fail(str(exc))
    except (OSError, ValueError) as exc:
        return _fail(str(exc))
    return _fail(f"unknown command {args.command!r}")


if __name__ == "__main__":
    raise SystemExit(main())
