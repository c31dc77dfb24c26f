"""docker/requirements.lock pins every runtime dependency of pyproject.toml (no container here).

The image installs the lock with ``--no-deps`` and then runs ``pip check``: a dependency added to
pyproject.toml but not to the lock breaks the image build. This catches it in the normal test
run, minutes earlier; regenerate the lock with ``docker/lock.sh``.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[2]


def _lock() -> dict[str, Version]:
    pins: dict[str, Version] = {}
    for line in (ROOT / "docker" / "requirements.lock").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, version = line.partition("==")
            assert version, f"not pinned with ==: {line!r}"
            pins[canonicalize_name(name)] = Version(version)
    return pins


def test_lock_pins_every_runtime_dependency() -> None:
    """Each dependency of the project (for Linux) is pinned in the lock at a version it allows."""
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    pins = _lock()
    env = {"sys_platform": "linux", "platform_system": "Linux", "python_version": "3.11"}
    missing, outside = [], []
    for text in deps:
        req = Requirement(text)
        if req.marker is not None and not req.marker.evaluate(env):
            continue
        pin = pins.get(canonicalize_name(req.name))
        if pin is None:
            missing.append(req.name)
        elif not req.specifier.contains(pin, prereleases=True):
            outside.append(f"{req} (locked {pin})")
    assert not missing and not outside, (
        f"docker/requirements.lock is stale (run docker/lock.sh): missing {missing}, "
        f"outside the range {outside}"
    )
