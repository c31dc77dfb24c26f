"""Tests of the helper processes: their functions, and a pool that survives crashes and hangs."""

from __future__ import annotations

import json
import os
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest

from app.api.deps import get_helpers
from app.schemas.planning import EXAMPLE_URDF
from app.services import offload
from app.services.offload import HelperError, HelperPool
from tests.app.conftest import Paused


@pytest.fixture(scope="module")
def pool() -> Iterator[HelperPool]:
    """One helper process, 20 s per call by default."""
    p = HelperPool(1, 20.0, "WARNING")
    p.start()
    yield p
    p.close()


def test_call_returns_the_result(pool: HelperPool) -> None:
    """A call runs in the helper and returns its value."""
    out = pool.call(offload.inspect_robot, {"urdf": EXAMPLE_URDF})
    assert out["ok"]["joint_names"] == ["j1", "j2"]
    assert pool.call(os.getpid) != os.getpid()


def test_hang_is_stopped_and_the_pool_replaced(pool: HelperPool) -> None:
    """A call over its time limit raises HelperError at once; the next call works."""
    t0 = time.monotonic()
    with pytest.raises(HelperError, match=r"longer than 0\.3 s"):
        pool.call(time.sleep, 30, timeout_s=0.3)
    assert time.monotonic() - t0 < 5
    before = pool.restarts
    assert pool.call(sum, [1, 2]) == 3
    assert pool.restarts == before


def test_crash_is_reported_and_the_pool_replaced(pool: HelperPool) -> None:
    """A helper that dies gives HelperError; the pool is replaced and serves again."""
    restarts = pool.restarts
    with pytest.raises(HelperError, match="died"):
        pool.call(os._exit, 3)
    assert pool.restarts == restarts + 1
    assert pool.call(sum, [2, 3]) == 5


def test_helper_started_by_a_finished_thread_lives_on(pool: HelperPool) -> None:
    """A helper that a request thread started survives that thread (it watches the server)."""
    with pytest.raises(HelperError):
        pool.call(os._exit, 3)  # the replacement pool starts its process on the next call
    got: list[int] = []
    t = threading.Thread(target=lambda: got.append(pool.call(os.getpid)))
    t.start()
    t.join()
    time.sleep(0.3)
    assert pool.call(os.getpid) == got[0]


def test_closed_pool_refuses() -> None:
    """After close, calls raise HelperError."""
    p = HelperPool(1, 5.0)
    with pytest.raises(HelperError, match="not running"):
        p.call(sum, [1])


def test_inspect_robot_errors_are_dicts() -> None:
    """Loader errors come back as the planner's structured detail (never raised)."""
    out = offload.inspect_robot({"urdf": "<robot name='x'/>"})
    assert out["error"]["type"] == "RobotModelError"
    out = offload.inspect_robot({"builtin": "arm3", "limits": {"elbow": {"effort": [1, 2]}}})
    assert out["error"]["field"] == "limits.elbow.effort" and out["error"]["joint"] == "elbow"


def test_check_task_names_the_point() -> None:
    """A configuration outside the limits is reported with its point index and joint."""
    doc = {
        "robot": {"builtin": "arm3"},
        "points": [{"id": "a", "q": [0, 0, 0]}, {"id": "b", "q": [0, 0, 3]}],
    }
    out = offload.check_task(doc)
    assert {k: out["error"][k] for k in ("field", "index", "joint")} == {
        "field": "points[1].q[2]",
        "index": 1,
        "joint": "elbow",
    }
    assert (
        offload.check_task({"robot": {"builtin": "arm3"}, "points": []})["error"]["field"]
        == "points"
    )
    assert "ok" in offload.check_task({"robot": {"builtin": "arm3"}, "points": doc["points"][:1]})


def test_leg_document_zero_length_leg(example_result: dict[str, Any]) -> None:
    """A leg of zero duration is one sample at rest (no torque computed)."""
    result = json.loads(json.dumps(example_result))
    leg = result["legs"][0]
    leg.update(duration_s=0.0, q_to=leg["q_from"], params=[])
    task = json.dumps({"robot": {"builtin": "arm3"}})
    out = offload.leg_document(task, json.dumps(result), "j", 0, 0.01, 1000, "json")
    doc = json.loads(out["ok"])
    assert doc["t"] == [0.0] and doc["q"] == [leg["q_from"]] and doc["tau"] is None
    assert doc["qd"] == [[0.0, 0.0, 0.0]]


def test_helper_failure_is_503(api: Paused) -> None:
    """A crashed or hung helper makes the request 503 with the reason, not 500."""

    class Broken:
        def call(self, *args: Any, **kwargs: Any) -> Any:
            raise HelperError("the helper process working on the request died")

    api.app.dependency_overrides[get_helpers] = lambda: Broken()
    r = api.client.post("/v1/robots", json={"urdf": EXAMPLE_URDF})
    assert r.status_code == 503
    assert r.json() == {
        "detail": {
            "type": "ServiceUnavailable",
            "message": "the service could not finish the request: "
            "the helper process working on the request died",
        }
    }
