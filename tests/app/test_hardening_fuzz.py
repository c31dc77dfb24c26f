"""Schemathesis against a real server's ``/openapi.json``: no 5xx, no response off its schema.

Every operation of the served schema is fuzzed with schema-valid (positive) and schema-invalid
(negative) requests, a bounded number of each (``MAX_EXAMPLES``, derandomized so that CI runs the
same cases every time). Path parameters are random most of the time (404s), and otherwise real
ids: a succeeded job (stored with a planned result, so that result, legs and plot are served),
a queued one, the built-in robot and a stored one, a stored mesh. The queue is paused: nothing
is planned.

Checks: no server error, status codes, content types, headers and bodies as documented, and
schema-invalid requests refused with a 4xx. Not checked: that every schema-valid request is
accepted, since the service validates beyond the schema (a URDF must be XML, a robot exactly
one of builtin/urdf/id, a point within reach...) and says so with a documented 422.

``pytest-schemathesis``'s lazy ``from_fixture`` loader does not run on this pytest, so each
operation's strategy is driven by Hypothesis inside one test (``APIOperation.as_strategy``).
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Iterator
from typing import Any

import httpx
import hypothesis
import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from schemathesis import GenerationMode
from schemathesis.specs.openapi.checks import positive_data_acceptance

from app.schemas.planning import EXAMPLE_TASK, EXAMPLE_URDF
from tests.app._hardening import Server, inject_succeeded
from tests.app._meshes import binary_stl

KEY = "fuzz-secret-key"
MAX_EXAMPLES = 60


@pytest.fixture(scope="module")
def fuzzed(
    tmp_path_factory: pytest.TempPathFactory,
    example_task: dict[str, Any],
    example_result: dict[str, Any],
) -> Iterator[tuple[Server, dict[str, list[Any]]]]:
    """The server (API key, paused queue) and real ids for the path parameters."""
    root = tmp_path_factory.mktemp("fuzz")
    server = Server(
        root / "data",
        root / "server.log",
        CYCLETIME_API_KEY=KEY,
        CYCLETIME_CONCURRENT_JOBS="0",
        CYCLETIME_LOG_LEVEL="WARNING",
    ).start()
    try:
        done = inject_succeeded(server, example_task, example_result, name="four holes")
        with httpx.Client(base_url=server.url, headers={"X-API-Key": KEY}, timeout=60) as c:
            queued = c.post("/v1/jobs", json=EXAMPLE_TASK).json()["id"]
            robot = c.post("/v1/robots", json={"urdf": EXAMPLE_URDF}).json()["id"]
            mesh = c.post(
                "/v1/meshes", content=binary_stl(), headers={"content-type": "model/stl"}
            ).json()["mesh_id"]
        yield (
            server,
            {
                "job_id": [done, queued],
                "robot_id": ["builtin:arm3", robot],
                "mesh_id": [mesh, mesh],
                "k": [0, 1],
            },
        )
    finally:
        server.stop()


def _strategy(op: Any, mode: GenerationMode, ids: dict[str, list[Any]]) -> Any:
    """The operation's cases; in positive mode also with real ids in its path."""
    base = op.as_strategy(generation_mode=mode)
    names = {p.name for p in op.path_parameters}
    if mode is not GenerationMode.POSITIVE or not names:
        return base
    real = [
        op.as_strategy(
            generation_mode=mode,
            path_parameters={n: ids[n][i % len(ids[n])] for n in names},
        )
        for i in range(2)
    ]
    return st.one_of(base, *real)


@pytest.mark.slow  # a heavy service test: .ci/run runs it in its slow step
def test_fuzz_every_operation(
    fuzzed: tuple[Server, dict[str, list[Any]]], capsys: pytest.CaptureFixture[str]
) -> None:
    """Positive and negative cases of every operation pass schemathesis' response checks."""
    server, ids = fuzzed
    schema = schemathesis.openapi.from_url(f"{server.url}/openapi.json")
    # The key is sent with every request (the access tests cover requests without it); extra
    # query parameters are ignored by design, not refused.
    schema.config.generation.update(allow_extra_parameters=False, with_security_parameters=False)
    failures: list[str] = []
    counts: list[str] = []
    statuses: dict[int, int] = {}
    t_start = time.perf_counter()
    operations = [res.ok() for res in schema.get_all_operations()]
    assert len(operations) == 21, [op.label for op in operations]
    for op in operations:
        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
            n = 0

            @given(case=_strategy(op, mode, ids))
            @settings(
                max_examples=MAX_EXAMPLES,
                deadline=None,
                derandomize=True,
                database=None,
                suppress_health_check=list(HealthCheck),
            )
            def run(case: Any) -> None:
                nonlocal n
                n += 1
                response = case.call_and_validate(
                    base_url=server.url,
                    headers={"X-API-Key": KEY},
                    excluded_checks=[positive_data_acceptance],
                    timeout=60,
                )
                statuses[response.status_code] = statuses.get(response.status_code, 0) + 1

            try:
                run()
            except hypothesis.errors.Unsatisfiable:
                pass  # nothing to negate (no parameters, no body)
            except BaseException as exc:
                text = "".join(traceback.format_exception_only(exc))
                failures.append(f"{op.label} ({mode.value}):\n{text[:4000]}")
            counts.append(f"{op.label} {mode.value} {n}")
    elapsed = time.perf_counter() - t_start
    with capsys.disabled():
        print(
            f"\nfuzzing: {sum(statuses.values())} requests in {elapsed:.0f} s, statuses "
            + ", ".join(f"{k}: {v}" for k, v in sorted(statuses.items()))
        )
    assert not failures, "\n\n".join(failures)
    assert not any(code >= 500 for code in statuses)
    assert statuses.get(200, 0) > 50  # the real ids reached the routes
    log = server.log_path.read_text()
    assert "Traceback" not in log, log[-4000:]
