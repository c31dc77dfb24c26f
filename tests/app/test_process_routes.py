"""The REST API serves a plan with process moves as the library wrote it: the legs' kinds, the
``process`` section, and every part's trajectory (a joined part with its speed at the
standoff)."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

import planner
from app.jobs.store import JobStore, dumps_result
from app.main import create_app
from app.schemas.planning import PlanResultDoc
from planner.examples import cell_panel_task
from tests.app.conftest import make_settings


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[TestClient, str, Any]]:
    doc = cell_panel_task(3)
    doc["options"] = {
        "sequencer": {"seed": 0, "generations": 20, "no_improvement_generations": 5},
        "ik": {"spin_step_deg": 120.0},
        "transfer": {"polish_evaluations": 0},
    }
    result = planner.plan(doc).as_dict()
    settings = make_settings(tmp_path_factory.mktemp("process"), concurrent_jobs=0)
    app = create_app(settings)
    with TestClient(app) as client:
        store: JobStore = app.state.store
        job = store.create_job(task=doc, n_points=3, name="three holes", robot_name="ur5")
        claimed = store.claim_next()
        assert claimed is not None
        assert store.finish(job.id, claimed.attempt, dumps_result(result))
        yield client, job.id, result


def test_result_document_has_the_kinds(served) -> None:  # type: ignore[no-untyped-def]
    """The served result keeps the kinds and the process section, and the generated result
    model accepts it."""
    client, jid, result = served
    r = client.get(f"/v1/jobs/{jid}/result")
    assert r.status_code == 200
    doc = r.json()
    assert doc == json.loads(json.dumps(result))
    assert [leg["kind"] for leg in doc["legs"]] == ["retract", "transfer", "approach"] * 3
    assert doc["process"]["standoff_m"] == 0.02
    PlanResultDoc.model_validate(doc)


def test_every_part_has_its_trajectory(served) -> None:  # type: ignore[no-untyped-def]
    """GET legs/{k}/trajectory of every leg: its duration, its end configurations (1e-9 rad);
    a joined part moves at its standoff end (|qd| > 0.1 rad/s), a point end is at rest."""
    client, jid, result = served
    assert any(leg.get("joined") is not None for leg in result["legs"])
    for k, leg in enumerate(result["legs"]):
        r = client.get(f"/v1/jobs/{jid}/legs/{k}/trajectory", params={"dt": 0.005})
        assert r.status_code == 200, r.text
        tr = r.json()
        assert math.isclose(tr["t"][-1], leg["duration_s"], rel_tol=1e-12)
        q = np.array(tr["q"])
        np.testing.assert_allclose(q[0], leg["q_from"], atol=1e-9)
        np.testing.assert_allclose(q[-1], leg["q_to"], atol=1e-9)
        qd = np.array(tr["qd"])
        if leg["kind"] == "approach":
            assert np.linalg.norm(qd[-1]) < 1e-9
            if leg.get("joined") is not None:
                assert np.linalg.norm(qd[0]) > 0.1
        if leg["kind"] == "retract":
            assert np.linalg.norm(qd[0]) < 1e-9
            if leg.get("joined") is not None:
                assert np.linalg.norm(qd[-1]) > 0.1


@pytest.mark.parametrize(
    ("process", "field", "meant"),
    [
        ({"standof_m": 0.02}, "options.process.standof_m", "standoff_m"),
        ({"standoff_m": -1.0}, "options.process.standoff_m", None),
        ({"approach_speed_m_s": 0.0}, "options.process.approach_speed_m_s", None),
    ],
)
def test_bad_process_options_are_422_with_the_planners_words(
    served, process: dict[str, Any], field: str, meant: str | None
) -> None:  # type: ignore[no-untyped-def]
    """A bad options.process is a 422 with the planner's own error (field, message, and the
    closest name for an unknown key)."""
    client, _, _ = served
    task = cell_panel_task(3)
    task["options"] = {"process": process}
    r = client.post("/v1/jobs", json=task)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    with pytest.raises(planner.TaskError) as err:
        planner.PlanOptions.from_dict({"process": process})
    assert detail["field"] == field == err.value.field
    assert detail["message"] == err.value.message
    if meant is not None:
        assert f"did you mean {meant!r}?" in detail["message"]
