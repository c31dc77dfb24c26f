"""Tests of one job run, in-process: success, planner errors, fencing, unexpected errors."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

import planner
from app.jobs import pipeline
from app.jobs.models import JobState
from app.jobs.store import JobStore


@pytest.fixture
def store(tmp_path: Path) -> Iterator[JobStore]:
    """A fresh store."""
    s = JobStore(tmp_path / "db.sqlite3")
    yield s
    s.close()


def _claim(store: JobStore, task: dict[str, Any]) -> tuple[str, int]:
    job = store.create_job(task=task, n_points=len(task["points"]))
    claimed = store.claim_next()
    assert claimed is not None and claimed.id == job.id
    return job.id, claimed.attempt


def test_stages_are_the_planners(store: JobStore) -> None:
    """The run reports the planner's stages as each begins (structured: name and lazy round);
    the docstrings of the pipeline and the status list all of them."""
    task = {**planner.example_task("plate"), "options": {"matrix": {"mode": "lazy"}}}
    task["points"] = task["points"][:6]
    jid, attempt = _claim(store, task)
    seen: list[tuple[str, int]] = []
    assert pipeline.run(store, jid, attempt, on_stage=lambda s, r: seen.append((s, r)))
    names = [s for s, _ in seen]
    assert set(names) <= set(planner.STAGES) and names[0] == "ik" and names[-1] == "legs"
    assert pipeline.STAGES == planner.STAGES and pipeline.FILL_STAGE in names
    assert all(r >= 1 for s, r in seen if s == pipeline.FILL_STAGE)  # a lazy matrix's rounds
    job = store.get_job(jid)
    assert job is not None and job.stage == "done"  # a succeeded job's stage
    from app.schemas.jobs import JobStatus

    described = JobStatus.model_fields["stage"].description or ""
    for stage in planner.STAGES:
        assert f"``{stage}``" in (pipeline.__doc__ or ""), stage
        assert stage in described, stage


def test_run_succeeds_like_the_planner(
    store: JobStore, example_task: dict[str, Any], example_result: dict[str, Any]
) -> None:
    """A run stores the planner's result; every pair goes to the pair store; progress is full."""
    jid, attempt = _claim(store, example_task)
    assert pipeline.run(store, jid, attempt) is JobState.SUCCEEDED
    job = store.get_job(jid)
    assert job is not None and job.state is JobState.SUCCEEDED and job.stage == "done"
    assert job.fraction == 1.0 and job.eta_s == 0.0
    assert job.pairs_done == job.pairs_total == example_result["matrix"]["pairs_total"]
    doc = json.loads(store.get_result(jid) or "")
    assert doc["order"] == example_result["order"]
    assert doc["cycle_time_s"] == example_result["cycle_time_s"]
    assert doc["matrix_s"] == example_result["matrix_s"]
    assert store.count_pairs() == job.pairs_total
    # The same task again is served from the pair store.
    jid2, attempt2 = _claim(store, example_task)
    pipeline.run(store, jid2, attempt2)
    doc2 = json.loads(store.get_result(jid2) or "")
    assert doc2["matrix"]["pairs_computed"] == 0
    assert doc2["matrix"]["pairs_reused"] == job.pairs_total
    assert doc2["cycle_time_s"] == doc["cycle_time_s"]


def test_planner_error_fails_the_job_with_detail(
    store: JobStore, example_task: dict[str, Any]
) -> None:
    """An unreachable point fails the job with the planner's structured error."""
    task = {**example_task, "points": [*example_task["points"]]}
    task["points"][2] = {"id": "far", "position": [3.0, 0.0, 0.5]}
    jid, attempt = _claim(store, task)
    assert pipeline.run(store, jid, attempt) is JobState.FAILED
    job = store.get_job(jid)
    assert job is not None and job.error is not None
    assert job.error["type"] == "IKError"
    assert job.error["unreachable"][0]["id"] == "far"
    assert job.error["unreachable"][0]["index"] == 2
    assert "far" in job.error["message"]


def test_fenced_run_stops_and_writes_nothing(store: JobStore, example_task: dict[str, Any]) -> None:
    """A run whose job was requeued meanwhile stops at the fill and records no end."""
    task = {**example_task, "options": {"transfer": {"max_evaluations": 41}}}
    jid, attempt = _claim(store, task)
    assert store.requeue(jid, attempt)
    assert pipeline.run(store, jid, attempt) is None
    job = store.get_job(jid)
    assert job is not None and job.state is JobState.QUEUED and store.get_result(jid) is None


def test_cancel_flag_stops_the_fill(store: JobStore, example_task: dict[str, Any]) -> None:
    """A cancel requested before the fill stops it at once: cancelled, no pair computed."""
    task = {**example_task, "options": {"transfer": {"max_evaluations": 42}}}
    jid, attempt = _claim(store, task)
    store.request_cancel(jid)
    assert pipeline.run(store, jid, attempt) is JobState.CANCELLED
    job = store.get_job(jid)
    assert job is not None and job.state is JobState.CANCELLED and store.count_pairs() == 0


def test_unexpected_error_fails_the_job(
    store: JobStore, example_task: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A bug in the planner fails the job with an InternalError naming the exception."""

    def boom(*args: Any, **kwargs: Any) -> Any:
        raise ZeroDivisionError("oops")

    monkeypatch.setattr(planner, "plan", boom)
    jid, attempt = _claim(store, example_task)
    assert pipeline.run(store, jid, attempt) is JobState.FAILED
    job = store.get_job(jid)
    assert job is not None and job.error == {
        "type": "InternalError",
        "message": "the planner failed unexpectedly: ZeroDivisionError: oops",
    }


def test_missing_job(store: JobStore) -> None:
    """A run of a job that does not exist does nothing."""
    assert pipeline.run(store, "0" * 32, 1) is None
