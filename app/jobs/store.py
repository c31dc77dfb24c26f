"""The durable store of the service: robots, jobs, results and T_ij pair outcomes, in SQLite.

One file in the data directory, in WAL mode, so that the server's request threads read while a
job process writes. Every thread and every process opens its own connection (a
:class:`JobStore` hands each thread one). Writes of a job run are *fenced*: they apply only while
the job is ``running`` with that run's attempt number, so a run that was given up on (time limit,
cancel, restart) can never overwrite what came after it.

Tables: ``robots`` (with the description of a robot's mesh bundle, whose files are under the
data directory); ``meshes`` (uploaded STL/OBJ files by SHA-256, their bytes as a blob); ``jobs``
(state, stage, progress, attempt, task document, error); ``results`` (result document and the
cached plot); ``pairs`` (:func:`planner.pair_key` -> :meth:`planner.PairOutcome.as_dict` JSON,
shared by all jobs: :class:`SqlitePairStore`).
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import secrets
import sqlite3
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from app.jobs.models import ClaimedJob, JobRecord, JobState, MeshRecord, RobotRecord
from planner import PairOutcome, json_safe

__all__ = [
    "JobStore",
    "QueueFullError",
    "SqlitePairStore",
    "dumps_result",
    "json_safe",
    "new_id",
    "read_mesh_data",
]

logger = logging.getLogger(__name__)

SCHEMA_VERSION = 1
_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS robots (
    id TEXT PRIMARY KEY,
    name TEXT NOT NULL,
    urdf TEXT NOT NULL,
    options TEXT NOT NULL,
    summary TEXT NOT NULL,
    created_at REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS jobs (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT NOT NULL UNIQUE,
    state TEXT NOT NULL,
    stage TEXT,
    pairs_done INTEGER NOT NULL DEFAULT 0,
    pairs_total INTEGER NOT NULL DEFAULT 0,
    attempt INTEGER NOT NULL DEFAULT 0,
    cancel_requested INTEGER NOT NULL DEFAULT 0,
    error TEXT,
    name TEXT NOT NULL DEFAULT '',
    n_points INTEGER NOT NULL,
    robot_id TEXT,
    robot_name TEXT NOT NULL DEFAULT '',
    task TEXT NOT NULL,
    created_at REAL NOT NULL,
    started_at REAL,
    finished_at REAL,
    updated_at REAL NOT NULL,
    pid INTEGER,
    fraction REAL NOT NULL DEFAULT 0,
    eta_s REAL,
    waiting TEXT
);
CREATE INDEX IF NOT EXISTS jobs_by_state ON jobs (state, seq);
CREATE TABLE IF NOT EXISTS results (
    job_id TEXT PRIMARY KEY REFERENCES jobs (id),
    doc TEXT NOT NULL,
    plot BLOB
);
CREATE TABLE IF NOT EXISTS meshes (
    id TEXT PRIMARY KEY,
    name TEXT NOT NULL,
    format TEXT NOT NULL,
    bytes INTEGER NOT NULL,
    triangles INTEGER NOT NULL,
    vertices INTEGER NOT NULL,
    bounds TEXT NOT NULL,
    data BLOB NOT NULL,
    created_at REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS pairs (
    key TEXT PRIMARY KEY,
    outcome TEXT NOT NULL,
    created_at REAL NOT NULL
) WITHOUT ROWID;
"""
_JOB_COLUMNS = (
    "id, seq, state, stage, pairs_done, pairs_total, attempt, cancel_requested, error, name, "
    "n_points, robot_id, robot_name, created_at, started_at, finished_at, updated_at, pid, "
    "fraction, eta_s, waiting"
)
_ADDED_COLUMNS = {"fraction": "REAL NOT NULL DEFAULT 0", "eta_s": "REAL", "waiting": "TEXT"}
"""Columns of ``jobs`` added after the first schema: a store made before them gets them."""
_ADDED_ROBOT_COLUMNS = {"bundle": "TEXT"}
"""Columns of ``robots`` added after the first schema."""
_MESH_COLUMNS = "id, name, format, bytes, triangles, vertices, bounds, created_at"
_IN_CHUNK = 500  # keys per SELECT ... IN (...): well below SQLite's variable limit


class QueueFullError(RuntimeError):
    """The queue holds its bound of jobs (``CYCLETIME_MAX_QUEUED_JOBS``): a submission is
    refused, not queued."""

    def __init__(self, queued: int, bound: int) -> None:
        super().__init__(f"{queued} jobs are queued, the bound is {bound}")
        self.queued = queued
        self.bound = bound


def new_id() -> str:
    """A random, unguessable id: 128 bits as 32 hex digits."""
    return secrets.token_hex(16)


def _states(states: Sequence[JobState]) -> str:
    return ", ".join(f"'{s.value}'" for s in states)


class JobStore:
    """The SQLite store in one file; safe to share between threads (one connection per thread).

    Parameters
    ----------
    path
        The database file; its directory is created if missing.
    timeout_s
        How long a write waits for another writer's lock, s.
    """

    def __init__(
        self, path: str | Path, *, timeout_s: float = 30.0, read_timeout_s: float = 2.0
    ) -> None:
        self.path = Path(path)
        self.timeout_s = timeout_s
        self.read_timeout_s = read_timeout_s
        self._local = threading.local()
        self._lock = threading.Lock()
        self._connections: list[sqlite3.Connection] = []
        self._closed = False
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._con.executescript(
            f"BEGIN IMMEDIATE; {_SCHEMA} INSERT OR IGNORE INTO meta (key, value) "
            f"VALUES ('schema_version', '{SCHEMA_VERSION}'); COMMIT;"
        )
        with self._write() as con:  # a store made before the progress columns gets them
            have = {row[1] for row in con.execute("PRAGMA table_info(jobs)")}
            for name, decl in _ADDED_COLUMNS.items():
                if name not in have:
                    con.execute(f"ALTER TABLE jobs ADD COLUMN {name} {decl}")
            have = {row[1] for row in con.execute("PRAGMA table_info(robots)")}
            for name, decl in _ADDED_ROBOT_COLUMNS.items():
                if name not in have:
                    con.execute(f"ALTER TABLE robots ADD COLUMN {name} {decl}")

    # ---------------------------------------------------------------------------- connections

    @property
    def _con(self) -> sqlite3.Connection:
        con: sqlite3.Connection | None = getattr(self._local, "con", None)
        if con is None:
            if self._closed:
                raise RuntimeError("the job store is closed")
            con = sqlite3.connect(
                self.path,
                timeout=self.timeout_s,
                isolation_level=None,  # autocommit; transactions are explicit
                check_same_thread=False,  # used by one thread only; closed by close()
            )
            con.execute("PRAGMA journal_mode=WAL")
            con.execute("PRAGMA synchronous=NORMAL")
            con.execute("PRAGMA foreign_keys=ON")
            con.row_factory = sqlite3.Row
            self._local.con = con
            with self._lock:
                self._connections.append(con)
        return con

    @property
    def _reader(self) -> sqlite3.Connection:
        """This thread's read-only connection (``query_only``, short busy timeout).

        For reads on the server's event loop: in WAL mode a read never waits for a writer, and
        should SQLite ever report the database busy (recovery after a crash, say) the wait is
        bounded by ``read_timeout_s``, not by the writers' ``timeout_s``.
        """
        con: sqlite3.Connection | None = getattr(self._local, "reader", None)
        if con is None:
            if self._closed:
                raise RuntimeError("the job store is closed")
            con = sqlite3.connect(
                self.path,
                timeout=self.read_timeout_s,
                isolation_level=None,
                check_same_thread=False,
            )
            con.execute("PRAGMA query_only=1")
            con.row_factory = sqlite3.Row
            self._local.reader = con
            with self._lock:
                self._connections.append(con)
        return con

    @contextmanager
    def _write(self) -> Iterator[sqlite3.Connection]:
        """A write transaction, holding the write lock from its start (BEGIN IMMEDIATE)."""
        con = self._con
        con.execute("BEGIN IMMEDIATE")
        try:
            yield con
        except BaseException:
            con.execute("ROLLBACK")
            raise
        con.execute("COMMIT")

    def close(self) -> None:
        """Close every connection this store opened (in any thread)."""
        with self._lock:
            self._closed = True
            for con in self._connections:
                with contextlib.suppress(sqlite3.Error):  # closing is best effort
                    con.close()
            self._connections.clear()
        self._local = threading.local()

    def ping(self) -> None:
        """Raise :class:`sqlite3.Error` unless the database answers."""
        self._con.execute("SELECT 1 FROM meta LIMIT 1").fetchall()

    def integrity_check(self) -> str:
        """SQLite's ``PRAGMA integrity_check`` verdict (``"ok"`` when sound)."""
        return str(self._con.execute("PRAGMA integrity_check").fetchone()[0])

    # ---------------------------------------------------------------------------- robots

    def create_robot(
        self,
        *,
        name: str,
        urdf: str,
        options: Mapping[str, Any],
        summary: Mapping[str, Any],
        bundle: Mapping[str, Any] | None = None,
    ) -> RobotRecord:
        """Store a robot (with the description of its mesh bundle); returns it with its new id."""
        rid, now = new_id(), time.time()
        with self._write() as con:
            con.execute(
                "INSERT INTO robots (id, name, urdf, options, summary, created_at, bundle) "
                "VALUES (?, ?, ?, ?, ?, ?, ?)",
                (
                    rid,
                    name,
                    urdf,
                    json.dumps(options),
                    json.dumps(summary),
                    now,
                    None if bundle is None else json.dumps(bundle),
                ),
            )
        return RobotRecord(
            rid,
            name,
            urdf,
            dict(options),
            dict(summary),
            now,
            None if bundle is None else dict(bundle),
        )

    def robot_bundles(self) -> set[str]:
        """The ids of the mesh bundles stored robots use."""
        rows = self._con.execute("SELECT bundle FROM robots WHERE bundle IS NOT NULL")
        return {str(json.loads(r["bundle"])["id"]) for r in rows}

    def get_robot(self, robot_id: str) -> RobotRecord | None:
        """The stored robot, or ``None``."""
        row = self._con.execute("SELECT * FROM robots WHERE id = ?", (robot_id,)).fetchone()
        return None if row is None else _robot(row)

    def list_robots(self) -> list[RobotRecord]:
        """Every stored robot, oldest first."""
        rows = self._con.execute("SELECT * FROM robots ORDER BY created_at, id").fetchall()
        return [_robot(r) for r in rows]

    def delete_robot(self, robot_id: str) -> bool:
        """Delete a stored robot; False when there is none with that id."""
        with self._write() as con:
            return con.execute("DELETE FROM robots WHERE id = ?", (robot_id,)).rowcount == 1

    # ---------------------------------------------------------------------------- meshes

    def put_mesh(self, rec: MeshRecord, data: bytes) -> tuple[MeshRecord, bool]:
        """Store a mesh under its id unless it is there; returns the stored record and whether
        this call stored it (False: the same bytes were stored before, that record is kept)."""
        with self._write() as con:
            cur = con.execute(
                f"INSERT OR IGNORE INTO meshes ({_MESH_COLUMNS}, data) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    rec.id,
                    rec.name,
                    rec.format,
                    rec.bytes,
                    rec.triangles,
                    rec.vertices,
                    json.dumps(rec.bounds),
                    rec.created_at,
                    data,
                ),
            )
            created = cur.rowcount == 1
            row = con.execute(
                f"SELECT {_MESH_COLUMNS} FROM meshes WHERE id = ?", (rec.id,)
            ).fetchone()
        return _mesh(row), created

    def get_mesh(self, mesh_id: str) -> MeshRecord | None:
        """A stored mesh's record, or ``None``."""
        row = self._con.execute(
            f"SELECT {_MESH_COLUMNS} FROM meshes WHERE id = ?", (mesh_id,)
        ).fetchone()
        return None if row is None else _mesh(row)

    def get_meshes(self, ids: Sequence[str]) -> dict[str, MeshRecord]:
        """The records of those of ``ids`` that are stored."""
        out: dict[str, MeshRecord] = {}
        unique = list(dict.fromkeys(ids))
        for k in range(0, len(unique), _IN_CHUNK):
            chunk = unique[k : k + _IN_CHUNK]
            marks = ", ".join("?" * len(chunk))
            for row in self._con.execute(
                f"SELECT {_MESH_COLUMNS} FROM meshes WHERE id IN ({marks})", chunk
            ):
                out[row["id"]] = _mesh(row)
        return out

    def mesh_data(self, mesh_id: str) -> bytes | None:
        """A stored mesh's file bytes, or ``None``."""
        row = self._con.execute("SELECT data FROM meshes WHERE id = ?", (mesh_id,)).fetchone()
        return None if row is None else bytes(row["data"])

    def list_meshes(self, *, limit: int = 50, offset: int = 0) -> list[MeshRecord]:
        """Stored meshes, the most recent first."""
        rows = self._con.execute(
            f"SELECT {_MESH_COLUMNS} FROM meshes ORDER BY created_at DESC, id LIMIT ? OFFSET ?",
            (limit, offset),
        ).fetchall()
        return [_mesh(r) for r in rows]

    def count_meshes(self) -> int:
        """Number of stored meshes."""
        return int(self._con.execute("SELECT COUNT(*) FROM meshes").fetchone()[0])

    def jobs_using(self, text: str) -> list[str]:
        """Ids of the queued and running jobs whose task document contains ``text`` (a mesh id
        or a bundle id: 64 hex digits, which only a reference to it holds)."""
        unfinished = _states((JobState.QUEUED, JobState.RUNNING))
        rows = self._con.execute(
            f"SELECT id FROM jobs WHERE state IN ({unfinished}) AND instr(task, ?) > 0 "
            "ORDER BY seq",
            (text,),
        ).fetchall()
        return [str(r["id"]) for r in rows]

    def delete_mesh(self, mesh_id: str) -> bool:
        """Delete a stored mesh; False when there is none with that id."""
        with self._write() as con:
            return con.execute("DELETE FROM meshes WHERE id = ?", (mesh_id,)).rowcount == 1

    # ---------------------------------------------------------------------------- jobs

    def create_job(
        self,
        *,
        task: Mapping[str, Any],
        n_points: int,
        name: str = "",
        robot_id: str | None = None,
        robot_name: str = "",
        max_queued: int | None = None,
    ) -> JobRecord:
        """Queue a job for ``task`` (its robot already resolved); returns the new record.

        Raises
        ------
        QueueFullError
            ``max_queued`` jobs are already queued (counted in the insert's transaction, so
            concurrent submissions never exceed the bound).
        """
        jid, now = new_id(), time.time()
        with self._write() as con:
            if max_queued is not None:
                queued = int(
                    con.execute("SELECT COUNT(*) FROM jobs WHERE state = 'queued'").fetchone()[0]
                )
                if queued >= max_queued:
                    raise QueueFullError(queued, max_queued)
            con.execute(
                "INSERT INTO jobs (id, state, n_points, name, robot_id, robot_name, task, "
                "created_at, updated_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    jid,
                    JobState.QUEUED.value,
                    n_points,
                    name,
                    robot_id,
                    robot_name,
                    json.dumps(task),
                    now,
                    now,
                ),
            )
        job = self.get_job(jid)
        assert job is not None
        return job

    def get_job(self, job_id: str, *, reader: bool = False) -> JobRecord | None:
        """The job, or ``None`` (``reader``: on this thread's read-only connection)."""
        con = self._reader if reader else self._con
        row = con.execute(f"SELECT {_JOB_COLUMNS} FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return None if row is None else _job(row)

    def list_jobs(
        self, *, limit: int = 50, state: JobState | None = None, reader: bool = False
    ) -> list[JobRecord]:
        """The most recent jobs first, optionally only those in ``state`` (``reader``: see
        :meth:`get_job`)."""
        con = self._reader if reader else self._con
        if state is None:
            rows = con.execute(
                f"SELECT {_JOB_COLUMNS} FROM jobs ORDER BY seq DESC LIMIT ?", (limit,)
            ).fetchall()
        else:
            rows = con.execute(
                f"SELECT {_JOB_COLUMNS} FROM jobs WHERE state = ? ORDER BY seq DESC LIMIT ?",
                (state.value, limit),
            ).fetchall()
        return [_job(r) for r in rows]

    def get_task(self, job_id: str) -> dict[str, Any] | None:
        """The job's task document (robot resolved), or ``None``."""
        text = self.get_task_text(job_id)
        return None if text is None else dict(json.loads(text))

    def get_task_text(self, job_id: str) -> str | None:
        """The job's task document as JSON text, or ``None``."""
        row = self._con.execute("SELECT task FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return None if row is None else str(row["task"])

    def count_jobs(self, state: JobState, *, reader: bool = False) -> int:
        """Number of jobs in ``state`` (``reader``: see :meth:`get_job`)."""
        con = self._reader if reader else self._con
        row = con.execute("SELECT COUNT(*) FROM jobs WHERE state = ?", (state.value,))
        return int(row.fetchone()[0])

    def count_queued(self, *, max_points: int | None = None) -> int:
        """Number of queued jobs (of at most ``max_points`` points)."""
        if max_points is None:
            return self.count_jobs(JobState.QUEUED)
        row = self._con.execute(
            "SELECT COUNT(*) FROM jobs WHERE state = 'queued' AND n_points <= ?", (max_points,)
        )
        return int(row.fetchone()[0])

    def recent_run_time_s(self, n: int = 20) -> float | None:
        """Median wall time of the last ``n`` succeeded runs, s (``None`` before the first)."""
        rows = self._reader.execute(
            "SELECT finished_at - started_at FROM jobs WHERE state = 'succeeded' "
            "AND started_at IS NOT NULL ORDER BY finished_at DESC LIMIT ?",
            (n,),
        ).fetchall()
        times = sorted(float(r[0]) for r in rows if r[0] is not None)
        return times[len(times) // 2] if times else None

    def claim_next(self, *, max_points: int | None = None) -> ClaimedJob | None:
        """Atomically move the oldest queued job to ``running`` (attempt + 1) and return it
        (its id, attempt and points: the task itself is not read).

        ``max_points``: the oldest queued job of at most that many points (a small job).
        """
        size = "" if max_points is None else " AND n_points <= ?"
        size_args: tuple[int, ...] = () if max_points is None else (max_points,)
        # A read first: an idle manager polling the queue should not take the write lock.
        queued = self._con.execute(
            f"SELECT 1 FROM jobs WHERE state = 'queued'{size} LIMIT 1", size_args
        )
        if queued.fetchone() is None:
            return None
        now = time.time()
        with self._write() as con:
            row = con.execute(
                "UPDATE jobs SET state = 'running', attempt = attempt + 1, stage = NULL, "
                "pid = NULL, waiting = NULL, fraction = 0, eta_s = NULL, started_at = ?, "
                "updated_at = ? "
                "WHERE seq = (SELECT seq FROM jobs WHERE state = 'queued'"
                f"{size} ORDER BY seq LIMIT 1) AND state = 'queued' "
                "RETURNING id, attempt, n_points",
                (now, now, *size_args),
            ).fetchone()
        if row is None:
            return None
        return ClaimedJob(row["id"], int(row["attempt"]), int(row["n_points"]))

    def _move(
        self,
        con: sqlite3.Connection,
        job_id: str,
        new: JobState,
        *,
        attempt: int | None = None,
        sets: str = "",
        args: Sequence[Any] = (),
        sources: Sequence[JobState] | None = None,
        final: bool = False,
    ) -> bool:
        """One guarded state change inside a transaction; True when it applied."""
        allowed = JobState.sources(new)
        sources = allowed if sources is None else [s for s in sources if s in allowed]
        fence = " AND attempt = ?" if attempt is not None else ""
        now = time.time()
        cols = "state = ?, updated_at = ?" + (", finished_at = ?" if final else "")
        vals: list[Any] = [new.value, now] + ([now] if final else [])
        sql = (
            f"UPDATE jobs SET {cols}{', ' + sets if sets else ''} "
            f"WHERE id = ? AND state IN ({_states(sources)}){fence}"
        )
        params = [*vals, *args, job_id, *([attempt] if attempt is not None else [])]
        return con.execute(sql, params).rowcount == 1

    def finish(
        self,
        job_id: str,
        attempt: int,
        result_json: str,
        *,
        before_commit: Callable[[], None] | None = None,
    ) -> bool:
        """Store the result document and mark the run ``succeeded`` (fenced), in one transaction.

        ``before_commit`` runs inside the transaction, after both writes (a test hook: a process
        killed there must leave the job ``running`` and no result).
        """
        with self._write() as con:
            if not self._move(
                con,
                job_id,
                JobState.SUCCEEDED,
                attempt=attempt,
                sets="stage = 'done', fraction = 1, eta_s = 0",
                final=True,
            ):
                return False
            con.execute(
                "INSERT OR REPLACE INTO results (job_id, doc, plot) VALUES (?, ?, NULL)",
                (job_id, result_json),
            )
            if before_commit is not None:
                before_commit()
        return True

    def fail(self, job_id: str, attempt: int, error: Mapping[str, Any]) -> bool:
        """Mark a run ``failed`` with a structured error (fenced; non-finite numbers in it are
        stored as their names, see :func:`json_safe`)."""
        with self._write() as con:
            return self._move(
                con,
                job_id,
                JobState.FAILED,
                attempt=attempt,
                sets="error = ?",
                args=(json.dumps(json_safe(dict(error)), allow_nan=False),),
                final=True,
            )

    def mark_cancelled(self, job_id: str, attempt: int) -> bool:
        """Mark a run ``cancelled`` (fenced: the job must be running with ``attempt``)."""
        with self._write() as con:
            return self._move(
                con,
                job_id,
                JobState.CANCELLED,
                attempt=attempt,
                sources=(JobState.RUNNING,),
                final=True,
            )

    def request_cancel(self, job_id: str) -> JobRecord | None:
        """Cancel a job: a queued one at once, a running one by flagging it for its process.

        Returns the job afterwards (``None`` if unknown). Final jobs are left as they are.
        """
        with self._write() as con:
            row = con.execute("SELECT state FROM jobs WHERE id = ?", (job_id,)).fetchone()
            if row is None:
                return None
            state = JobState(row["state"])
            if state is JobState.QUEUED:
                self._move(con, job_id, JobState.CANCELLED, sources=(JobState.QUEUED,), final=True)
            elif state is JobState.RUNNING:
                con.execute(
                    "UPDATE jobs SET cancel_requested = 1, updated_at = ? "
                    "WHERE id = ? AND state = 'running'",
                    (time.time(), job_id),
                )
        return self.get_job(job_id)

    def requeue(self, job_id: str, attempt: int) -> bool:
        """Put a running job back in the queue (its next run resumes from the stored pairs).

        A job whose cancel was requested is cancelled instead. True when the job was requeued.
        """
        with self._write() as con:
            if con.execute(
                "UPDATE jobs SET state = 'cancelled', updated_at = ?1, finished_at = ?1 "
                "WHERE id = ?2 AND attempt = ?3 AND state = 'running' AND cancel_requested = 1",
                (time.time(), job_id, attempt),
            ).rowcount:
                return False
            return self._move(
                con, job_id, JobState.QUEUED, attempt=attempt, sets="stage = NULL, pid = NULL"
            )

    def requeue_running(self) -> list[str]:
        """Requeue every job left ``running`` (at start-up: their server is gone).

        Jobs whose cancel was requested are cancelled instead. Returns the requeued ids.
        """
        now = time.time()
        with self._write() as con:
            con.execute(
                "UPDATE jobs SET state = 'cancelled', updated_at = ?1, finished_at = ?1 "
                "WHERE state = 'running' AND cancel_requested = 1",
                (now,),
            )
            rows = con.execute(
                "UPDATE jobs SET state = 'queued', stage = NULL, pid = NULL, updated_at = ? "
                "WHERE state = 'running' RETURNING id",
                (now,),
            ).fetchall()
        return [r["id"] for r in rows]

    def running_jobs(self) -> list[JobRecord]:
        """Jobs in ``running``, oldest first."""
        rows = self._con.execute(
            f"SELECT {_JOB_COLUMNS} FROM jobs WHERE state = 'running' ORDER BY seq"
        ).fetchall()
        return [_job(r) for r in rows]

    # ---------------------------------------------------------------------------- a run's writes

    def set_pid(self, job_id: str, attempt: int, pid: int | None) -> bool:
        """Record the process of a run (fenced)."""
        return self._update_run(job_id, attempt, "pid = ?", (pid,))

    def set_stage(self, job_id: str, attempt: int, stage: str) -> bool:
        """Record the stage a run entered (fenced); False when the run was given up on."""
        return self._update_run(job_id, attempt, "stage = ?", (stage,))

    def set_progress(self, job_id: str, attempt: int, done: int, total: int) -> bool:
        """Record the fill's progress (fenced); False when the run was given up on."""
        return self._update_run(job_id, attempt, "pairs_done = ?, pairs_total = ?", (done, total))

    def set_plan_progress(
        self, job_id: str, attempt: int, fraction: float, eta_s: float | None
    ) -> bool:
        """Record the plan's progress (:class:`planner.PlanProgress`: the fraction of the whole
        plan, never decreasing, and the time left in s; fenced)."""
        return self._update_run(job_id, attempt, "fraction = ?, eta_s = ?", (fraction, eta_s))

    def set_waiting(self, reason: str | None) -> None:
        """Say what the queued jobs wait for (the job manager's view: a warm-up, a free planning
        process); written only where it changed."""
        with self._write() as con:
            con.execute(
                "UPDATE jobs SET waiting = ? WHERE state = 'queued' AND waiting IS NOT ?",
                (reason, reason),
            )

    def _update_run(self, job_id: str, attempt: int, sets: str, args: Sequence[Any]) -> bool:
        with self._write() as con:
            cur = con.execute(
                f"UPDATE jobs SET {sets}, updated_at = ? "
                "WHERE id = ? AND attempt = ? AND state = 'running'",
                (*args, time.time(), job_id, attempt),
            )
            return cur.rowcount == 1

    def run_should_stop(self, job_id: str, attempt: int) -> bool:
        """True when a run should stop: cancel requested, or the job is no longer this run's."""
        row = self._con.execute(
            "SELECT state, attempt, cancel_requested FROM jobs WHERE id = ?", (job_id,)
        ).fetchone()
        return (
            row is None
            or row["state"] != JobState.RUNNING.value
            or int(row["attempt"]) != attempt
            or bool(row["cancel_requested"])
        )

    # ---------------------------------------------------------------------------- results

    def get_result(self, job_id: str) -> str | None:
        """The result document of a succeeded job, as JSON text, or ``None``."""
        row = self._con.execute("SELECT doc FROM results WHERE job_id = ?", (job_id,)).fetchone()
        return None if row is None else str(row["doc"])

    def get_plot(self, job_id: str) -> bytes | None:
        """The cached plan picture (PNG), or ``None``."""
        row = self._con.execute("SELECT plot FROM results WHERE job_id = ?", (job_id,)).fetchone()
        return None if row is None or row["plot"] is None else bytes(row["plot"])

    def set_plot(self, job_id: str, png: bytes) -> None:
        """Cache the plan picture of a succeeded job."""
        with self._write() as con:
            con.execute("UPDATE results SET plot = ? WHERE job_id = ?", (png, job_id))

    # ---------------------------------------------------------------------------- pairs

    def get_pairs(self, keys: Sequence[str]) -> dict[str, str]:
        """Stored outcome JSON by pair key, for the keys that are stored."""
        out: dict[str, str] = {}
        con = self._con
        for k in range(0, len(keys), _IN_CHUNK):
            chunk = list(keys[k : k + _IN_CHUNK])
            marks = ", ".join("?" * len(chunk))
            rows = con.execute(
                f"SELECT key, outcome FROM pairs WHERE key IN ({marks})", chunk
            ).fetchall()
            out.update((r["key"], r["outcome"]) for r in rows)
        return out

    def put_pair(self, key: str, outcome_json: str) -> None:
        """Store one pair outcome (the first one stored under a key stays)."""
        with self._write() as con:
            con.execute(
                "INSERT OR IGNORE INTO pairs (key, outcome, created_at) VALUES (?, ?, ?)",
                (key, outcome_json, time.time()),
            )

    def count_pairs(self) -> int:
        """Number of stored pair outcomes."""
        return int(self._con.execute("SELECT COUNT(*) FROM pairs").fetchone()[0])


class SqlitePairStore:
    """:class:`planner.PairStore` on a :class:`JobStore`'s ``pairs`` table.

    ``found`` and ``stored`` count the outcomes it served and the ones it was given.
    """

    def __init__(self, store: JobStore) -> None:
        self.store = store
        self.found = 0
        self.stored = 0

    def get_many(self, keys: Sequence[str]) -> Mapping[str, PairOutcome]:
        """The stored outcomes among ``keys``."""
        raw = self.store.get_pairs(keys)
        self.found += len(raw)
        return {k: PairOutcome.from_dict(json.loads(v)) for k, v in raw.items()}

    def put(self, key: str, outcome: PairOutcome) -> None:
        """Store one outcome (idempotent)."""
        self.store.put_pair(key, json.dumps(outcome.as_dict(), allow_nan=False))
        self.stored += 1


def _robot(row: sqlite3.Row) -> RobotRecord:
    return RobotRecord(
        id=row["id"],
        name=row["name"],
        urdf=row["urdf"],
        options=dict(json.loads(row["options"])),
        summary=dict(json.loads(row["summary"])),
        created_at=float(row["created_at"]),
        bundle=None if row["bundle"] is None else dict(json.loads(row["bundle"])),
    )


def read_mesh_data(path: str | Path, mesh_id: str) -> bytes | None:
    """A stored mesh's bytes read through a short read-only connection to the store's file
    (for the helper processes, which hold no :class:`JobStore`), or ``None``."""
    con = sqlite3.connect(f"{Path(path).resolve().as_uri()}?mode=ro", uri=True, timeout=5.0)
    try:
        row = con.execute("SELECT data FROM meshes WHERE id = ?", (mesh_id,)).fetchone()
    finally:
        con.close()
    return None if row is None else bytes(row[0])


def _mesh(row: sqlite3.Row) -> MeshRecord:
    return MeshRecord(
        id=row["id"],
        name=row["name"],
        format=row["format"],
        bytes=int(row["bytes"]),
        triangles=int(row["triangles"]),
        vertices=int(row["vertices"]),
        bounds=[list(map(float, c)) for c in json.loads(row["bounds"])],
        created_at=float(row["created_at"]),
    )


def _job(row: Sequence[Any]) -> JobRecord:
    """A job from a row of ``_JOB_COLUMNS``, read by position (the hot read path: a status poll
    reads one row, a listing up to 500, and lookups by name cost more than the rest)."""
    (
        jid, seq, state, stage, done, total, attempt, cancel, error, name,
        n_points, robot_id, robot_name, created, started, finished, updated, pid,
        fraction, eta, waiting,
    ) = row  # fmt: skip
    return JobRecord(
        id=jid,
        seq=int(seq),
        state=JobState(state),
        stage=stage,
        pairs_done=int(done),
        pairs_total=int(total),
        attempt=int(attempt),
        cancel_requested=bool(cancel),
        error=json_safe(json.loads(error)) if error else None,
        name=name,
        n_points=int(n_points),
        robot_id=robot_id,
        robot_name=robot_name,
        created_at=float(created),
        started_at=_opt_float(started),
        finished_at=_opt_float(finished),
        updated_at=float(updated),
        pid=None if pid is None else int(pid),
        fraction=float(fraction),
        eta_s=_opt_float(eta),
        waiting=waiting,
    )


def _opt_float(x: Any) -> float | None:
    return None if x is None else float(x)


def dumps_result(doc: Mapping[str, Any]) -> str:
    """JSON text of a result document; non-finite numbers (if any slipped in) become null."""
    try:
        return json.dumps(doc, allow_nan=False, separators=(",", ":"))
    except ValueError:
        return json.dumps(_finite(doc), allow_nan=False, separators=(",", ":"))


def _finite(x: Any) -> Any:
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, Mapping):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    return x
