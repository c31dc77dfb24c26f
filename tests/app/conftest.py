"""Fixtures of the service tests: settings on a temporary data directory, TestClient apps.

* ``paused`` — one app per module whose queue is paused (``concurrent_jobs=0``): jobs are
  accepted and stay queued, so routes can be tested without running the planner. It holds one
  succeeded job, inserted through the store with a result planned in-process.
* ``make_client`` — a fresh app with a running job manager, for tests that run jobs.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

import planner
from app.api.deps import get_settings
from app.core.config import Settings
from app.jobs.store import JobStore, dumps_result
from app.main import create_app
from app.schemas.planning import EXAMPLE_TASK
from tests.helpers import vendor_urdf

UR5 = "ur_description/urdf/ur5_robot.urdf"
UR5_ARM = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"]
UR5_WRIST = {"wrist_1_joint": -1.2, "wrist_2_joint": 0.7, "wrist_3_joint": 0.3}


def make_settings(data_dir: Path, **overrides: Any) -> Settings:
    """Test settings: one pair worker, one helper, frequent progress writes, quiet log.

    Job processes keep the server's priority (``job_nice=0``): on a machine shared with other
    work, niced jobs would make the tests slow, not the service better.
    """
    values: dict[str, Any] = {
        "data_dir": data_dir,
        "workers": 1,
        "job_nice": 0,
        "helper_processes": 1,
        "progress_interval_s": 0.05,
        "log_level": "WARNING",
    }
    values.update(overrides)
    return Settings(**values)


@pytest.fixture(scope="session")
def example_task() -> dict[str, Any]:
    """The normalized task document of the API's job example (4 holes on arm3)."""
    return planner.Task.from_dict(EXAMPLE_TASK).as_dict()


@pytest.fixture(scope="session")
def example_result(example_task: dict[str, Any]) -> dict[str, Any]:
    """The example task planned in-process (the reference result)."""
    return planner.plan(example_task).as_dict()


@pytest.fixture(scope="session")
def ur5_urdf() -> str:
    """The UR5 URDF text of example-robot-data."""
    return vendor_urdf(UR5).read_text()


@dataclass
class Paused:
    """A paused app: its client, store, settings and one succeeded job."""

    app: FastAPI
    client: TestClient
    store: JobStore
    settings: Settings
    finished_id: str
    result: dict[str, Any]

    def override(self, **changes: Any) -> None:
        """Serve the routes with changed settings (dependency override)."""
        changed = self.settings.model_copy(update=changes)
        self.app.dependency_overrides[get_settings] = lambda: changed


@pytest.fixture(scope="module")
def paused(
    tmp_path_factory: pytest.TempPathFactory,
    example_task: dict[str, Any],
    example_result: dict[str, Any],
) -> Iterator[Paused]:
    """A module's paused app (see the module docstring)."""
    settings = make_settings(tmp_path_factory.mktemp("paused"), concurrent_jobs=0)
    app = create_app(settings)
    with TestClient(app) as client:
        store: JobStore = app.state.store
        job = store.create_job(task=example_task, n_points=4, name="four holes", robot_name="arm3")
        claimed = store.claim_next()
        assert claimed is not None and claimed.id == job.id
        assert store.finish(job.id, claimed.attempt, dumps_result(example_result))
        yield Paused(app, client, store, settings, job.id, example_result)


@pytest.fixture
def api(paused: Paused) -> Iterator[Paused]:
    """The module's paused app, its setting overrides removed after each test."""
    yield paused
    paused.app.dependency_overrides.clear()


@pytest.fixture
def make_client(tmp_path: Path) -> Iterator[Callable[..., TestClient]]:
    """Factory of apps with a running job manager on this test's data directory."""
    clients: list[TestClient] = []

    def make(**overrides: Any) -> TestClient:
        settings = make_settings(tmp_path / f"data{len(clients)}", **overrides)
        client = TestClient(create_app(settings))
        client.__enter__()
        clients.append(client)
        return client

    yield make
    for c in clients:
        c.__exit__(None, None, None)
