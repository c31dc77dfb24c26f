"""Shared test helpers: paths of vendor URDFs shipped by the example-robot-data package, an
in-memory pair store, and the service's job submit and polling helpers (for a ``TestClient`` or
an ``httpx.Client`` on a running server)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Mapping
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from planner.matrix.fill import PairOutcome

__all__ = ["FINAL", "DictStore", "JobClient", "is_final", "submit_job", "vendor_urdf", "wait_job"]

FINAL = ("succeeded", "failed", "cancelled")
"""The final job states."""


@cache
def _erd_root() -> Path:
    from importlib import metadata

    dist = metadata.distribution("example-robot-data")
    for f in dist.files or []:
        if str(f).endswith("robots/ur_description/urdf/ur5_robot.urdf"):
            return Path(str(dist.locate_file(f))).parents[2]
    raise RuntimeError(f"example-robot-data robots not found (python {sys.executable})")


def vendor_urdf(relpath: str) -> Path:
    """Path of a URDF in example-robot-data, e.g. ``ur_description/urdf/ur5_robot.urdf``."""
    path = _erd_root() / relpath
    if not path.is_file():
        raise FileNotFoundError(path)
    return path


class DictStore:
    """An in-memory :class:`planner.matrix.fill.PairStore` (``gets`` counts its reads)."""

    def __init__(self) -> None:
        self.data: dict[str, PairOutcome] = {}
        self.gets = 0

    def get_many(self, keys: Any) -> dict[str, PairOutcome]:
        self.gets += 1
        return {k: self.data[k] for k in keys if k in self.data}

    def put(self, key: str, outcome: PairOutcome) -> None:
        self.data[key] = outcome


class JobClient(Protocol):
    """What the job helpers need of a client: ``TestClient`` and ``httpx.Client`` both fit."""

    def get(self, url: str) -> Any: ...

    def post(self, url: str, *, json: Any = None) -> Any: ...


def is_final(job: Mapping[str, Any]) -> bool:
    """True when a job's status is in a final state."""
    return job["state"] in FINAL


def submit_job(client: JobClient, doc: Mapping[str, Any]) -> dict[str, Any]:
    """``POST /v1/jobs`` a task; asserts the 202 and returns the job's status."""
    r = client.post("/v1/jobs", json=doc)
    assert r.status_code == 202, r.text
    return dict(r.json())


def wait_job(
    client: JobClient,
    jid: str,
    until: Callable[[dict[str, Any]], bool] = is_final,
    timeout_s: float = 120.0,
    poll_s: float = 0.02,
) -> dict[str, Any]:
    """Poll ``GET /v1/jobs/{jid}`` until ``until(status)`` (default: a final state) and return
    the status; fails the test after ``timeout_s``."""
    t0 = time.monotonic()
    while True:
        r = client.get(f"/v1/jobs/{jid}")
        assert r.status_code == 200, r.text
        job = dict(r.json())
        if until(job):
            return job
        assert time.monotonic() - t0 < timeout_s, job
        time.sleep(poll_s)
