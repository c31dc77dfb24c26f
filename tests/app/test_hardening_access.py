"""Access with an API key, against a real server: no ``/v1`` route answers without the key, and
ids cannot be guessed.

The routes come from the server's own ``/openapi.json``, with real ids in their paths (a
succeeded job with a result, a queued job, a stored robot), so that a route that forgot the key
would answer with data. Without the key, or with a wrong one, every method on every ``/v1``
path (documented or not, with any body, even one that does not parse or is too large) gets the
same 401 before anything else happens.
"""

from __future__ import annotations

import itertools
import re
import socket
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import httpx
import pytest

from app.schemas.planning import EXAMPLE_TASK, EXAMPLE_URDF
from tests.app._hardening import Server, inject_succeeded
from tests.app._meshes import binary_stl

KEY = "access-test-key-0123"
STL = {"content-type": "model/stl"}
UNAUTHORIZED = {
    "detail": {
        "type": "Unauthorized",
        "message": "missing or wrong API key: send it in the X-API-Key header",
        "field": "X-API-Key",
    }
}


@dataclass
class Env:
    server: Server
    ids: dict[str, str]
    spec: dict[str, Any]

    def client(self, headers: dict[str, str] | None = None) -> httpx.Client:
        return httpx.Client(base_url=self.server.url, headers=headers or {}, timeout=30)


@pytest.fixture(scope="module")
def env(
    tmp_path_factory: pytest.TempPathFactory,
    example_task: dict[str, Any],
    example_result: dict[str, Any],
) -> Iterator[Env]:
    """A keyed server (paused queue) with a succeeded job, a queued one and a stored robot."""
    root = tmp_path_factory.mktemp("access")
    server = Server(
        root / "data", root / "server.log", CYCLETIME_API_KEY=KEY, CYCLETIME_CONCURRENT_JOBS="0"
    ).start()
    try:
        done = inject_succeeded(server, example_task, example_result)
        with httpx.Client(base_url=server.url, headers={"X-API-Key": KEY}, timeout=30) as c:
            queued = c.post("/v1/jobs", json=EXAMPLE_TASK).json()["id"]
            robot = c.post("/v1/robots", json={"urdf": EXAMPLE_URDF}).json()["id"]
            mesh = c.post("/v1/meshes", content=binary_stl(), headers=STL).json()["mesh_id"]
            spec = c.get("/openapi.json").json()
        ids = {"job_id": done, "queued_id": queued, "robot_id": robot, "mesh_id": mesh, "k": "0"}
        yield Env(server, ids, spec)
    finally:
        server.stop()


def _requests(env: Env) -> list[tuple[str, str]]:
    """(method, path with real ids) of every documented /v1 operation."""
    out = []
    for path, ops in env.spec["paths"].items():
        if not path.startswith("/v1"):
            continue
        for method in ops:
            out.append((method.upper(), path))
            if "{job_id}" in path:  # the queued job too
                out.append((method.upper(), path.replace("{job_id}", env.ids["queued_id"])))
    return [(m, re.sub(r"\{(\w+)\}", lambda g: env.ids[g[1]], p)) for m, p in out]


def _bodies(method: str, path: str) -> list[dict[str, Any]]:
    if method != "POST":
        return [{}]
    if path == "/v1/meshes":
        first: dict[str, Any] = {"content": binary_stl(), "headers": STL}
    else:
        first = {"json": EXAMPLE_TASK if path == "/v1/jobs" else {"urdf": EXAMPLE_URDF}}
    return [
        first,
        {"content": b'{"robot": ', "headers": {"content-type": "application/json"}},
        {"content": b"[" * 100_000, "headers": {"content-type": "application/json"}},
        {"content": b"plain text", "headers": {"content-type": "text/plain"}},
    ]


def _assert_401(r: httpx.Response, what: Any) -> None:
    assert r.status_code == 401, (what, r.status_code, r.text[:300])
    if r.request.method != "HEAD":
        assert r.json() == UNAUTHORIZED, what
    assert r.headers["www-authenticate"] == "ApiKey", what


def test_every_v1_route_needs_the_key(env: Env) -> None:
    """Every documented /v1 operation, with real ids and any body: 401 without the key, with a
    wrong one, a prefix of it, it with a space, it in the query or as a bearer token."""
    requests = _requests(env)
    assert len({m + " " + re.sub(r"[0-9a-f]{32,64}", "ID", p) for m, p in requests}) == 19
    wrong = [
        {},
        {"X-API-Key": "wrong-key-value"},
        {"X-API-Key": KEY[:-1]},
        {"X-API-Key": KEY + " x"},
        {"X-API-Key": ""},
        {"Authorization": f"Bearer {KEY}"},
    ]
    for headers in wrong:
        with env.client(headers) as c:
            for method, path in requests:
                for body in _bodies(method, path):
                    hdrs = {**headers, **body.pop("headers", {})}
                    r = c.request(method, path, headers=hdrs, **body)
                    _assert_401(r, (method, path, headers))
                r = c.request(method, path, params={"api_key": KEY, "X-API-Key": KEY})
                _assert_401(r, (method, path, "query"))


def test_undocumented_methods_and_paths_need_the_key_too(env: Env) -> None:
    """Other methods on the /v1 paths, unknown /v1 paths, trailing slashes: 401, not 404, 405
    or a redirect (the routes cannot even be enumerated without the key)."""
    paths = [
        *sorted({p for _, p in _requests(env)}),
        "/v1",
        "/v1/",
        "/v1/jobs/",
        "/v1/admin",
        "/v1/jobs/../robots",
        "/v1/%6Aobs",
    ]
    with env.client() as c:
        for path in paths:
            for method in ("GET", "HEAD", "OPTIONS", "PUT", "PATCH", "DELETE", "POST"):
                r = c.request(method, path)
                _assert_401(r, (method, path))


def test_the_key_opens_the_routes(env: Env) -> None:
    """With the key the same requests get their real answers (no 401); health and docs are
    open without it."""
    with env.client({"X-API-Key": KEY}) as c:
        for method, path in _requests(env):
            body = _bodies(method, path)[0]
            if method == "DELETE" and "/robots/" in path:
                continue  # keep the robot for the other tests
            r = c.request(method, path, **body)
            assert r.status_code != 401 and r.status_code < 500, (method, path, r.text[:300])
        assert c.get(f"/v1/jobs/{env.ids['job_id']}/result").status_code == 200
        assert c.get("/v1/jobs", headers={"x-api-key": KEY}).status_code == 200
    with env.client() as c:
        for path in ("/healthz", "/readyz", "/openapi.json", "/docs", "/redoc"):
            assert c.get(path).status_code == 200, path


def test_a_huge_body_without_the_key_is_refused_unread(env: Env) -> None:
    """A declared 50 MB upload without the key gets its 401 at once, none of it read."""
    sock = socket.create_connection(("127.0.0.1", env.server.port), timeout=5)
    try:
        sock.sendall(
            b"POST /v1/robots HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
            b"Content-Length: 52428800\r\n\r\n{"
        )
        head = sock.recv(65536)
    finally:
        sock.close()
    assert head.startswith(b"HTTP/1.1 401"), head[:200]


def _bits(ids: list[str]) -> list[int]:
    assert all(re.fullmatch(r"[0-9a-f]{32}", i) for i in ids), ids
    return [int(i, 16) for i in ids]


def test_ids_are_random(env: Env) -> None:
    """Job and robot ids: 128 random bits each (32 hex digits), unique, in no order; consecutive
    ones differ in about half their bits; a neighbour of an id is no job."""
    with env.client({"X-API-Key": KEY}) as c:
        jobs = [c.post("/v1/jobs", json=EXAMPLE_TASK).json()["id"] for _ in range(64)]
        robots = [c.post("/v1/robots", json={"urdf": EXAMPLE_URDF}).json()["id"] for _ in range(16)]
        for jid in jobs[:8]:
            neighbour = f"{(int(jid, 16) + 1) % 2**128:032x}"
            assert c.get(f"/v1/jobs/{neighbour}").status_code == 404
    for ids, lo, hi in ((jobs, 54, 74), (robots, 48, 80)):
        values = _bits(ids)
        assert len(set(values)) == len(values)
        assert values != sorted(values) and values != sorted(values, reverse=True)
        distances = [bin(a ^ b).count("1") for a, b in itertools.pairwise(values)]
        assert lo < sum(distances) / len(distances) < hi, distances
        assert min(abs(a - b) for a, b in itertools.pairwise(values)) > 2**64
    # Every one of the 128 bits is set in some job ids and clear in others.
    values = _bits(jobs)
    assert all(0 < sum(v >> k & 1 for v in values) < len(values) for k in range(128))
