"""Tests of the `cycletime` command line."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.cli import main


def test_transfer_json(capsys: pytest.CaptureFixture[str]) -> None:
    """`transfer --json` prints one object with times, params, verification and trajectory."""
    rc = main(
        [
            "transfer",
            "--robot",
            "arm3",
            "--from",
            "-0.5,0.1,0.2",
            "--to",
            "0.4,0.5,-0.3",
            "--evaluations",
            "80",
            "--dt",
            "0.01",
            "--json",
        ]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["duration_s"] <= out["line_duration_s"]
    assert set(out["verification"]) >= {"max_torque_ratio", "max_velocity_ratio", "ok"}
    assert out["verification"]["max_torque_ratio"] <= 1.005
    traj = out["trajectory"]
    assert set(traj) == {"t", "q", "qd", "qdd"}
    assert traj["t"][0] == 0.0
    assert traj["t"][-1] == pytest.approx(out["duration_s"], abs=1e-12)
    assert len(traj["q"]) == len(traj["t"]) and len(traj["q"][0]) == 3
    assert out["evaluations"] <= 80 and isinstance(out["params"], list)


def test_transfer_human_summary(capsys: pytest.CaptureFixture[str]) -> None:
    """Without --json it prints the optimized and straight-line times and the verification."""
    rc = main(["transfer", "--from", "0,0,0", "--to", "0.5,0.3,-0.2", "--evaluations", "40"])
    text = capsys.readouterr().out
    assert rc == 0
    assert "optimized" in text and "straight" in text and "verified     yes" in text


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--from", "0,0", "--to", "1,1,1"], "q_start"),
        (["--from", "0,0,0", "--to", "1,5,1"], "shoulder"),
        (["--from", "0,a,0", "--to", "1,1,1"], "--from"),
        (["--robot", "/no/such.urdf", "--from", "0,0,0", "--to", "1,1,1"], "not found"),
        (["--from", "0,0,0", "--to", "1,1,1", "--lock", "oops"], "NAME=VALUE"),
        (["--from", "0,0,0", "--to", "1,1,1", "--active", "waist,nope"], "nope"),
    ],
)
def test_bad_input_exits_with_one_line(
    capsys: pytest.CaptureFixture[str], args: list[str], needle: str
) -> None:
    """Bad input exits non-zero with a one-line message naming the problem, no traceback."""
    rc = main(["transfer", *args])
    err = capsys.readouterr().err.strip()
    assert rc != 0
    last = err.splitlines()[-1]
    assert needle in last and "error" in last  # the message is one line (after any usage)
    assert "Traceback" not in err


SMALL_TASK = {
    "robot": {"builtin": "arm3"},
    "points": [
        {"id": "a", "position": [0.95, -0.2, 0.45]},
        {"id": "b", "position": [0.95, 0.2, 0.45]},
        {"id": "c", "position": [0.95, 0.0, 0.65]},
        {"id": "d", "q": [0.3, 0.4, -0.9]},
    ],
    "start": {"q": [0.0, 0.3, -1.2]},
    "dwell_s": 0.1,
    "options": {"transfer": {"max_evaluations": 40}},
}


def test_plan_example_and_plot(tmp_path: Any, capsys: pytest.CaptureFixture[str]) -> None:
    """`plan` writes a result and a summary; `plot` draws it; `example` prints a valid task."""
    task = tmp_path / "task.json"
    task.write_text(json.dumps(SMALL_TASK))
    out = tmp_path / "result.json"
    rc = main(["plan", str(task), "-o", str(out), "--workers", "1"])
    err = capsys.readouterr().err
    assert rc == 0, err
    doc = json.loads(out.read_text())
    assert doc["order"][0] == "start" and len(doc["legs"]) == 4
    assert doc["cycle_time_s"] == pytest.approx(
        sum(leg["duration_s"] for leg in doc["legs"]) + 0.4, rel=1e-12
    )
    assert "minimum-time plan" in err and "saving" in err and "order: start" in err
    # One bar over the whole plan: its stages, ending at 100 % (never going back).
    bars = [line for line in err.splitlines() if line.startswith("cycletime: [")]
    assert bars and "100 % done" in bars[-1]
    percents = [int(line.split("]")[1].split("%")[0]) for line in bars]
    assert percents == sorted(percents)
    assert any(" matrix" in line for line in bars)
    png = tmp_path / "plan.png"
    assert main(["plot", str(out), "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    capsys.readouterr()
    assert main(["example", "plate"]) == 0
    example = json.loads(capsys.readouterr().out)
    assert len(example["points"]) == 20 and example["robot"] == {"builtin": "arm3"}


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["plan", "/no/such/task.json"], "No such file"),
        (["plan", "example:nope"], "unknown example"),
        (["example", "nope"], "unknown example"),
        (["plot", "/no/such/result.json"], "No such file"),
    ],
)
def test_plan_bad_input(capsys: pytest.CaptureFixture[str], args: list[str], needle: str) -> None:
    """Missing files and unknown examples exit 2 with one line."""
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert needle in err[-1] and "Traceback" not in "\n".join(err)


def test_plan_reports_bad_task_fields(tmp_path: Any, capsys: pytest.CaptureFixture[str]) -> None:
    """A malformed task names the field; an unreachable point names its id."""
    bad = dict(SMALL_TASK, points=[*SMALL_TASK["points"], {"id": "a", "q": [0, 0, 0]}])
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(bad))
    assert main(["plan", str(f), "--workers", "1"]) == 2
    assert "points[4].id" in capsys.readouterr().err
    far = dict(SMALL_TASK, points=[*SMALL_TASK["points"], {"id": "far", "position": [3, 0, 0]}])
    f.write_text(json.dumps(far))
    assert main(["plan", str(f), "--workers", "1"]) == 2
    assert "far" in capsys.readouterr().err


@pytest.mark.parametrize(
    "command",
    [
        [],
        ["transfer"],
        ["plan"],
        ["example"],
        ["plot"],
        ["export"],
        ["serve"],
        ["robot"],
        ["robot", "inspect"],
    ],
)
def test_help_text_shows_plain_percent_signs(
    capsys: pytest.CaptureFixture[str], command: list[str]
) -> None:
    """Every --help exits 0 and prints '%' as such: argparse does not %-format descriptions, so
    an escaped '%%' there would be printed doubled (and a bare '%' in a help= string would
    crash the formatter)."""
    assert main([*command, "--help"]) == 0
    out = capsys.readouterr().out
    assert "usage: cycletime" in out and "%%" not in out
    if command == ["plan"]:
        assert "savings [%]" in out


def _arm3_text() -> str:
    from importlib import resources

    return resources.files("planner").joinpath("robots/arm3.urdf").read_text("utf-8")


def test_plan_reads_urdf_file_relative_to_the_task_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """`plan cell/task.json` reads the task's robot.urdf_file from cell/, not from the current
    directory, and the result's robot is the file's."""
    cell = tmp_path / "cell"
    (cell / "robots").mkdir(parents=True)
    (cell / "robots" / "arm.urdf").write_text(_arm3_text())
    task = {
        "robot": {"urdf_file": "robots/arm.urdf", "tool_frame": "tool0"},
        "points": [{"id": "a", "q": [0.0, 0.3, -1.2]}, {"id": "b", "q": [0.4, 0.5, -0.9]}],
        "options": {"transfer": {"max_evaluations": 20}},
    }
    (cell / "task.json").write_text(json.dumps(task))
    monkeypatch.chdir(tmp_path)
    rc = main(["plan", "cell/task.json", "-o", "result.json", "--workers", "1", "--no-progress"])
    assert rc == 0, capsys.readouterr().err
    doc = json.loads((tmp_path / "result.json").read_text())
    assert doc["robot"]["name"] == "arm3" and doc["order"] == ["a", "b"]


def test_plan_with_a_missing_urdf_file_names_the_path(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A urdf_file that is not there exits 2 with one line naming robot.urdf_file and the path
    it was looked for at."""
    task = dict(SMALL_TASK, robot={"urdf_file": "arm.urdf"})
    (tmp_path / "task.json").write_text(json.dumps(task))
    assert main(["plan", str(tmp_path / "task.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0]
    assert "robot.urdf_file" in err[0] and str(tmp_path / "arm.urdf") in err[0]


def test_robot_inspect_prints_joints_frames_active_set_and_mass(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """`robot inspect arm3` prints each joint with its type, limits, active and tool-chain
    marks, the frames, the default active set and the total mass."""
    assert main(["robot", "inspect", "arm3"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert "robot        arm3 (root link base_link)" in lines
    assert "total mass   155 kg" in lines
    assert "tool frame   tool0 (default: the last link)" in lines
    row = next(line.split() for line in lines if line.strip().startswith("waist "))
    assert row == ["waist", "revolute", "-2.967", "2.967", "500", "3", "yes", "yes"]
    fixed = next(line.split() for line in lines if line.strip().startswith("wrist_fixed"))
    assert fixed == ["wrist_fixed", "fixed", "-", "-", "-", "-", "yes"]  # on the chain only
    assert "frames       base_link, waist, turret, shoulder" in out
    assert "default active joints  waist, shoulder, elbow" in out


def test_robot_inspect_json_file_tool_and_active(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`robot inspect FILE --tool F --active A,B --json` prints one object: the planner's
    inspection of that file with that tool frame and active set."""
    import planner

    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_arm3_text())
    args = ["robot", "inspect", str(urdf), "--tool", "forearm", "--active", "waist, elbow"]
    assert main([*args, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    expected = planner.inspect_robot(urdf, tool_frame="forearm", active_joints=["waist", "elbow"])
    assert doc == expected.as_dict()
    assert doc["active_joints"] == ["waist", "elbow"]
    assert doc["default_active_joints"] == ["waist", "shoulder", "elbow"]
    assert [j["name"] for j in doc["joints"] if j["on_tool_chain"]] == [
        "waist", "shoulder", "elbow",
    ]  # fmt: skip
    assert doc["total_mass_kg"] == pytest.approx(155.0)
    assert main(args) == 0
    assert "active joints          waist, elbow" in capsys.readouterr().out


def test_robot_inspect_notes_active_joints_off_the_tool_chain(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """An active joint that does not move the tool frame gets a note saying so."""
    assert main(["robot", "inspect", "arm3", "--tool", "upper_arm", "--active", "waist,elbow"]) == 0
    out = capsys.readouterr().out
    assert "note: active joint(s) elbow are not on the chain to upper_arm" in out


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--tool", "tool1"], "no frame named 'tool1'; did you mean 'tool0'? frames: base_link"),
        (["--active", "waist,sholder"], "did you mean 'shoulder'? movable joints: waist"),
    ],
)
def test_robot_inspect_bad_names_list_the_alternatives(
    capsys: pytest.CaptureFixture[str], args: list[str], needle: str
) -> None:
    """A misspelt --tool or --active name exits 2 with one line naming the closest match and
    listing what exists; a missing file names the path."""
    assert main(["robot", "inspect", "arm3", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
    assert main(["robot", "inspect", "/no/such/arm.urdf"]) == 2
    assert "/no/such/arm.urdf" in capsys.readouterr().err


def _ur5_cell(tmp_path: Path) -> Path:
    """A task file for the UR5 (arm joints active, wrist locked) naming its URDF by path."""
    from tests.app.conftest import UR5, UR5_ARM, UR5_WRIST
    from tests.helpers import vendor_urdf

    task = {
        "name": "ur5 cli",
        "robot": {
            "urdf_file": str(vendor_urdf(UR5)),
            "active_joints": UR5_ARM,
            "locked_joints": UR5_WRIST,
        },
        "points": [
            {"id": "p0", "q": [-1.2, -1.6, 1.0]},
            {"id": "p1", "q": [-0.8, -1.3, 0.8]},
            {"id": "p2", "q": [-0.4, -1.0, 0.6]},
        ],
        "dwell_s": 0.2,
        "options": {"transfer": {"max_evaluations": 30}},
    }
    path = tmp_path / "ur5.json"
    path.write_text(json.dumps(task))
    return path


def test_export_urscript_and_csv(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`export --task` writes a URScript program whose servoj set-points cover the cycle at the
    period (parsed back, dwell included) and a CSV at another period; `plot --task` draws the
    swept paths; without --task a UR5 result names what to give."""
    from tests.urscript import parse_urscript

    task = _ur5_cell(tmp_path)
    result = tmp_path / "result.json"
    assert main(["plan", str(task), "-o", str(result), "--workers", "1", "--no-progress"]) == 0
    cycle = json.loads(result.read_text())["cycle_time_s"]
    prog = tmp_path / "cycle.script"
    rc = main(["export", str(result), "--task", str(task), "-o", str(prog)])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert str(prog) in err and "0.002 s" in err
    parsed = parse_urscript(prog.read_text())
    assert parsed.period_s == 0.002
    assert len(parsed.setpoints) == math.ceil(cycle / 0.002 - 1e-9)
    assert parsed.setpoints.shape[1] == 6 and np.all(parsed.setpoints[:, 3:] == [-1.2, 0.7, 0.3])
    rc = main(["export", str(result), "--task", str(task), "--format", "csv", "--period", "0.008"])
    out = capsys.readouterr().out.splitlines()
    assert rc == 0 and out[0].startswith("t_s,q_shoulder_pan_joint,")
    assert len(out) - 1 == math.ceil(cycle / 0.008 - 1e-9) + 1
    png = tmp_path / "plan.png"
    assert main(["plot", str(result), "--task", str(task), "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    capsys.readouterr()
    assert main(["export", str(result)]) == 2
    err = capsys.readouterr().err.strip()
    assert "--task" in err and len(err.splitlines()) == 1


def test_export_of_a_builtin_robot_needs_no_task(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A plan of the built-in arm exports to CSV by itself; URScript explains it needs six
    joints; a bad period names the field."""
    task = tmp_path / "task.json"
    task.write_text(json.dumps(SMALL_TASK))
    result = tmp_path / "result.json"
    assert main(["plan", str(task), "-o", str(result), "--workers", "1", "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["export", str(result), "--format", "csv", "--period", "0.05"]) == 0
    rows = capsys.readouterr().out.splitlines()
    assert rows[0].split(",")[:4] == ["t_s", "q_waist", "q_shoulder", "q_elbow"]
    assert main(["export", str(result)]) == 2
    assert "6 joints" in capsys.readouterr().err
    assert main(["export", str(result), "--period", "0"]) == 2
    assert "period_s" in capsys.readouterr().err


def test_version(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    """`cycletime --version` prints the installed package's version; a bare checkout (not
    installed) falls back to pyproject.toml's."""
    import tomllib
    from importlib import metadata

    from app.core import version as v

    assert main(["--version"]) == 0
    assert capsys.readouterr().out == f"cycletime {metadata.version('cycletime')}\n"

    def missing(name: str) -> str:
        raise metadata.PackageNotFoundError(name)

    monkeypatch.setattr(metadata, "version", missing)
    pyproject = Path(__file__).resolve().parents[2] / "pyproject.toml"
    expected = tomllib.loads(pyproject.read_text())["project"]["version"]
    assert v.version.__wrapped__() == expected
