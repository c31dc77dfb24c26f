"""Bad tasks against a real server: a 422 at submission naming the field and the point index.

Everything that can be checked cheaply is checked at ``POST /v1/jobs``, before the job is
queued: the schema (shapes, types, NaN and infinities), the planner's parse (ids, duplicates,
vector lengths, options), the service's bounds (with the bound and its setting in the
message), the joint configurations against the limits and whether every position can be
reached (the job's own IK solver, a first seed per point first). A single point is a valid,
trivial plan. A job whose IK fails anyway (a task stored without the submission's checks) ends
``failed`` with the same structured error.

JSON has no NaN or infinity, but Python's ``json`` writes and reads the tokens ``NaN``,
``Infinity`` and ``-Infinity``, and ``1e400`` overflows to infinity: bodies are sent as raw
text to get them to the server.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterator
from typing import Any

import httpx
import numpy as np
import pytest

from tests.app._hardening import HOLES, Server, memory_kb, store_of, task, wait_job

FAST_S = 1.0  # every refusal below takes less


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """A running queue with one pair worker."""
    root = tmp_path_factory.mktemp("tasks")
    s = Server(root / "data", root / "server.log", CYCLETIME_WORKERS="1").start()
    yield s
    s.stop()


@pytest.fixture(scope="module")
def client(server: Server) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=server.url, timeout=60) as c:
        assert c.post("/v1/jobs", json=task(name="warm-up")).status_code == 202  # helpers warm
        yield c


def _post(c: httpx.Client, body: dict[str, Any] | str) -> tuple[httpx.Response, float]:
    text = body if isinstance(body, str) else json.dumps(body)
    t0 = time.perf_counter()
    r = c.post("/v1/jobs", content=text, headers={"content-type": "application/json"})
    return r, time.perf_counter() - t0


def _where(r: httpx.Response) -> tuple[str, int | None, str]:
    """(field, point index, message) of a 422: a schema issue or a planner/limit error."""
    detail = r.json()["detail"]
    if detail["type"] == "ValidationError":
        first = detail["issues"][0]
        field = first["field"]
        index = int(field.split("[", 2)[1].split("]")[0]) if field.startswith("points[") else None
        return field, index, first["msg"]
    return detail.get("field"), detail.get("index"), detail["message"]


def _pts(*extra: dict[str, Any]) -> list[dict[str, Any]]:
    return [{"id": f"h{k}", "position": p} for k, p in enumerate(HOLES[:2])] + list(extra)


def _raw(doc: dict[str, Any], token: str, literal: str) -> str:
    """``doc`` as JSON with the number ``token`` (unique in it) replaced by ``literal``."""
    text = json.dumps(doc)
    assert text.count(token) == 1, token
    return text.replace(token, literal)


# (name, body, field, point index, a part of the message)
BAD: list[tuple[str, dict[str, Any] | str, str, int | None, str]] = [
    ("no points", task([]), "points", None, "at least 1 item"),
    (
        "NaN token in a position",
        _raw(task(_pts({"id": "x", "position": [0.9, 0.1, 12.5]})), "12.5", "NaN"),
        "points[2].position[2]",
        2,
        "finite number",
    ),
    (
        "1e400 (infinite) in a position",
        _raw(task(_pts({"id": "x", "position": [12.5, 0.1, 0.5]})), "12.5", "1e400"),
        "points[2].position[0]",
        2,
        "finite number",
    ),
    (
        "-1e400 in a joint configuration",
        _raw(task(_pts({"id": "x", "q": [0.1, 12.5, 0.2]})), "12.5", "-1e400"),
        "points[2].q[1]",
        2,
        "finite number",
    ),
    (
        "Infinity token in the start",
        _raw(task(start={"q": [0.0, 12.5, -1.2]}), "12.5", "Infinity"),
        "start.q[1]",
        None,
        "finite number",
    ),
    (
        "NaN dwell",
        _raw(task(dwell_s=12.5), "12.5", "NaN"),
        "dwell_s",
        None,
        "finite number",
    ),
    (
        "duplicate ids",
        task(_pts({"id": "h0", "position": [0.9, 0.1, 0.5]})),
        "points[2].id",
        2,
        "repeats points[0].id",
    ),
    (
        "duplicate positions",
        task(_pts({"id": "x", "position": HOLES[1]})),
        "points[2].position",
        2,
        "repeats points[1].position",
    ),
    (
        "duplicate joint configurations",
        task([{"id": "a", "q": [0.1, 0.2, -0.3]}, {"id": "b", "q": [0.1, 0.2, -0.3]}]),
        "points[1].q",
        1,
        "repeats points[0].q",
    ),
    (
        "a position of 2 values",
        task(_pts({"id": "x", "position": [0.9, 0.1]})),
        "points[2].position",
        2,
        "at least 3 items",
    ),
    (
        "a position of 4 values",
        task(_pts({"id": "x", "position": [0.9, 0.1, 0.5, 0.0]})),
        "points[2].position",
        2,
        "at most 3 items",
    ),
    (
        "joint configurations of different lengths",
        task([{"id": "a", "q": [0.1, 0.2, -0.3]}, {"id": "b", "q": [0.1, 0.2]}]),
        "points[1].q",
        1,
        "has 2 joint values but points[0].q has 3",
    ),
    (
        "a joint configuration of the wrong length for the robot",
        task([{"id": "a", "q": [0.1, 0.2]}, {"id": "b", "q": [0.3, 0.4]}]),
        "points[0].q",
        0,
        "expected 3 joint values",
    ),
    (
        "a start of the wrong length",
        task(start={"q": [0.0, 0.3]}),
        "start.q",
        None,
        "expected 3 joint values",
    ),
    (
        "a joint configuration outside the limits",
        task(_pts({"id": "x", "q": [0.1, 2.5, -0.3]})),
        "points[2].q[1]",
        2,
        "outside the limits of joint 'shoulder' [-1.4, 1.9]",
    ),
    (
        "a start outside the limits",
        task(start={"q": [0.0, 0.3, -3.0]}),
        "start.q[2]",
        None,
        "outside the limits of joint 'elbow'",
    ),
    (
        "a huge joint value",
        task(_pts({"id": "x", "q": [1e300, 0.0, 0.0]})),
        "points[2].q[0]",
        2,
        "outside the limits of joint 'waist'",
    ),
    (
        "an unknown start point",
        task(start={"point": "nope"}),
        "start.point",
        None,
        "is not the id of a point",
    ),
    (
        "an unknown IK branch",
        task(options={**task()["options"], "ik": {"policy": "branch:sideways"}}),
        "options.ik.policy",
        None,
        "unknown branch label",
    ),
    (
        "501 points",
        task([{"id": f"p{k}", "q": [0.001 * k, 0.0, 0.0]} for k in range(501)]),
        "points",
        None,
        "at most 500 points (CYCLETIME_MAX_POINTS), got 501",
    ),
    (
        "negative population",
        task(options={"sequencer": {"population_size": -5}}),
        "options.sequencer.population_size",
        None,
        "population_size must be an integer in [2, ",
    ),
    (
        "negative evaluations",
        task(options={"transfer": {"max_evaluations": -1}}),
        "options.transfer.max_evaluations",
        None,
        "max_evaluations must be an integer in [1, ",
    ),
    (
        "millions of generations",
        task(options={"sequencer": {"generations": 5_000_000}}),
        "options.sequencer.generations",
        None,
        "= 5000000 exceeds this service's bound of 100000 (CYCLETIME_MAX_GENERATIONS)",
    ),
    (
        "a 400-digit number of generations",
        task(options={"sequencer": {"generations": 10**400}}),
        "options.sequencer.generations",
        None,
        "a 401-digit integer exceeds this service's bound of 100000",
    ),
    (
        "ten million timing gridpoints",
        task(options={"transfer": {"timing": {"n_intervals": 10_000_000}}}),
        "options.transfer.timing.n_intervals",
        None,
        "exceeds this service's bound of 5000 (CYCLETIME_MAX_INTERVALS)",
    ),
    (
        "a million search gridpoints",
        task(options={"transfer": {"search_intervals": 1_000_000}}),
        "options.transfer.search_intervals",
        None,
        "exceeds this service's bound of 5000 (CYCLETIME_MAX_INTERVALS)",
    ),
    (
        "a billion evaluations",
        task(options={"transfer": {"max_evaluations": 10**9}}),
        "options.transfer.max_evaluations",
        None,
        "exceeds this service's bound of 20000 (CYCLETIME_MAX_EVALUATIONS)",
    ),
    (
        "a huge population",
        task(options={"sequencer": {"population_size": 10**6}}),
        "options.sequencer.population_size",
        None,
        "exceeds this service's bound of 1000 (CYCLETIME_MAX_POPULATION)",
    ),
    (
        "a sequencer running for 1e308 s",
        task(options={"sequencer": {"max_runtime_s": 1e308}}),
        "options.sequencer.max_runtime_s",
        None,
        "= 1e+308 exceeds this service's bound of 600 (CYCLETIME_MAX_SEQUENCER_RUNTIME_S)",
    ),
    (
        "a million IK seeds",
        task(options={"ik": {"n_seeds": 10**6}}),
        "options.ik.n_seeds",
        None,
        "exceeds this service's bound of 1000 (CYCLETIME_MAX_IK_SEEDS)",
    ),
]


@pytest.mark.parametrize(("name", "body", "field", "index", "part"), BAD, ids=[b[0] for b in BAD])
def test_bad_task_is_422_naming_field_and_index(
    client: httpx.Client,
    name: str,
    body: dict[str, Any] | str,
    field: str,
    index: int | None,
    part: str,
) -> None:
    """422 at submission, naming the field and (for a point) its index, within a second."""
    r, elapsed = _post(client, body)
    assert r.status_code == 422, r.text[:600]
    got_field, got_index, message = _where(r)
    assert (got_field, got_index) == (field, index), r.text[:600]
    assert part in message, message
    assert elapsed < FAST_S


def test_a_flood_of_points_is_refused_before_parsing(server: Server, client: httpx.Client) -> None:
    """380,000 points in a 15 MB body (within the body limit): 413 in well under a second,
    before the JSON is parsed (parsed, it would take some 600 MB), the server's memory barely
    moves."""
    pid = server.proc.pid  # type: ignore[union-attr]
    rss0 = memory_kb(pid)[0]
    points = ",".join(f'{{"id":"p{k}","q":[0.1,0.2,{k * 1e-6:.6f}]}}' for k in range(380_000))
    body = '{"robot":{"builtin":"arm3"},"points":[' + points + "]}"
    assert 14e6 < len(body) < 16 * 2**20
    r, elapsed = _post(client, body)
    assert r.status_code == 413, r.text[:300]
    d = r.json()["detail"]
    assert d["type"] == "LimitError" and "JSON separators" in d["message"]
    assert "CYCLETIME_MAX_POINTS" in d["message"]
    assert elapsed < FAST_S
    assert (memory_kb(pid)[0] - rss0) / 1024 < 100


def _grid(n: int) -> list[list[float]]:
    """n distinct reachable positions in front of the arm, m."""
    rng = np.random.default_rng(1)
    xyz = np.column_stack(
        [rng.uniform(0.75, 1.05, n), rng.uniform(-0.4, 0.4, n), rng.uniform(0.35, 0.8, n)]
    )
    return [[round(float(v), 6) for v in p] for p in xyz]


def test_unreachable_points_are_422_listing_every_one(
    client: httpx.Client, capsys: pytest.CaptureFixture[str]
) -> None:
    """Among 40 points, the out-of-reach ones (one 2 m too far, one infinitely far, one below
    the floor) are refused at submission with one IKError naming every id, index and gap."""
    pos = _grid(40)
    pos[7], pos[23], pos[31] = [3.0, 0.0, 0.5], [1e300, 0.0, 0.0], [0.0, 0.0, -2.5]
    r, elapsed = _post(client, task([{"id": f"p{k}", "position": p} for k, p in enumerate(pos)]))
    assert r.status_code == 422, r.text
    d = r.json()["detail"]
    assert d["type"] == "IKError" and (d["field"], d["index"]) == ("points[7].position", 7)
    assert [(u["id"], u["index"]) for u in d["unreachable"]] == [
        ("p7", 7),
        ("p23", 23),
        ("p31", 31),
    ]
    gaps = {u["id"]: u["gap_m"] for u in d["unreachable"]}
    assert gaps["p23"] == "inf" and 1.0 < gaps["p7"] < 3.0 and gaps["p31"] > 1.0
    assert d["message"].startswith("3 of 40 task points cannot be reached")
    assert "'p23' (index 23) is infinitely far out of reach" in d["message"]
    t_ok = {}
    for n in (40, 500):
        r, t_ok[n] = _post(
            client,
            task(
                [{"id": f"p{k}", "position": p} for k, p in enumerate(_grid(n))],
                name=f"{n} reachable",
            ),
        )
        assert r.status_code == 202, r.text[:500]
        client.delete(f"/v1/jobs/{r.json()['id']}")
    with capsys.disabled():
        print(
            f"\nsubmission with IK check: 40 points with 3 unreachable {elapsed * 1e3:.0f} ms, "
            f"40 reachable {t_ok[40] * 1e3:.0f} ms, 500 reachable {t_ok[500] * 1e3:.0f} ms"
        )
    assert elapsed < FAST_S and t_ok[40] < 0.5


def test_single_point_is_a_trivial_plan(client: httpx.Client) -> None:
    """One point: order [id], no legs, the cycle is the dwell. With a separate start
    configuration: one leg from it, the cycle is that leg plus the dwell."""
    one = task([{"id": "only", "position": HOLES[0]}], dwell_s=1.5, name="single")
    from_start = {**one, "start": {"q": [0.0, 0.3, -1.2]}, "name": "single from start"}
    jids = []
    for doc in (one, from_start):
        r, _ = _post(client, doc)
        assert r.status_code == 202, r.text
        jids.append(r.json()["id"])
    results = []
    for jid in jids:
        assert wait_job(client, jid, timeout_s=180)["state"] == "succeeded"
        results.append(client.get(f"/v1/jobs/{jid}/result").json())
    res, res_start = results
    assert res["order"] == ["only"] and res["legs"] == [] and res["cycle_time_s"] == 1.5
    assert res["matrix"]["pairs_total"] == 0
    assert res_start["order"] == ["start", "only"] and len(res_start["legs"]) == 1
    leg = res_start["legs"][0]
    assert math.isclose(res_start["cycle_time_s"], leg["duration_s"] + 1.5)


def test_a_job_whose_ik_fails_ends_failed_with_the_structured_error(
    server: Server, client: httpx.Client
) -> None:
    """A task that bypasses the submission checks (stored straight into the database) fails
    in its IK stage with the same error: field, index, every unreachable id; its infinite gap
    is sent as "inf" (JSON has no infinity) and the status route still answers."""
    doc = task(_pts({"id": "far", "position": [1e300, 0.0, 0.0]}))
    store = store_of(server)
    try:
        import planner

        jid = store.create_job(task=planner.Task.from_dict(doc).as_dict(), n_points=3).id
    finally:
        store.close()
    job = wait_job(client, jid)
    assert job["state"] == "failed", job
    d = job["error_detail"]
    assert d["type"] == "IKError" and (d["field"], d["index"]) == ("points[2].position", 2)
    assert d["unreachable"] == [{"id": "far", "index": 2, "gap_m": "inf"}]
    assert job["error"].startswith("1 of 3 task points cannot be reached")
    listed = client.get("/v1/jobs", params={"state": "failed"}).json()["jobs"]
    assert jid in [j["id"] for j in listed]


def test_the_server_still_plans(client: httpx.Client) -> None:
    """After all the bad input, a good task is accepted and planned."""
    r, _ = _post(client, task(name="good"))
    assert r.status_code == 202
    assert wait_job(client, r.json()["id"], timeout_s=180)["state"] == "succeeded"
