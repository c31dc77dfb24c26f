"""Shared pieces of the hardening tests (``tests/app/test_hardening_*.py``).

A real ``cycletime serve`` in a subprocess (the end-to-end tests' :class:`Server`), the memory of
its processes read from ``/proc``, waiting for jobs, a job stored straight into a server's
database, and task builders with the cheapest planning options.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from app.jobs.store import JobStore, dumps_result
from tests.app.test_e2e import Server, _alive, _descendants
from tests.helpers import FINAL, wait_job

__all__ = [
    "FINAL",
    "LINE_ONLY",
    "Server",
    "alive",
    "descendants",
    "family_memory",
    "inject_succeeded",
    "memory_kb",
    "store_of",
    "task",
    "wait_job",
]

LINE_ONLY: dict[str, Any] = {"transfer": {"optimizer": "none"}}
"""The cheapest transfers: the straight joint line, timed."""

HOLES = [[0.95, -0.2, 0.45], [0.95, 0.2, 0.45], [0.95, 0.0, 0.65], [0.95, 0.2, 0.65]]
"""Four reachable tool positions of the built-in arm, m."""

alive = _alive
descendants = _descendants


def task(points: list[dict[str, Any]] | None = None, **changes: Any) -> dict[str, Any]:
    """A task on the built-in arm (default: the four holes) with straight-line transfers."""
    doc: dict[str, Any] = {
        "robot": {"builtin": "arm3"},
        "points": points
        if points is not None
        else [{"id": f"h{k}", "position": p} for k, p in enumerate(HOLES)],
        "options": LINE_ONLY,
    }
    doc.update(changes)
    return doc


def memory_kb(pid: int) -> tuple[int, int]:
    """(current, peak) resident memory of a process, kB (``VmRSS``, ``VmHWM``); (0, 0) if gone."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return 0, 0
    fields = dict(line.split(":", 1) for line in text.splitlines() if ":" in line)

    def kb(key: str) -> int:
        return int(fields.get(key, "0 kB").split()[0])

    return kb("VmRSS"), kb("VmHWM")


def family_memory(pid: int) -> dict[int, tuple[int, int]]:
    """pid -> (current, peak) resident kB of a process and each of its descendants."""
    return {p: memory_kb(p) for p in {pid, *descendants(pid)}}


def store_of(server: Server) -> JobStore:
    """A store on the server's database, opened by the test process (close it after use)."""
    return JobStore(server.data_dir / "cycletime.sqlite3")


def inject_succeeded(
    server: Server, task_doc: Mapping[str, Any], result: Mapping[str, Any], name: str = ""
) -> str:
    """Store a succeeded job with ``result`` straight into a server's database; its id.

    For servers whose queue is paused (``CYCLETIME_CONCURRENT_JOBS=0``): nothing else claims it.
    """
    store = store_of(server)
    try:
        job = store.create_job(
            task=task_doc, n_points=len(task_doc["points"]), name=name, robot_name="arm3"
        )
        claimed = store.claim_next()
        assert claimed is not None and claimed.id == job.id, "the queue was not empty"
        assert store.finish(job.id, claimed.attempt, dumps_result(result))
        return job.id
    finally:
        store.close()
