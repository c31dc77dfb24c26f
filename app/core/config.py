"""Service settings, read from ``CYCLETIME_*`` environment variables (pydantic-settings).

Every attribute below is one variable: ``data_dir`` is ``CYCLETIME_DATA_DIR``, ``max_points`` is
``CYCLETIME_MAX_POINTS`` and so on. Empty variables count as unset. :func:`get_settings` reads
them once per process.
"""

from __future__ import annotations

import logging
import re
from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from planner import MAX_MESH_BYTES, MAX_MESH_TRIANGLES, default_workers

__all__ = ["Settings", "get_settings"]

_LOG_LEVELS = ("CRITICAL", "ERROR", "WARNING", "INFO", "DEBUG")
_DASK_ADDRESS = re.compile(r"^(tcp|tls|ucx|inproc)://\S+$")


class Settings(BaseSettings):
    """The service's configuration (see the module docstring for the variable names)."""

    model_config = SettingsConfigDict(
        env_prefix="CYCLETIME_",
        env_ignore_empty=True,
        extra="ignore",
        use_attribute_docstrings=True,
        validate_default=True,
    )

    data_dir: Path = Path("cycletime-data")
    """Directory of the job store (``cycletime.sqlite3``); created if missing."""
    workers: int = Field(default_factory=default_workers, ge=1, le=1024)
    """Pair worker processes per running job (default: the cores available)."""
    concurrent_jobs: int = Field(default=1, ge=0, le=64)
    """Jobs of any size that run at the same time, oldest first: one warm planning process
    each (with ``workers`` pair processes of its own); 0 pauses the queue."""
    small_job_lane: bool = True
    """Keep one more warm planning process (pairs in itself) for small jobs: it takes the oldest
    small job while every other planning process runs a large one, or while two or more small
    jobs wait."""
    small_job_points: int = Field(default=12, ge=1, le=100_000)
    """Jobs of at most this many points are small (see ``small_job_lane``)."""
    max_queued_jobs: int = Field(default=1000, ge=1, le=1_000_000)
    """Most jobs waiting in the queue; past it ``POST /v1/jobs`` answers 429 with Retry-After."""
    runner_max_jobs: int = Field(default=200, ge=1, le=1_000_000)
    """Jobs a warm planning process runs before it is replaced by a fresh one."""
    runner_max_rss_mb: int = Field(default=1200, ge=50, le=1_000_000)
    """Resident memory of a planning process and its pair processes, MB, above which it is
    replaced by a fresh one once its job has ended."""
    event_loop: Literal["asyncio", "uvloop"] = "asyncio"
    """The event loop of ``cycletime serve``. ``asyncio`` by default: with 200 connections
    polling a status with no think time, uvloop served a few reads per connection very late
    (p99 1.59 s, max 2.95 s at 6,184 requests/s), the standard loop did not (p99 56 ms, max
    74 ms at 6,394 requests/s; README, "Speed of reads"). A server started some other way
    (``uvicorn --factory app.main:create_app``) chooses its loop itself."""
    api_key: SecretStr | None = None
    """When set, every ``/v1`` route requires it in the ``X-API-Key`` header."""
    executor: str = "local"
    """Where pair computations run: ``local`` (a process pool per job) or the address of a Dask
    scheduler (``tcp://host:8786``), whose workers then run them."""

    max_points: int = Field(default=500, ge=1, le=100_000)
    """Most task points per job."""
    max_urdf_bytes: int = Field(default=2_000_000, ge=1_000, le=8 * 1024 * 1024)
    """Largest URDF text accepted, bytes."""
    max_body_bytes: int = Field(default=16 * 1024 * 1024, ge=1_024)
    """Largest request body accepted, bytes (a JSON body; a robot's base64 mesh bundle
    included). A mesh upload, ``POST /v1/meshes``, has its own bound, ``max_mesh_bytes``."""
    max_mesh_bytes: int = Field(default=MAX_MESH_BYTES, ge=84, le=1024 * 1024 * 1024)
    """Largest mesh accepted, bytes: the body of ``POST /v1/meshes`` and every file of a
    robot's mesh bundle (default: the planner's bound, 50 MB)."""
    max_mesh_triangles: int = Field(default=MAX_MESH_TRIANGLES, ge=1, le=100_000_000)
    """Most triangles of one mesh (an upload, a file of a mesh bundle)."""
    max_bundle_files: int = Field(default=1_000, ge=1, le=1_000_000)
    """Most entries (files and folders) in a robot's mesh bundle archive."""
    max_bundle_unpacked_bytes: int = Field(default=200 * 1024 * 1024, ge=1_024)
    """Largest total size of a mesh bundle's extracted files, bytes."""
    max_bundle_ratio: float = Field(default=200.0, ge=1.0, le=1_000_000.0)
    """Largest ratio of a mesh bundle's extracted size to its archive's size (an archive
    bomb expands far beyond it; STL meshes compress 2-10 times)."""
    job_time_limit_s: float = Field(default=3600.0, gt=0.0)
    """Wall-clock limit of one run of a job, s; a job over it is stopped and fails."""
    job_nice: int = Field(default=10, ge=0, le=19)
    """Scheduling niceness added to job processes and their pair workers, so that the API
    answers promptly while they use every core (0: same priority as the server)."""
    job_max_attempts: int = Field(default=2, ge=1, le=10)
    """Runs of a job whose process crashed before it is failed (restarts do not count)."""

    max_evaluations: int = Field(default=20_000, ge=1)
    """Bound of ``options.transfer.max_evaluations``."""
    max_intervals: int = Field(default=5_000, ge=8)
    """Bound of ``options.transfer.search_intervals`` and ``.timing.n_intervals``."""
    max_generations: int = Field(default=100_000, ge=0)
    """Bound of ``options.sequencer.generations``."""
    max_population: int = Field(default=1_000, ge=2)
    """Bound of ``options.sequencer.population_size``."""
    max_ils_iterations: int = Field(default=10_000, ge=0)
    """Bound of ``options.sequencer.ils_iterations``."""
    max_sequencer_runtime_s: float = Field(default=600.0, gt=0.0)
    """Bound of an explicit ``options.sequencer.max_runtime_s``, s (null, the default, is no
    wall cap: the generation counts bound the sequencer)."""
    max_ik_seeds: int = Field(default=1_000, ge=1)
    """Bound of ``options.ik.n_seeds``."""
    max_ik_iterations: int = Field(default=10_000, ge=1)
    """Bound of ``options.ik.max_iterations``."""
    max_trajectory_samples: int = Field(default=200_000, ge=2)
    """Most samples of one leg trajectory served (duration / dt + 1)."""

    helper_processes: int = Field(default=2, ge=1, le=16)
    """Processes that load robots, re-time legs and draw plots for requests."""
    helper_timeout_s: float = Field(default=120.0, gt=0.0)
    """Time limit of one such request, s."""
    progress_interval_s: float = Field(default=0.2, ge=0.0, le=60.0)
    """Least time between two progress writes of a running job, s."""
    log_level: str = "INFO"
    """Level of the service's log (CRITICAL, ERROR, WARNING, INFO, DEBUG)."""

    @field_validator("data_dir")
    @classmethod
    def _absolute(cls, v: Path) -> Path:
        return v.expanduser().resolve()

    @field_validator("api_key")
    @classmethod
    def _usable_key(cls, v: SecretStr | None) -> SecretStr | None:
        if v is not None and (not v.get_secret_value().strip() or len(v.get_secret_value()) < 8):
            raise ValueError("CYCLETIME_API_KEY must have at least 8 non-blank characters")
        return v

    @field_validator("executor")
    @classmethod
    def _known_executor(cls, v: str) -> str:
        v = v.strip()
        if v == "local":
            return v
        if _DASK_ADDRESS.match(v):
            return v
        raise ValueError(
            "CYCLETIME_EXECUTOR must be 'local' or a Dask scheduler address "
            f"(tcp://host:8786), got {v!r}"
        )

    @field_validator("log_level")
    @classmethod
    def _level(cls, v: str) -> str:
        level = v.strip().upper()
        if level not in _LOG_LEVELS:
            raise ValueError(f"CYCLETIME_LOG_LEVEL must be one of {', '.join(_LOG_LEVELS)}")
        return level

    @property
    def db_path(self) -> Path:
        """The SQLite file of the job store."""
        return self.data_dir / "cycletime.sqlite3"

    @property
    def bundles_dir(self) -> Path:
        """The folder of the robots' extracted mesh bundles, one content-addressed folder
        each (``bundles/<sha256>/``)."""
        return self.data_dir / "bundles"

    @property
    def log_level_number(self) -> int:
        """:attr:`log_level` as a :mod:`logging` level."""
        return int(getattr(logging, self.log_level))


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The settings of this process, read from the environment once."""
    return Settings()
