"""Tests of the job state machine."""

from __future__ import annotations

import pytest

from app.jobs.models import InvalidTransitionError, JobState

Q, R, S, F, C = (
    JobState.QUEUED,
    JobState.RUNNING,
    JobState.SUCCEEDED,
    JobState.FAILED,
    JobState.CANCELLED,
)


def test_allowed_transitions() -> None:
    """queued -> running/cancelled; running -> any end or back to queued; ends are final."""
    allowed = {(a, b) for a in JobState for b in JobState if a.can_become(b)}
    assert allowed == {(Q, R), (Q, C), (R, S), (R, F), (R, C), (R, Q)}
    assert [s for s in JobState if s.is_final] == [S, F, C]


def test_check_raises_on_forbidden_moves() -> None:
    """check returns the new state or raises naming both states."""
    assert Q.check(R) is R
    with pytest.raises(InvalidTransitionError, match="a succeeded job cannot become running"):
        S.check(R)


def test_sources() -> None:
    """The states a job may come from, per target state."""
    assert JobState.sources(C) == (Q, R)
    assert JobState.sources(Q) == (R,)
    assert JobState.sources(S) == (R,)


def test_values_are_the_api_strings() -> None:
    """States serialize as their lowercase names."""
    assert [s.value for s in JobState] == ["queued", "running", "succeeded", "failed", "cancelled"]
    assert JobState("running") is R
