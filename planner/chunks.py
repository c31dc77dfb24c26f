"""Work split into chunks over an executor, a chunk whose worker fails done here.

The stages that hand a large task's independent items to the plan's workers (the IK of its
position points, the straight lines of its axis points, the timing of its legs) share this:
chunks of consecutive items, a few per worker, and a chunk that fails on its worker for any
other reason than the ``keep`` errors of the work itself (a dead or broken worker) computed in
this process instead, so that the results stay the same.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:
    import concurrent.futures as cf

__all__ = ["executor_workers", "map_chunks"]

logger = logging.getLogger(__name__)

C = TypeVar("C")
R = TypeVar("R")


def executor_workers(executor: cf.Executor, default: int = 2) -> int:
    """How many workers ``executor`` runs at once (``default`` for an unknown kind)."""
    n = getattr(executor, "_max_workers", None)
    return n if isinstance(n, int) and n > 0 else default


def map_chunks(
    executor: cf.Executor,
    remote: Callable[..., Sequence[R]],
    chunks: Sequence[C],
    *args: Any,
    local: Callable[[C], Sequence[R]] | None = None,
    payload: Callable[[C], Any] | None = None,
    keep: tuple[type[BaseException], ...] = (),
    what: Callable[[C], str] = lambda _: "a chunk",
) -> list[list[R]]:
    """``remote(*args, payload(chunk))`` of every chunk on ``executor`` (``payload`` default:
    the chunk itself), one list per chunk, in order.

    A chunk whose worker raises anything but ``keep`` is computed here by ``local(chunk)``
    (default the same ``remote`` call), with a warning naming ``what(chunk)``.
    """
    send: Callable[[C], Any] = payload or (lambda chunk: chunk)
    futures = [executor.submit(remote, *args, send(chunk)) for chunk in chunks]
    out: list[list[R]] = []
    for chunk, fut in zip(chunks, futures, strict=True):
        try:
            out.append(list(fut.result()))
        except keep:
            raise
        except Exception as exc:  # a broken worker: this chunk here
            logger.warning("%s on a worker failed (%s): computed here", what(chunk), exc)
            out.append(list(remote(*args, send(chunk)) if local is None else local(chunk)))
    return out
