"""Files a task document names for its cell, read relative to the task file's folder.

:func:`read_text_file` reads a small XML text file (the robot's SRDF, ``robot.srdf_file``): a path
relative to ``base_dir`` or absolute, at most 8 MB, UTF-8; every problem is a
:class:`~planner.exceptions.TaskError` naming the field and the file. (Mesh files are read by
:mod:`planner.cell.meshes`.)
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from planner.exceptions import TaskError

__all__ = ["read_text_file"]


def read_text_file(
    path: Any, base_dir: str | os.PathLike[str] | None, where: str, what: str
) -> str:
    """The text of a small XML file named by the task (the SRDF), relative to ``base_dir``."""
    if not isinstance(path, str) or not path.strip():
        raise TaskError(
            f"{where} must be the path of a file, got {path!r}"[:200],
            field=where,
            value=repr(path)[:80],
        )
    full = Path(path) if Path(path).is_absolute() or base_dir is None else Path(base_dir) / path
    try:
        if full.stat().st_size > 8 * 1024 * 1024:
            raise TaskError(f"{where}: {what} file {str(full)!r} is larger than 8 MB", field=where,
                            value=path)  # fmt: skip
        return full.read_text("utf-8")
    except (OSError, ValueError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise TaskError(
            f"{where}: cannot read the {what} file {os.path.abspath(full)!r}: {reason}",
            field=where,
            value=path,
        ) from None
