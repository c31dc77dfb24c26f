"""Hostile meshes and mesh bundles against a real server: each gets a 4xx naming the field, the
file and the reason, in well under a second; nothing is written outside the bundle folders (no
zip slip, no leftover temporary folder); memory stays bounded; the server keeps serving (health,
another upload, a robot with a good bundle).

The server runs with small bounds (a 64 KB mesh, 5,000 triangles, 20 bundle entries, 2 MB
unpacked) so that a bomb or an oversized archive is built in memory in the test, small.
"""

from __future__ import annotations

import base64
import io
import math
import os
import stat
import struct
import tarfile
import time
import warnings
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

from tests.app._hardening import Server, family_memory
from tests.app._meshes import binary_stl, box_triangles, ur5_bundle_files, ur5_urdf_text, ur5_zip

MAX_MESH = 64 * 1024
MAX_TRIANGLES = 5_000
MAX_FILES = 20
MAX_UNPACKED = 2 * 1024 * 1024
REQUEST_TIME_LIMIT_S = 2.0
STL = {"content-type": "model/stl"}
MESH_DIR = "example-robot-data/robots/ur_description/meshes/ur5/collision"


@dataclass
class Env:
    server: Server
    client: httpx.Client
    root: Path


@pytest.fixture(scope="module")
def env(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Env]:
    root = tmp_path_factory.mktemp("meshes")
    server = Server(
        root / "data",
        root / "server.log",
        CYCLETIME_CONCURRENT_JOBS="0",
        CYCLETIME_WORKERS="1",
        CYCLETIME_MAX_MESH_BYTES=str(MAX_MESH),
        CYCLETIME_MAX_MESH_TRIANGLES=str(MAX_TRIANGLES),
        CYCLETIME_MAX_BUNDLE_FILES=str(MAX_FILES),
        CYCLETIME_MAX_BUNDLE_UNPACKED_BYTES=str(MAX_UNPACKED),
    ).start()
    try:
        with httpx.Client(base_url=server.url, timeout=60) as client:
            assert client.post("/v1/meshes", content=binary_stl(), headers=STL).status_code in (
                200,
                201,
            )  # helpers warm
            yield Env(server, client, root)
    finally:
        server.stop()


# ---------------------------------------------------------------------------- hostile meshes

MESHES: dict[str, tuple[bytes, dict[str, str], int, str, str]] = {
    "empty": (b"", STL, 422, "body", "empty"),
    "nan vertex": (binary_stl([[(0, 0, 0), (1, 0, 0), (math.nan, 1, 0)]]), STL, 422, "body",
                   "non-finite"),
    "inf in ascii": (b"solid a\nfacet normal 0 0 0\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
                     b"vertex inf 1 0\nendloop\nendfacet\nendsolid\n", STL, 422, "body",
                     "non-finite"),
    "announces a billion triangles": (binary_stl(count=1_000_000_000), STL, 422, "body",
                                      "more than the 5000 allowed"),
    "obj face past its vertices": (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99\n",
                                   {"content-type": "model/obj"}, 422, "body", "refers to no"),
    "obj of ten thousand faces": (b"v 0 0 0\nv 1 0 0\nv 0 1 0\n" + b"f 1 2 3\n" * 6000,
                                  {"content-type": "model/obj"}, 422, "body",
                                  "more than the 5000 triangles"),
    "garbage": (os.urandom(4000), {"content-type": "application/octet-stream"}, 422, "body",
                "mesh"),
    "wrong content type": (binary_stl(), {"content-type": "application/zip"}, 415,
                           "Content-Type", "unsupported content type"),
    "json content type": (b'{"a": 1}', {"content-type": "application/json"}, 415,
                          "Content-Type", "unsupported content type"),
    "too large": (bytes(MAX_MESH + 1), STL, 413, "body", "CYCLETIME_MAX_MESH_BYTES"),
}  # fmt: skip


@pytest.mark.parametrize("case", sorted(MESHES))
def test_hostile_mesh(env: Env, case: str) -> None:
    data, headers, status, field, words = MESHES[case]
    t0 = time.monotonic()
    r = env.client.post("/v1/meshes", content=data, headers=headers)
    elapsed = time.monotonic() - t0
    assert r.status_code == status, r.text
    detail = r.json()["detail"]
    assert detail["field"] == field
    assert words in detail["message"], detail
    assert elapsed < REQUEST_TIME_LIMIT_S


def test_chunked_mesh_over_the_bound(env: Env) -> None:
    """A chunked upload (no Content-Length) is cut off as soon as it passes the bound."""

    def body() -> Iterator[bytes]:
        for _ in range(200):  # 200 x 64 KB: far past the bound, never all sent
            yield bytes(64 * 1024)

    r = env.client.post("/v1/meshes", content=body(), headers=STL)
    assert r.status_code == 413
    assert "CYCLETIME_MAX_MESH_BYTES" in r.json()["detail"]["message"]


# --------------------------------------------------------------------------- hostile bundles


def _zip(entries: list[tuple[zipfile.ZipInfo | str, bytes]]) -> bytes:
    buf = io.BytesIO()
    with warnings.catch_warnings(), zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        warnings.simplefilter("ignore", UserWarning)  # a repeated name, on purpose
        for info, data in entries:
            z.writestr(info, data)
    return buf.getvalue()


def _link(name: str, target: str, mode: int = stat.S_IFLNK | 0o777) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name)
    info.create_system = 3
    info.external_attr = mode << 16
    return info


def _tar_gz(members: list[tuple[tarfile.TarInfo, bytes | None]]) -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as t:
        for info, data in members:
            if data is not None:
                info.size = len(data)
            t.addfile(info, None if data is None else io.BytesIO(data))
    return buf.getvalue()


def _member(name: str, kind: bytes = tarfile.REGTYPE, link: str = "") -> tarfile.TarInfo:
    info = tarfile.TarInfo(name)
    info.type = kind
    info.linkname = link
    return info


def _declared_huge() -> bytes:
    """A zip whose central directory says an entry is 4 GB (the data is 684 bytes)."""
    data = bytearray(_zip([(f"{MESH_DIR}/base.stl", binary_stl())]))
    at = data.rindex(b"PK\x01\x02")
    data[at + 24 : at + 28] = struct.pack("<I", 0xFFFFFFF0)
    return bytes(data)


def _bomb_zip() -> bytes:
    """One STL-named entry of 50 MB of zeros: some 50 KB zipped."""
    return _zip([(f"{MESH_DIR}/base.stl", bytes(50 * 1024 * 1024))])


def _lying_bomb() -> bytes:
    """50 MB of zeros whose zip headers (local and central) say it is 1,000 bytes."""
    data = bytearray(_bomb_zip())
    for sig, off in ((b"PK\x03\x04", 22), (b"PK\x01\x02", 24)):
        at = data.index(sig)
        struct.pack_into("<I", data, at + off, 1000)
    return bytes(data)


def _bomb_tar() -> bytes:
    """A .tar.gz whose skipped, non-mesh file expands to 50 MB (decompressed bytes count)."""
    return _tar_gz([(_member("pkg/README.txt"), bytes(50 * 1024 * 1024))])


BUNDLES: dict[str, tuple[Callable[[], bytes], int, str, str | None]] = {
    "zip slip": (lambda: _zip([("../x.stl", binary_stl())]), 422, "'..'", "../x.stl"),
    "zip slip deep": (lambda: _zip([(f"{MESH_DIR}/../../../../../../../x.stl", binary_stl())]),
                      422, "'..'", None),
    "windows slip": (lambda: _zip([("pkg\\..\\..\\x.stl", binary_stl())]), 422, "'..'", None),
    "absolute path": (lambda: _zip([("/tmp/x.stl", binary_stl())]), 422, "absolute", "/tmp/x.stl"),
    "drive path": (lambda: _zip([("C:/x.stl", binary_stl())]), 422, "absolute", "C:/x.stl"),
    "zip symlink": (lambda: _zip([(_link(f"{MESH_DIR}/base.stl", "/etc/passwd"), b"/etc/passwd")]),
                    422, "symbolic link", f"{MESH_DIR}/base.stl"),
    "zip device": (lambda: _zip([(_link("pkg/dev.stl", "", stat.S_IFCHR | 0o666), b"")]), 422,
                   "not a regular file", "pkg/dev.stl"),
    "tar symlink": (lambda: _tar_gz([(_member("pkg/a.stl", tarfile.SYMTYPE, "/etc/passwd"),
                                      None)]), 422, "symbolic link", "pkg/a.stl"),
    "tar hard link": (lambda: _tar_gz([(_member("pkg/a.stl", tarfile.LNKTYPE, "/etc/passwd"),
                                        None)]), 422, "hard link", "pkg/a.stl"),
    "tar device": (lambda: _tar_gz([(_member("pkg/tty.stl", tarfile.CHRTYPE), None)]), 422,
                   "device", "pkg/tty.stl"),
    "tar slip": (lambda: _tar_gz([(_member("../../x.stl"), binary_stl())]), 422, "'..'",
                 "../../x.stl"),
    "repeated entry": (lambda: _zip([("pkg/a.stl", binary_stl()), ("pkg/a.stl", binary_stl())]),
                       422, "repeats", "pkg/a.stl"),
    "zip bomb": (_bomb_zip, 413, "CYCLETIME_MAX_MESH_BYTES", f"{MESH_DIR}/base.stl"),
    "tar.gz bomb": (_bomb_tar, 413, "declares", "pkg/README.txt"),
    "lying zip bomb": (lambda: _lying_bomb(), 422, "cannot be extracted", None),
    "too many files": (lambda: _zip([(f"pkg/{k}.stl", binary_stl()) for k in range(30)]), 413,
                       "CYCLETIME_MAX_BUNDLE_FILES", None),
    "huge declared size": (_declared_huge, 413, "declares", f"{MESH_DIR}/base.stl"),
    "truncated zip": (lambda: ur5_zip()[: len(ur5_zip()) // 2], 422, "zip", None),
    "truncated tar.gz": (lambda: _tar_gz([(_member("pkg/a.stl"), binary_stl())])[:60], 422,
                         "tar.gz", None),
    "garbage": (lambda: os.urandom(5000), 422, "neither a zip nor", None),
    "gzip of garbage": (lambda: b"\x1f\x8b" + os.urandom(3000), 422, "tar.gz", None),
    "encrypted entry": (lambda: _encrypted(), 422, "encrypted", None),
    "empty zip": (lambda: _zip([]), 422, "not found", None),
    "nan mesh in bundle": (lambda: ur5_zip({f"{MESH_DIR}/base.stl": binary_stl(
        [[(0, 0, 0), (1, 0, 0), (math.nan, 1, 0)]])}), 422, "non-finite", None),
}  # fmt: skip


def _encrypted() -> bytes:
    data = bytearray(_zip([("pkg/a.stl", binary_stl())]))
    for sig, off in ((b"PK\x03\x04", 6), (b"PK\x01\x02", 8)):  # set the 'encrypted' flag bit
        at = data.index(sig)
        flags = struct.unpack_from("<H", data, at + off)[0] | 0x1
        struct.pack_into("<H", data, at + off, flags)
    return bytes(data)


def _post_robot(env: Env, archive: bytes) -> httpx.Response:
    body = {"urdf": ur5_urdf_text(), "mesh_bundle": base64.b64encode(archive).decode()}
    return env.client.post("/v1/robots", json=body)


@pytest.mark.parametrize("case", sorted(BUNDLES))
def test_hostile_bundle(env: Env, case: str) -> None:
    """Every hostile archive: a 4xx naming mesh_bundle, the entry and the reason, quickly;
    nothing stored, nothing written outside the data directory's bundle folders."""
    make, status, words, entry = BUNDLES[case]
    archive = make()
    n_robots = len(env.client.get("/v1/robots").json()["robots"])
    t0 = time.monotonic()
    r = _post_robot(env, archive)
    elapsed = time.monotonic() - t0
    assert r.status_code == status, r.text
    detail = r.json()["detail"]
    assert detail["field"] == "mesh_bundle"
    assert words in detail["message"], detail
    if entry is not None:
        assert detail.get("file") == entry or entry in detail["message"], detail
    assert elapsed < REQUEST_TIME_LIMIT_S * 3
    assert len(env.client.get("/v1/robots").json()["robots"]) == n_robots
    bundles = env.server.data_dir / "bundles"
    assert not [p for p in bundles.glob(".tmp-*")], "a temporary folder was left"
    for escaped in (env.root / "x.stl", env.server.data_dir / "x.stl", bundles / "x.stl",
                    Path("/tmp/x.stl")):  # fmt: skip
        assert not escaped.exists() or escaped.stat().st_mtime < t0 - 1


def test_still_serving(env: Env) -> None:
    """After all of it: health, a new upload and a robot with its real bundle."""
    assert env.client.get("/healthz").status_code == 200
    r = env.client.post(
        "/v1/meshes", content=binary_stl(box_triangles((0.3, 0.2, 0.1))), headers=STL
    )
    assert r.status_code == 201, r.text
    r = _post_robot(env, ur5_zip())
    assert r.status_code == 201, r.text
    assert len(r.json()["mesh_bundle"]["files"]) == len(ur5_bundle_files())
    assert env.server.proc is not None
    rss_mb = max(v[1] for v in family_memory(env.server.proc.pid).values()) / 1024
    assert rss_mb < 600
