"""Hostile URDFs against a real server: each gets a 4xx in well under a second, nothing outside
the request is read or fetched, memory stays bounded, and the server keeps serving.

The URDFs are variations of the API's own example robot (``EXAMPLE_URDF``). Entities and DTDs
point at a file with a secret, a named pipe (opening it for reading would block: a parser that
followed it would hang the request) and a local TCP listener that counts connections.
"""

from __future__ import annotations

import os
import select
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

from app.schemas.planning import EXAMPLE_URDF
from tests.app._hardening import Server, family_memory, memory_kb, task

SECRET = "s3cr3t-contents-never-to-be-read"
BODY_LIMIT = 16 * 1024 * 1024  # the default CYCLETIME_MAX_BODY_BYTES
REQUEST_TIME_LIMIT_S = 1.0


class Trap:
    """A file with a secret, a named pipe and a TCP listener that records every connection."""

    def __init__(self, root: Path) -> None:
        self.file = root / "secret.txt"
        self.file.write_text(SECRET)
        self.fifo = root / "pipe"
        os.mkfifo(self.fifo)
        self._sock = socket.create_server(("127.0.0.1", 0))
        self._sock.settimeout(0.2)
        self.port = int(self._sock.getsockname()[1])
        self.connections = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._accept, daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/robot.dtd"

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._sock.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            self.connections += 1
            conn.close()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self._sock.close()


@dataclass
class Env:
    server: Server
    trap: Trap
    client: httpx.Client


@pytest.fixture(scope="module")
def env(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Env]:
    """A server with a paused queue (no planning needed here), the trap, a client."""
    root = tmp_path_factory.mktemp("urdf")
    server = Server(
        root / "data", root / "server.log", CYCLETIME_CONCURRENT_JOBS="0", CYCLETIME_WORKERS="1"
    ).start()
    trap = Trap(root)
    try:
        with httpx.Client(base_url=server.url, timeout=30) as client:
            r = client.post("/v1/robots", json={"urdf": EXAMPLE_URDF})  # helpers warm
            assert r.status_code == 201, r.text
            yield Env(server, trap, client)
    finally:
        trap.close()
        server.stop()


def _sub(old: str, new: str) -> str:
    assert old in EXAMPLE_URDF, old
    return EXAMPLE_URDF.replace(old, new)


def _body(urdf: str) -> str:
    return urdf.split("?>", 1)[1]  # without the XML declaration, so that a DTD can come first


def _laughs(levels: int = 10) -> str:
    ents = ['<!ENTITY lol0 "lol">'] + [
        f'<!ENTITY lol{k} "{f"&lol{k - 1};" * 10}">' for k in range(1, levels)
    ]
    return _sub(
        '<robot name="demo2">',
        f'<!DOCTYPE robot [{"".join(ents)}]>\n<robot name="&lol{levels - 1};">',
    )


def _hostile(trap: Trap) -> dict[str, tuple[str, int, str]]:
    """name -> (URDF text, expected status, a part of the message)."""
    deep = 200_000  # 1.4 MB of nesting, within the URDF size bound
    nest = "<a>" * deep + "</a>" * deep
    return {
        "billion laughs": (_laughs(), 422, "DTD or entity declarations"),
        "external entity to a local file": (
            f'<!DOCTYPE robot [<!ENTITY x SYSTEM "file://{trap.file}">]>'
            + _body(EXAMPLE_URDF).replace('name="demo2"', 'name="&x;"'),
            422,
            "DTD or entity declarations",
        ),
        "external entity to a named pipe": (
            f'<!DOCTYPE robot [<!ENTITY x SYSTEM "{trap.fifo}">]>'
            + _body(EXAMPLE_URDF).replace('name="demo2"', 'name="&x;"'),
            422,
            "DTD or entity declarations",
        ),
        "external DTD by URL": (
            f'<!DOCTYPE robot SYSTEM "{trap.url}">' + _body(EXAMPLE_URDF),
            422,
            "DTD or entity declarations",
        ),
        "parameter entity by URL": (
            f'<!DOCTYPE robot [<!ENTITY % p SYSTEM "{trap.url}"> %p;]>' + _body(EXAMPLE_URDF),
            422,
            "DTD or entity declarations",
        ),
        "deeply nested elements": (
            _sub('<link name="tool0"/>', f'<link name="tool0">{nest}</link>'),
            422,
            "nested more than 100 levels deep",
        ),
        "kinematic loop (a link with two parents)": (
            _sub(
                '<link name="tool0"/>',
                '<link name="tool0"/><joint name="back" type="fixed"><parent link="tool0"/>'
                '<child link="arm1"/></joint>',
            ),
            422,
            "kinematic loop",
        ),
        "kinematic loop apart from the root": (
            _sub(
                '<parent link="base_link"/><child link="arm1"/>',
                '<parent link="arm2"/><child link="arm1"/>',
            ),
            422,
            "kinematic loop",
        ),
        "NaN mass": (_sub('<mass value="8"/>', '<mass value="NaN"/>'), 422, "mass nan"),
        "negative mass": (_sub('<mass value="8"/>', '<mass value="-8"/>'), 422, "mass -8"),
        "NaN inertia": (_sub('ixx="0.02"', 'ixx="nan"'), 422, "non-finite"),
        "negative inertia": (
            _sub('ixx="0.02"', 'ixx="-0.02"'),
            422,
            "not positive semi-definite",
        ),
        "inertia not positive definite": (
            _sub('ixx="0.02" ixy="0"', 'ixx="0.02" ixy="0.5"'),
            422,
            "not positive semi-definite",
        ),
        "inertia violating the triangle inequality": (
            _sub('ixx="0.02" ixy="0" ixz="0" iyy="0.2"', 'ixx="0.02" ixy="0" ixz="0" iyy="0.01"'),
            422,
            "triangle inequality",
        ),
        "negative effort limit": (_sub('effort="120"', 'effort="-120"'), 422, "effort limit"),
        "NaN velocity limit": (_sub('velocity="2.5"', 'velocity="nan"'), 422, "velocity limit"),
        "negative velocity limit": (
            _sub('velocity="2.5"', 'velocity="-2.5"'),
            422,
            "velocity limit",
        ),
        "NaN position limit": (_sub('lower="-2.5"', 'lower="NaN"'), 422, "not an interval"),
        "inverted position limits": (
            _sub('lower="-2.5" upper="2.5"', 'lower="2.5" upper="-2.5"'),
            422,
            "not an interval",
        ),
        "joint to a missing child link": (
            _sub('<child link="arm2"/>', '<child link="ghost"/>'),
            422,
            "child link 'ghost' does not exist",
        ),
        "joint to a missing parent link": (
            _sub('<parent link="arm1"/>', '<parent link="ghost"/>'),
            422,
            "parent link 'ghost' does not exist",
        ),
        "50,000 unconnected links": (
            _sub(
                '<link name="tool0"/>',
                '<link name="tool0"/>' + "".join(f'<link name="l{i}"/>' for i in range(50_000)),
            ),
            422,
            "do not form one tree",
        ),
        "not XML": ("<robot name='x'><link name='a'></robot>", 422, "not well-formed"),
        "not a URDF": ("<html><body>hello</body></html>", 422, "not a URDF"),
        "URDF over CYCLETIME_MAX_URDF_BYTES": (
            _sub('<link name="tool0"/>', '<link name="tool0"/><!--' + "x" * 2_100_000 + "-->"),
            413,
            "CYCLETIME_MAX_URDF_BYTES",
        ),
    }


def _message(r: httpx.Response) -> str:
    detail = r.json()["detail"]
    return str(detail["message"])


def test_hostile_urdfs_get_a_4xx_fast(env: Env, capsys: pytest.CaptureFixture[str]) -> None:
    """Each hostile URDF, stored as a robot and given inline in a job: a 4xx naming the problem,
    each within a second; no file, pipe or URL is read; the server keeps serving."""
    timings: list[tuple[float, str]] = []
    before = family_memory(env.server.proc.pid)  # type: ignore[union-attr]
    for name, (urdf, status, part) in _hostile(env.trap).items():
        for route, body in (
            ("/v1/robots", {"urdf": urdf}),
            ("/v1/jobs", task(robot={"urdf": urdf})),
        ):
            t0 = time.perf_counter()
            r = env.client.post(route, json=body)
            elapsed = time.perf_counter() - t0
            timings.append((elapsed, f"{route} {name}"))
            assert r.status_code == status, (name, route, r.text[:500])
            assert part in _message(r), (name, route, r.text[:500])
            assert SECRET not in r.text
            assert elapsed < REQUEST_TIME_LIMIT_S, (name, route, elapsed)
        assert env.client.get("/healthz").status_code == 200, name
    assert env.trap.connections == 0
    after = family_memory(env.server.proc.pid)  # type: ignore[union-attr]
    r = env.client.get("/readyz")
    assert r.status_code == 200 and r.json()["checks"]["helpers"] == "ok", r.text
    assert env.client.post("/v1/robots", json={"urdf": EXAMPLE_URDF}).status_code == 201
    server_pid = env.server.proc.pid  # type: ignore[union-attr]
    growth_mb = (after[server_pid][0] - before[server_pid][0]) / 1024
    peak_mb = max(peak for _, peak in after.values()) / 1024
    with capsys.disabled():
        slowest = sorted(timings, reverse=True)[:3]
        print(
            f"\nhostile URDFs: {len(timings)} requests, slowest "
            + ", ".join(f"{t * 1e3:.0f} ms ({what})" for t, what in slowest)
            + f"; server RSS {before[server_pid][0] / 1024:.0f} -> "
            f"{after[server_pid][0] / 1024:.0f} MB, largest peak of its processes {peak_mb:.0f} MB"
        )
    assert growth_mb < 100, (before, after)
    assert peak_mb < 600, after
    log = env.server.log_path.read_text()
    assert "Traceback" not in log and "helper processes replaced" not in log, log[-3000:]


def test_mesh_references_are_ignored(env: Env) -> None:
    """Meshes are never needed for planning: references to missing files load fine."""
    urdf = _sub(
        '<link name="tool0"/>',
        '<link name="tool0"><visual><geometry><mesh filename="package://nowhere/tool.stl"/>'
        '</geometry></visual><collision><geometry><mesh filename="/no/such/dir/tool.dae" '
        'scale="1 1 1"/></geometry></collision></link>',
    )
    r = env.client.post("/v1/robots", json={"urdf": urdf})
    assert r.status_code == 201, r.text
    assert r.json()["joint_names"] == ["j1", "j2"]
    r = env.client.post(
        "/v1/jobs",
        json=task(
            robot={"urdf": urdf},
            points=[{"id": "a", "q": [0.1, 0.2]}, {"id": "b", "q": [0.5, -0.3]}],
        ),
    )
    assert r.status_code == 202, r.text


def test_xinclude_is_not_processed(env: Env) -> None:
    """An XInclude element is an unknown element like any other: the file is never included."""
    urdf = _sub(
        '<link name="tool0"/>',
        '<link name="tool0"><xi:include xmlns:xi="http://www.w3.org/2001/XInclude" '
        f'href="file://{env.trap.file}" parse="text"/></link>',
    )
    r = env.client.post("/v1/robots", json={"urdf": urdf})
    assert r.status_code == 201, r.text
    r = env.client.get(f"/v1/robots/{r.json()['id']}", params={"include_urdf": True})
    assert SECRET not in r.text.replace(str(env.trap.file), "")


def _raw_post(port: int, headers: dict[str, str]) -> socket.socket:
    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    head = "".join(f"{k}: {v}\r\n" for k, v in headers.items())
    sock.sendall(f"POST /v1/robots HTTP/1.1\r\nHost: x\r\n{head}\r\n".encode())
    return sock


def _read_status(sock: socket.socket) -> int:
    data = b""
    while b"\r\n" not in data:
        chunk = sock.recv(65536)
        if not chunk:
            break
        data += chunk
    return int(data.split(b" ", 2)[1])


def test_50_mb_body_with_content_length_is_refused_unread(env: Env) -> None:
    """A declared 50 MB body gets its 413 after a few kB were sent: the rest is never read."""
    pid = env.server.proc.pid  # type: ignore[union-attr]
    rss0 = memory_kb(pid)[0]
    size = 50 * 1024 * 1024
    t0 = time.perf_counter()
    sock = _raw_post(
        env.server.port, {"Content-Type": "application/json", "Content-Length": str(size)}
    )
    try:
        sock.sendall(b'{"urdf": "<robot' + b" " * 65536)
        assert _read_status(sock) == 413
    finally:
        sock.close()
    assert time.perf_counter() - t0 < REQUEST_TIME_LIMIT_S
    assert (memory_kb(pid)[0] - rss0) / 1024 < 50
    assert env.client.get("/healthz").status_code == 200


def test_50_mb_chunked_body_is_refused_past_the_limit(env: Env) -> None:
    """A 50 MB body without a length is counted as it arrives and refused once past the
    16 MB limit: the 413 comes while most of it is still unsent, memory grows by at most the
    limit."""
    pid = env.server.proc.pid  # type: ignore[union-attr]
    rss0 = memory_kb(pid)[0]
    sock = _raw_post(
        env.server.port, {"Content-Type": "application/json", "Transfer-Encoding": "chunked"}
    )
    chunk = b"x" * (1024 * 1024)
    sent = 0
    t0 = time.perf_counter()
    try:
        sock.settimeout(5)
        while sent < 50 * 1024 * 1024:
            if select.select([sock], [], [], 0)[0]:  # the server answered
                break
            try:
                sock.sendall(b"%x\r\n%s\r\n" % (len(chunk), chunk))
            except (BrokenPipeError, ConnectionResetError):
                break
            sent += len(chunk)
        status = _read_status(sock)
    finally:
        sock.close()
    elapsed = time.perf_counter() - t0
    assert status == 413
    assert sent < 40 * 1024 * 1024, sent  # the server stopped reading at 16 MB
    assert elapsed < 5.0
    assert (memory_kb(pid)[0] - rss0) / 1024 < BODY_LIMIT / 2**20 + 50
    assert env.client.get("/healthz").status_code == 200


def test_valid_robot_after_everything(env: Env) -> None:
    """The server still stores and serves robots."""
    r = env.client.post("/v1/robots", json={"urdf": EXAMPLE_URDF, "name": "after"})
    assert r.status_code == 201
    assert env.client.get(f"/v1/robots/{r.json()['id']}").json()["name"] == "after"
