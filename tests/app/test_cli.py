"""Tests of the `cycletime` command line."""

from __future__ import annotations

import json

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
