"""Reading back the URScript programs (planner.outputs.export): an independent parser for the tests.

It knows only the subset the exporter writes: a ``def`` whose helper ``sp(q)`` calls
``servoj(q, 0, 0, t, lookahead_time, gain)``, one ``movej`` to the start, ``sp([...])`` calls,
counted loops ``i = 0`` / ``while i < N:`` / ``sp([...])`` / ``i = i + 1`` / ``end``, and
``stopj``. Anything else in the program body is an error, so a change of the format breaks the
tests instead of being skipped over.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["UrProgram", "parse_urscript"]

_NUM = r"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?"
_VEC = rf"\[\s*{_NUM}(?:\s*,\s*{_NUM})*\s*\]"


@dataclass(frozen=True)
class UrProgram:
    """A parsed program: the servoj options, the movej target and every set-point in order."""

    period_s: float
    lookahead_time_s: float
    gain: float
    start: npt.NDArray[np.float64]  # (6,) movej target, rad
    setpoints: npt.NDArray[np.float64]  # (N, 6) one row per servoj period, rad
    comments: list[str]


def _vec(text: str) -> npt.NDArray[np.float64]:
    return np.array([float(x) for x in text.strip()[1:-1].split(",")], dtype=np.float64)


def parse_urscript(text: str) -> UrProgram:
    """Parse a program of :meth:`planner.CycleSetpoints.urscript`; AssertionError if malformed."""
    lines = [ln.strip() for ln in text.splitlines()]
    comments = [ln[1:].strip() for ln in lines if ln.startswith("#")]
    body = [ln for ln in lines if ln and not ln.startswith("#")]
    assert body[0] == "def cycletime_cycle():", body[0]
    assert body[1] == "def sp(q):", body[1]
    m = re.fullmatch(rf"servoj\(q, 0, 0, ({_NUM}), ({_NUM}), ({_NUM})\)", body[2])
    assert m, body[2]
    period, lookahead, gain = (float(g) for g in m.groups())
    assert body[3] == "end"
    m = re.fullmatch(rf"movej\(({_VEC}), a={_NUM}, v={_NUM}\)", body[4])
    assert m, body[4]
    start = _vec(m.group(1))
    assert body[-2:] == ["end", "cycletime_cycle()"], body[-2:]
    assert re.fullmatch(rf"stopj\({_NUM}\)", body[-3]), body[-3]
    rows: list[npt.NDArray[np.float64]] = []
    k = 5
    stop = len(body) - 3
    while k < stop:
        ln = body[k]
        m = re.fullmatch(rf"sp\(({_VEC})\)", ln)
        if m:
            rows.append(_vec(m.group(1)))
            k += 1
            continue
        assert ln == "i = 0", f"line {k}: {ln!r}"
        m = re.fullmatch(r"while i < (\d+):", body[k + 1])
        assert m, body[k + 1]
        inner = re.fullmatch(rf"sp\(({_VEC})\)", body[k + 2])
        assert inner and body[k + 3] == "i = i + 1" and body[k + 4] == "end", body[k : k + 5]
        rows += [_vec(inner.group(1))] * int(m.group(1))
        k += 5
    return UrProgram(period, lookahead, gain, start, np.array(rows), comments)
