"""Tests of the settings: environment variables, defaults and their validation."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from app.core.config import Settings, get_settings
from planner import default_workers


@pytest.fixture
def env(monkeypatch: pytest.MonkeyPatch) -> pytest.MonkeyPatch:
    """No CYCLETIME_* variables from the outside; set them with env.setenv."""
    import os

    for key in list(os.environ):
        if key.startswith("CYCLETIME_"):
            monkeypatch.delenv(key)
    return monkeypatch


def test_defaults(env: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """Defaults: ./cycletime-data (absolute), one worker per core, no key, the issue's limits."""
    env.chdir(tmp_path)
    s = Settings()
    assert s.data_dir == tmp_path.resolve() / "cycletime-data"
    assert s.db_path == s.data_dir / "cycletime.sqlite3"
    assert s.workers == default_workers()
    assert s.api_key is None and s.executor == "local"
    assert (s.max_points, s.max_urdf_bytes) == (500, 2_000_000)
    assert s.max_body_bytes == 16 * 1024 * 1024 and s.job_time_limit_s == 3600.0
    assert s.event_loop == "asyncio"


def test_environment(env: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """CYCLETIME_* variables set the fields; empty ones count as unset."""
    env.setenv("CYCLETIME_DATA_DIR", str(tmp_path / "d"))
    env.setenv("CYCLETIME_WORKERS", "3")
    env.setenv("CYCLETIME_API_KEY", "s3cret-key")
    env.setenv("CYCLETIME_MAX_POINTS", "20")
    env.setenv("CYCLETIME_JOB_TIME_LIMIT_S", "12.5")
    env.setenv("CYCLETIME_LOG_LEVEL", "debug")
    env.setenv("CYCLETIME_MAX_GENERATIONS", "")
    env.setenv("CYCLETIME_EVENT_LOOP", "uvloop")
    s = Settings()
    assert s.event_loop == "uvloop"
    assert s.data_dir == tmp_path / "d" and s.workers == 3 and s.max_points == 20
    assert s.api_key is not None and s.api_key.get_secret_value() == "s3cret-key"
    assert "s3cret" not in repr(s)
    assert s.job_time_limit_s == 12.5 and s.log_level == "DEBUG"
    assert s.max_generations == 100_000


@pytest.mark.parametrize(
    ("var", "value", "message"),
    [
        ("CYCLETIME_WORKERS", "0", "greater than or equal to 1"),
        ("CYCLETIME_API_KEY", "short", "at least 8"),
        ("CYCLETIME_EXECUTOR", "127.0.0.1:8786", "a Dask scheduler address"),
        ("CYCLETIME_EXECUTOR", "threads", "must be 'local'"),
        ("CYCLETIME_LOG_LEVEL", "chatty", "CYCLETIME_LOG_LEVEL must be one of"),
        ("CYCLETIME_JOB_TIME_LIMIT_S", "0", "greater than 0"),
        ("CYCLETIME_EVENT_LOOP", "trio", "'asyncio' or 'uvloop'"),
    ],
)
def test_bad_values(env: pytest.MonkeyPatch, var: str, value: str, message: str) -> None:
    """Bad values fail at start-up with a message naming the problem."""
    env.setenv(var, value)
    with pytest.raises(ValidationError, match=message):
        Settings()


def test_get_settings_is_cached(env: pytest.MonkeyPatch) -> None:
    """get_settings reads the environment once per process."""
    get_settings.cache_clear()
    try:
        assert get_settings() is get_settings()
    finally:
        get_settings.cache_clear()
