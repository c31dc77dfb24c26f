"""Tests of the SQLite job store: robots, atomic claims, fenced transitions, requeue, pairs."""

from __future__ import annotations

import math
import sqlite3
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from app.jobs.models import JobState
from app.jobs.store import JobStore, SqlitePairStore, dumps_result, new_id
from planner import PairOutcome, PairStatus

TASK: dict[str, Any] = {"robot": {"builtin": "arm3"}, "points": [{"id": "a", "q": [0, 0, 0]}]}


@pytest.fixture
def store(tmp_path: Path) -> Iterator[JobStore]:
    """A fresh store in a temporary directory."""
    s = JobStore(tmp_path / "sub" / "db.sqlite3")
    yield s
    s.close()


def _queue(store: JobStore, n: int) -> list[str]:
    return [store.create_job(task=TASK, n_points=1, name=f"j{k}").id for k in range(n)]


def test_new_store_is_wal_and_sound(store: JobStore) -> None:
    """The file is created with its directory, in WAL mode, and passes the integrity check."""
    assert store.path.is_file()
    con = sqlite3.connect(store.path)
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    con.close()
    assert store.integrity_check() == "ok"
    JobStore(store.path).close()  # re-opening an existing store is fine


def test_ids_are_random_hex() -> None:
    """Ids are 32 hex digits and never repeat."""
    ids = {new_id() for _ in range(1000)}
    assert len(ids) == 1000
    assert all(len(i) == 32 and int(i, 16) >= 0 for i in ids)


def test_robot_crud(store: JobStore) -> None:
    """Robots are stored with options and summary, listed in order, deleted once."""
    a = store.create_robot(name="a", urdf="<robot/>", options={"tool_frame": "t"}, summary={"d": 1})
    b = store.create_robot(name="b", urdf="<robot/>", options={}, summary={})
    got = store.get_robot(a.id)
    assert got is not None and got.options == {"tool_frame": "t"} and got.summary == {"d": 1}
    assert [r.id for r in store.list_robots()] == [a.id, b.id]
    assert store.delete_robot(a.id) and not store.delete_robot(a.id)
    assert store.get_robot(a.id) is None


def test_claims_follow_submission_order(store: JobStore) -> None:
    """claim_next takes the oldest queued job, bumps its attempt and returns its size."""
    ids = _queue(store, 3)
    claimed = [store.claim_next() for _ in range(3)]
    assert [c.id for c in claimed if c] == ids
    assert all(c is not None and c.attempt == 1 and c.n_points == 1 for c in claimed)
    assert store.claim_next() is None
    job = store.get_job(ids[0])
    assert job is not None and job.state is JobState.RUNNING and job.started_at is not None


def test_concurrent_claims_are_atomic(tmp_path: Path) -> None:
    """Threads with their own stores (connections) claim every job exactly once."""
    path = tmp_path / "db.sqlite3"
    seed = JobStore(path)
    ids = _queue(seed, 60)
    got: list[str] = []
    lock = threading.Lock()

    def claimer() -> None:
        s = JobStore(path)
        while (c := s.claim_next()) is not None:
            with lock:
                got.append(c.id)
        s.close()

    threads = [threading.Thread(target=claimer) for _ in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(got) == sorted(ids)
    assert seed.count_jobs(JobState.RUNNING) == 60
    seed.close()


def test_writes_are_fenced_by_attempt(store: JobStore) -> None:
    """A run's progress, stage and end apply only while the job is running with its attempt."""
    (jid,) = _queue(store, 1)
    c = store.claim_next()
    assert c is not None
    assert store.set_stage(jid, 1, "matrix") and store.set_progress(jid, 1, 3, 10)
    assert not store.set_progress(jid, 2, 4, 10)  # a run that is not this one
    assert store.requeue(jid, 1)
    assert not store.set_stage(jid, 1, "legs")  # requeued: run 1 is fenced off
    c2 = store.claim_next()
    assert c2 is not None and c2.attempt == 2
    assert not store.finish(jid, 1, "{}")
    assert store.run_should_stop(jid, 1) and not store.run_should_stop(jid, 2)
    assert store.finish(jid, 2, dumps_result({"x": math.inf, "y": [1.0]}))
    assert store.get_result(jid) == '{"x":null,"y":[1.0]}'
    job = store.get_job(jid)
    assert job is not None and job.state is JobState.SUCCEEDED and job.finished_at is not None
    assert (job.pairs_done, job.pairs_total) == (3, 10)  # progress kept across runs
    assert not store.fail(jid, 2, {"message": "late"})  # final states are final


def test_fail_and_cancel(store: JobStore) -> None:
    """fail stores the structured error; mark_cancelled applies to running runs only."""
    a, b = _queue(store, 2)
    assert not store.mark_cancelled(a, 0)  # queued jobs are cancelled by request_cancel
    store.claim_next()
    assert store.fail(a, 1, {"type": "TaskError", "message": "bad", "index": 2})
    job = store.get_job(a)
    assert job is not None and job.state is JobState.FAILED and job.error is not None
    assert job.error["index"] == 2
    store.claim_next()
    assert store.mark_cancelled(b, 1)
    job = store.get_job(b)
    assert job is not None and job.state is JobState.CANCELLED


def test_request_cancel(store: JobStore) -> None:
    """Queued: cancelled at once; running: flagged for its run; final: unchanged; unknown: None."""
    a, b = _queue(store, 2)
    store.claim_next()  # a runs
    job = store.request_cancel(a)
    assert job is not None and job.state is JobState.RUNNING and job.cancel_requested
    assert store.run_should_stop(a, 1)
    job = store.request_cancel(b)
    assert job is not None and job.state is JobState.CANCELLED and job.finished_at is not None
    assert store.claim_next() is None  # b is not claimable any more
    assert store.mark_cancelled(a, 1)
    job = store.request_cancel(a)
    assert job is not None and job.state is JobState.CANCELLED
    assert store.request_cancel("0" * 32) is None


def test_requeue_running_at_start(store: JobStore) -> None:
    """Jobs left running are requeued; their next claim is attempt 2, in submission order."""
    a, b, c = _queue(store, 3)
    store.claim_next()
    store.claim_next()
    assert sorted(store.requeue_running()) == sorted([a, b])
    assert [j.state for j in (store.get_job(a), store.get_job(b), store.get_job(c)) if j] == [
        JobState.QUEUED
    ] * 3
    first = store.claim_next()
    assert first is not None and (first.id, first.attempt) == (a, 2)


def test_list_jobs(store: JobStore) -> None:
    """Most recent first, limited, filtered by state."""
    ids = _queue(store, 5)
    store.claim_next()
    assert [j.id for j in store.list_jobs(limit=3)] == ids[::-1][:3]
    assert [j.id for j in store.list_jobs(state=JobState.RUNNING)] == [ids[0]]
    assert store.get_task(ids[1]) == TASK
    assert store.get_job("nope") is None and store.get_task("nope") is None


def test_plot_cache(store: JobStore) -> None:
    """A succeeded job's picture is cached next to its result."""
    (jid,) = _queue(store, 1)
    store.claim_next()
    store.finish(jid, 1, "{}")
    assert store.get_plot(jid) is None
    store.set_plot(jid, b"\x89PNG")
    assert store.get_plot(jid) == b"\x89PNG"


def test_pair_store_round_trip(store: JobStore) -> None:
    """Outcomes round-trip exactly (inf included), puts are idempotent, many keys are fine."""
    ps = SqlitePairStore(store)
    ok = PairOutcome(PairStatus.OK, 0.123456789012345, 0.2, (0.1, -0.25, 1e-17), 1, 40, 0.01)
    bad = PairOutcome(PairStatus.FAILED, math.inf, math.inf, (), 1, 0, 0.0, "uncontrollable")
    ps.put("k1", ok)
    ps.put("k2", bad)
    ps.put("k1", bad)  # the first outcome stored under a key stays
    keys = [f"x{k}" for k in range(1200)] + ["k1", "k2"]
    got = ps.get_many(keys)
    assert got == {"k1": ok, "k2": bad}
    assert store.count_pairs() == 2
    assert store.get_pairs(["k2"])["k2"] == (
        '{"status": "failed", "duration_s": null, "line_duration_s": null, "params": [], '
        '"n_via": 1, "evaluations": 0, "wall_time_s": 0.0, "message": "uncontrollable"}'
    )


def test_requeue_honours_a_requested_cancel(store: JobStore) -> None:
    """A running job flagged for cancel is cancelled, not requeued, when its run is given up."""
    a, b = _queue(store, 2)
    store.claim_next()
    store.claim_next()
    store.request_cancel(a)
    store.request_cancel(b)
    assert not store.requeue(a, 1)
    assert store.requeue_running() == []
    for jid in (a, b):
        job = store.get_job(jid)
        assert job is not None and job.state is JobState.CANCELLED and job.finished_at
