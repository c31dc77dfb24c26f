"""Tests of the 3-D cycle page (planner.outputs.view): its data against the verified cycle, its
geometry kinds, and the page itself in headless Chromium, offline.

The browser checks (skipped where Debian's chromium is not installed): the page draws on a
WebGL canvas (SwiftShader, no GPU), makes no request but for itself and the ``blob:`` URLs it
makes, logs nothing to the console and records no error, its animation lasts the plan's cycle
time (1e-6 s), and at sample times the robot's joints are where pinocchio puts them for the
set-points :func:`planner.cycle_setpoints` replays (float32: 1e-5).
"""

from __future__ import annotations

import base64
import html as html_lib
import itertools
import json
import re
import shutil
import struct
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose

import planner
from planner import (
    ExportParams,
    PlannerError,
    PlanResult,
    Robot,
    cycle_setpoints,
    load_robot,
    view_plan,
)
from planner.cell.shapes import cell_from_dict
from planner.outputs.view import _decimate, _resolve
from tests.helpers import vendor_urdf

CHEAP = {"transfer": {"max_evaluations": 30}, "sequencer": {"seed": 1}}
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None,
    reason="Debian's chromium is not installed (apt-get install -y chromium; .ci/run does)",
)


@pytest.fixture(scope="module")
def arm3_plan() -> PlanResult:
    """Four holes on the built-in arm, a closed tour with a 0.3 s dwell at each."""
    return planner.plan(
        {
            "name": "arm3 view",
            "robot": {"builtin": "arm3"},
            "points": [
                {"id": f"h{k}", "position": [0.9, -0.3 + 0.2 * k, 0.4 + 0.05 * (k % 2)]}
                for k in range(4)
            ],
            "return_to_start": True,
            "dwell_s": 0.3,
            "options": CHEAP,
        }
    )


@pytest.fixture(scope="module")
def erd_share() -> Path:
    """The folder holding example-robot-data's package folder (``package://`` resolves here)."""
    return vendor_urdf("ur_description/urdf/ur5_robot.urdf").parents[4]


def _stl(path: Path) -> Path:
    """A binary STL of a unit tetrahedron."""
    v = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
    tris = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    out = bytearray(b"\0" * 80 + struct.pack("<I", len(tris)))
    for t in tris:
        out += struct.pack("<3f", 0, 0, 0)
        for i in t:
            out += struct.pack("<3f", *v[i])
        out += b"\0\0"
    path.write_bytes(bytes(out))
    return path


@pytest.fixture(scope="module")
def cell(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, ...]:
    """A plate behind the holes, a post, a ball, a capsule, a floor and a mesh jig."""
    d = tmp_path_factory.mktemp("cell")
    _stl(d / "jig.stl")
    return cell_from_dict(
        [
            {"name": "plate", "type": "box", "size": [0.04, 1.0, 0.5], "xyz": [1.0, 0.0, 0.45]},
            {
                "name": "post",
                "type": "cylinder",
                "radius": 0.05,
                "length": 0.8,
                "xyz": [0.5, 0.7, 0.4],
            },
            {"name": "ball", "type": "sphere", "radius": 0.08, "xyz": [0.5, -0.7, 0.08]},
            {
                "name": "bar",
                "type": "capsule",
                "radius": 0.03,
                "length": 0.5,
                "xyz": [0.7, 0.0, 0.05],
                "rpy": [0.0, 1.5708, 0.0],
            },
            {"name": "floor", "type": "halfspace", "normal": [0, 0, 1], "offset": 0},
            {
                "name": "jig",
                "type": "mesh",
                "file": "jig.stl",
                "scale": 0.2,
                "xyz": [0.6, -0.5, 0.0],
            },
        ],
        base_dir=d,
    )


def _data(page: str) -> dict[str, Any]:
    m = re.search(r'<script type="application/json" id="cycle-data">(.*?)</script>', page, re.S)
    assert m is not None
    out: dict[str, Any] = json.loads(m.group(1))
    return out


def _f32(b64: str, *shape: int) -> np.ndarray[Any, np.dtype[np.float32]]:
    return np.frombuffer(base64.b64decode(b64), dtype="<f4").reshape(shape)


def _fk(robot: Robot, q: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    """(m, njoints - 1, 7) joint poses by pinocchio, independently of the page builder."""
    import pinocchio as pin

    data = robot.model.createData()
    out = []
    for qi in robot.to_pinocchio_q(q):
        pin.forwardKinematics(robot.model, data, qi)
        out.append(
            [
                [*data.oMi[j].translation, *pin.Quaternion(data.oMi[j].rotation).coeffs()]
                for j in range(1, robot.model.njoints)
            ]
        )
    return np.array(out)


def _same_rotation(qa: np.ndarray[Any, Any], qb: np.ndarray[Any, Any], atol: float) -> None:
    """Unit quaternions (..., 4) equal up to sign."""
    dots = np.abs(np.sum(qa * qb, axis=-1))
    assert_allclose(dots, 1.0, atol=atol)


# --------------------------------------------------------------------------------------------
# The page's data


def test_the_animation_replays_the_verified_cycle(arm3: Robot, arm3_plan: PlanResult) -> None:
    """Duration = cycle_time_s; every frame is the joints' poses (pinocchio) at the set-points
    of cycle_setpoints at the page's period, the tool point its tool position; the timeline's
    segments tile [0, duration]."""
    d = _data(view_plan(arm3_plan, arm3))
    assert abs(d["duration_s"] - arm3_plan.cycle_time_s) < 1e-6
    fr = d["frames"]
    assert fr["period_s"] == pytest.approx(1.0 / 30.0)
    sp = cycle_setpoints(
        arm3, arm3_plan, ExportParams(period_s=fr["period_s"], joints=arm3.joint_names)
    )
    assert fr["n"] == sp.n_samples and (fr["n"] - 1) * fr["period_s"] >= d["duration_s"] - 1e-9
    poses = _f32(fr["poses"], fr["n"], fr["n_joints"], 7)
    ref = _fk(arm3, sp.q)
    assert_allclose(poses[..., :3], ref[..., :3], atol=1e-6)
    _same_rotation(poses[..., 3:].astype(float), ref[..., 3:], 1e-6)
    assert_allclose(_f32(fr["tool"], fr["n"], 3), sp.tool.position_m, atol=1e-6)
    segs = d["segments"]
    assert segs[0]["start"] == 0.0 and abs(segs[-1]["end"] - d["duration_s"]) < 1e-12
    for a, b in itertools.pairwise(segs):
        assert a["end"] == b["start"]
    assert [s["leg"] for s in segs if s["kind"] == "leg"] == list(range(len(arm3_plan.legs)))
    assert sum(s["kind"] == "dwell" for s in segs) == len(arm3_plan.points)


def test_leg_paths_are_the_swept_tool_paths(arm3: Robot, arm3_plan: PlanResult) -> None:
    """Each leg's path runs from the tool at q_from to the tool at q_to; the colours span the
    leg-time scale (the slowest leg at its top)."""
    d = _data(view_plan(arm3_plan, arm3))
    assert len(d["legs"]) == len(arm3_plan.legs)
    for leg, typed in zip(d["legs"], arm3_plan.legs, strict=True):
        xyz = _f32(leg["path"], leg["n"], 3)
        ends = planner.forward_position(arm3, np.array([typed.q_from, typed.q_to]))
        assert_allclose(xyz[[0, -1]], ends, atol=1e-6)
    slowest = max(range(len(d["legs"])), key=lambda k: d["legs"][k]["duration_s"])
    assert d["legs"][slowest]["color"] == d["scale"][-1]
    assert d["leg_time_s"] == [
        min(x.duration_s for x in arm3_plan.legs),
        max(x.duration_s for x in arm3_plan.legs),
    ]


def test_long_cycles_are_sampled_within_max_frames(arm3: Robot, arm3_plan: PlanResult) -> None:
    """A frame budget lengthens the period; the duration stays exact."""
    d = _data(view_plan(arm3_plan, arm3, max_frames=20))
    assert d["frames"]["n"] <= 21
    assert abs(d["duration_s"] - arm3_plan.cycle_time_s) < 1e-6


def test_builtin_robot_is_drawn_by_its_collision_shapes(arm3: Robot, arm3_plan: PlanResult) -> None:
    """arm3 has no visual meshes but collision cylinders: those are drawn."""
    d = _data(view_plan(arm3_plan, arm3))
    assert d["geometry"] == "collision shapes"


def test_a_robot_without_geometry_is_drawn_as_capsules() -> None:
    """arm3 without its collision elements has no geometry at all: capsules between joint
    origins, a ball per joint, a base."""
    import re
    from importlib import resources

    text = resources.files("planner").joinpath("robots/arm3.urdf").read_text("utf-8")
    bare_text = re.sub(r"<collision>.*?</collision>", "", text, flags=re.S)
    doc = {
        "robot": {"urdf": bare_text},
        "points": [{"id": f"h{k}", "position": [0.9, -0.2 + 0.2 * k, 0.45]} for k in range(3)],
        "options": CHEAP,
    }
    arm3 = load_robot(bare_text)
    d = _data(view_plan(planner.plan(doc, robot=arm3), arm3))
    assert d["geometry"] == "link capsules"
    types = [p["type"] for p in d["robot_parts"]]
    assert types.count("sphere") == arm3.dof and "cylinder" in types
    assert {p["body"] for p in d["robot_parts"]} == set(range(arm3.dof + 1))


def test_ur5_visual_meshes_within_the_triangle_budget(
    ur5: Robot, ur5_plan: PlanResult, erd_share: Path
) -> None:
    """With the package folder, the UR5's seven visual meshes (DAE, ~96k triangles) are drawn,
    decimated to the budget; without it the page falls back to capsules and says why."""
    page = view_plan(ur5_plan, ur5, package_dirs=[erd_share], max_triangles=20000)
    d = _data(page)
    assert d["geometry"] == "visual meshes"
    meshes = [p for p in d["robot_parts"] if p["type"] == "mesh"]
    assert len(meshes) == 7
    assert sum(p["n_triangles"] for p in meshes) <= 20000
    assert any("decimated" in n for n in d["notes"])
    assert {p["body"] for p in meshes} == {0, 1, 2, 3}  # the wrist rides on the elbow (locked)
    assert len(page) < 1_400_000
    bare = _data(view_plan(ur5_plan, ur5))
    assert bare["geometry"] == "link capsules"
    assert any("not found" in n for n in bare["notes"])


def test_ur5_collision_meshes_without_its_visual_ones(
    ur5: Robot, ur5_plan: PlanResult, erd_share: Path, tmp_path: Path
) -> None:
    """A package folder with only the collision meshes (a service's mesh bundle): the robot is
    drawn from them; the missing visual files do not block the collision geometry."""
    import shutil

    rel = Path("example-robot-data/robots/ur_description/meshes/ur5/collision")
    src = next(p for p in (erd_share / rel, erd_share.parent / rel) if p.is_dir())
    shutil.copytree(src, tmp_path / rel)
    d = _data(view_plan(ur5_plan, ur5, package_dirs=[tmp_path], max_triangles=5000))
    assert d["geometry"] == "collision shapes", d["notes"]
    assert len([p for p in d["robot_parts"] if p["type"] == "mesh"]) == 7
    assert any("visual" in n and "not found" in n for n in d["notes"])


def test_ur5_urdf_folder_finds_its_package(ur5: Robot, ur5_plan: PlanResult) -> None:
    """The URDF's folder alone is enough: an ancestor named like the package is its root."""
    urdf = vendor_urdf("ur_description/urdf/ur5_robot.urdf")
    d = _data(view_plan(ur5_plan, ur5, urdf_dir=urdf.parent, max_triangles=5000))
    assert d["geometry"] == "visual meshes"


def test_cell_objects_are_drawn(arm3: Robot, arm3_plan: PlanResult, cell: Any) -> None:
    """Every cell object is a part of the base, the halfspace a plane, the mesh its triangles."""
    d = _data(view_plan(arm3_plan, arm3, cell=cell))
    by_name = {p["name"]: p for p in d["cell"]}
    assert set(by_name) == {"plate", "post", "ball", "bar", "floor", "jig"}
    assert by_name["floor"]["type"] == "plane" and by_name["floor"]["size"] > 1.0
    assert by_name["jig"]["n_triangles"] == 4
    jig = _f32(by_name["jig"]["positions"], -1, 3)
    assert_allclose(jig.max(axis=0), [0.2, 0.2, 0.2], atol=1e-6)
    assert by_name["plate"]["size"] == [0.04, 1.0, 0.5]
    assert all(p["body"] == 0 for p in d["cell"])


def test_decimation_meets_its_target() -> None:
    """Vertex clustering of a fine sphere mesh leaves at most the target's triangles."""
    from planner.cell.meshes import Mesh, mesh_geometry
    from planner.outputs.view import _coal_part

    n = 60
    th, ph = np.meshgrid(np.linspace(0, np.pi, n), np.linspace(0, 2 * np.pi, n), indexing="ij")
    v = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1).reshape(-1, 3)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, e = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    t = np.concatenate([np.stack([a, b, c], -1), np.stack([a, c, e], -1)]).reshape(-1, 3)
    nv, nt = _decimate(v, t, 1000)
    assert 100 < nt.shape[0] <= 1000 and nt.max() < nv.shape[0]
    assert_allclose(np.linalg.norm(nv, axis=1), 1.0, atol=0.1)
    model = mesh_geometry(Mesh("sphere", v, t, "0"), (1.0, 1.0, 1.0))
    part, mesh = _coal_part(model)
    assert part == {"type": "mesh"} and mesh[1].shape == t.shape


def test_mesh_paths_stay_in_their_folders(tmp_path: Path) -> None:
    """A mesh is read only inside a package folder or the URDF's folder."""
    pkg = tmp_path / "share" / "pkg"
    (pkg / "meshes").mkdir(parents=True)
    mesh = _stl(pkg / "meshes" / "a.stl")
    secret = _stl(tmp_path / "secret.stl")
    share = [tmp_path / "share"]
    assert _resolve("package://pkg/meshes/a.stl", share, None) == mesh.resolve()
    assert _resolve("package://pkg/../../secret.stl", share, None) is None
    assert _resolve(str(secret), share, None) is None
    assert _resolve("meshes/a.stl", [], pkg) == mesh.resolve()
    assert _resolve("package://pkg/meshes/a.stl", [], pkg / "meshes") == mesh.resolve()
    assert _resolve("package://pkg/meshes/a.stl", [], None) is None


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"rate_hz": 0.0}, "rate_hz"),
        ({"rate_hz": float("nan")}, "rate_hz"),
        ({"max_frames": 1}, "max_frames"),
        ({"max_frames": 2.5}, "max_frames"),
        ({"max_triangles": True}, "max_triangles"),
    ],
)
def test_bad_options_are_named(
    arm3: Robot, arm3_plan: PlanResult, kwargs: dict[str, Any], field: str
) -> None:
    with pytest.raises(PlannerError) as exc:
        view_plan(arm3_plan, arm3, **kwargs)
    assert exc.value.field == field


def test_wrong_inputs_are_refused(arm3: Robot, ur5: Robot, arm3_plan: PlanResult) -> None:
    """A result document instead of a PlanResult, or another robot, is a PlannerError."""
    with pytest.raises(PlannerError, match="PlanResult"):
        view_plan(arm3_plan.as_dict(), arm3)  # type: ignore[arg-type]
    with pytest.raises(PlannerError) as exc:
        view_plan(arm3_plan, ur5)
    assert exc.value.field == "robot"


def test_the_page_names_no_other_resource(arm3: Robot, arm3_plan: PlanResult) -> None:
    """No element of the page refers to a file or a site: one self-contained document."""
    page = view_plan(arm3_plan, arm3)
    outside = re.sub(r"<script[^>]*>.*?</script>", "", page, flags=re.S)
    assert not re.search(r"\b(src|href)\s*=", outside)
    assert "<link" not in outside and "@import" not in page
    assert re.findall(r"<script[^>]*\bsrc=", page) == []
    name = html_lib.escape("arm3 view")
    assert f"<title>{name}: {arm3_plan.cycle_time_s:.3f} s cycle</title>" in page


# --------------------------------------------------------------------------------------------
# The page in a browser


def _open(
    page: str, tmp_path: Path, probes: Sequence[float] = ()
) -> tuple[dict[str, Any], list[str], list[str]]:
    """Load the page from a file in headless chromium (SwiftShader WebGL, every host name
    unresolvable); return its recorded state, every URL it requested and its console lines."""
    assert CHROMIUM is not None
    path = tmp_path / "cycle.html"
    path.write_text(page, encoding="utf-8")
    netlog = tmp_path / "netlog.json"
    url = path.as_uri() + ("#probe=" + ",".join(repr(t) for t in probes) if probes else "")
    cmd = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--enable-unsafe-swiftshader",
        "--use-angle=swiftshader",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-default-apps",
        "--disable-features=AutofillServerCommunication",
        f"--user-data-dir={tmp_path / 'profile'}",
        "--host-resolver-rules=MAP * ~NOTFOUND",
        f"--log-net-log={netlog}",
        "--enable-logging=stderr",
        "--v=0",
        "--window-size=800,600",
        "--virtual-time-budget=1500",
        "--dump-dom",
        url,
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=240, check=False)
    assert out.returncode == 0, out.stderr[-3000:]
    m = re.search(r'data-view-state="([^"]*)"', out.stdout)
    assert m is not None, out.stdout[-2000:]
    state = json.loads(html_lib.unescape(m.group(1)))
    log = json.loads(netlog.read_text())
    start = log["constants"]["logEventTypes"]["URL_REQUEST_START_JOB"]
    # The page's requests; the browser's own (time, accounts) have no origin as initiator.
    # file: and blob: loads are not network requests: the log has none of them.
    urls = [
        e["params"]["url"]
        for e in log["events"]
        if e["type"] == start
        and "url" in e.get("params", {})
        and e["params"].get("initiator") != "not an origin"
    ]
    # SwiftShader's own performance notes (a stall on the page's one readPixels) are the
    # browser's, not the page's: every other console line counts.
    console = [
        line
        for line in out.stderr.splitlines()
        if ":CONSOLE" in line and "GL Driver Message (OpenGL, Performance" not in line
    ]
    return state, urls, console


def _check_page(
    page: str, result: PlanResult, tmp_path: Path, probes: Sequence[float] = ()
) -> dict[str, Any]:
    t0 = time.perf_counter()
    state, urls, console = _open(page, tmp_path, probes)
    print(f"page {len(page) / 1e6:.2f} MB, browser {time.perf_counter() - t0:.1f} s")
    assert state["ready"] and state["webgl"] == "webgl2", state
    assert state["drawn"] > 0.02, state  # the canvas is not blank
    assert state["errors"] == [] and console == [], (state["errors"], console)
    assert abs(state["duration"] - result.cycle_time_s) < 1e-6
    assert urls == [], urls
    return state


def _check_probes(
    robot: Robot, result: PlanResult, state: dict[str, Any], probes: list[float]
) -> None:
    """At the probed sample times the page's joints are pinocchio's at the replayed set-points."""
    period = 1.0 / 30.0
    sp = cycle_setpoints(robot, result, ExportParams(period_s=period, joints=robot.joint_names))
    assert [p["t"] for p in state["probes"]] == probes
    for probe in state["probes"]:
        n = round(probe["t"] / period)
        ref = _fk(robot, sp.q[n : n + 1])[0]
        got = np.array(probe["bodies"])
        assert_allclose(got[:, :3], ref[:, :3], atol=1e-5)
        _same_rotation(got[:, 3:], ref[:, 3:], 1e-5)
        assert_allclose(probe["tool"], sp.tool.position_m[n], atol=1e-5)
        assert probe["segment"].startswith(("leg ", "dwell at ", "at rest"))


@needs_chromium
def test_browser_three_joint_arm(arm3: Robot, arm3_plan: PlanResult, tmp_path: Path) -> None:
    """The 3-joint arm's page renders offline and replays the cycle."""
    probes = [0.0, 10 / 30.0, 40 / 30.0]
    state = _check_page(view_plan(arm3_plan, arm3), arm3_plan, tmp_path, probes)
    assert state["geometry"] == "collision shapes" and state["joints"] == 3
    _check_probes(arm3, arm3_plan, state, probes)


@needs_chromium
def test_browser_ur5_with_meshes(
    ur5: Robot, ur5_plan: PlanResult, erd_share: Path, tmp_path: Path
) -> None:
    """The UR5's page (visual meshes) renders offline and replays the cycle."""
    probes = [5 / 30.0, 20 / 30.0]
    page = view_plan(ur5_plan, ur5, package_dirs=[erd_share])
    state = _check_page(page, ur5_plan, tmp_path, probes)
    assert state["geometry"] == "visual meshes" and state["triangles"] > 10000
    _check_probes(ur5, ur5_plan, state, probes)


@needs_chromium
def test_browser_cell_with_parts(
    arm3: Robot, arm3_plan: PlanResult, cell: Any, tmp_path: Path
) -> None:
    """A page with the cell's objects renders offline."""
    _check_page(view_plan(arm3_plan, arm3, cell=cell), arm3_plan, tmp_path)


@needs_chromium
def test_browser_check_sees_errors(arm3: Robot, arm3_plan: PlanResult, tmp_path: Path) -> None:
    """The checks are not blind: a page whose script fails records the error and logs it, and
    a request to another site (it resolves nowhere) is seen."""
    page = view_plan(arm3_plan, arm3).replace("var core = blobUrl(", "var core = nope(", 1)
    page = page.replace("<body>", '<body><img src="http://cdn.example.com/x.png" alt="">', 1)
    state, urls, console = _open(page, tmp_path)
    assert not state["ready"] and any("could not start" in e for e in state["errors"])
    assert any("could not start" in line for line in console)
    assert urls == ["http://cdn.example.com/x.png"]
