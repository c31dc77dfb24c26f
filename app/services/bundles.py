"""Robot mesh bundles: the archive of the package folders a URDF's ``package://`` paths name.

``POST /v1/robots`` takes, beside the URDF, ``mesh_bundle``: a zip or a gzipped tar archive,
base64 in the JSON body, whose top folders are the packages (``package://ur_description/
meshes/base.stl`` is the archive's ``ur_description/meshes/base.stl``). :func:`unpack_bundle`
checks it and extracts its STL and OBJ files (the collision mesh formats the planner reads;
other files, visual meshes among them, are skipped) into a content-addressed folder of the
data directory, ``bundles/<sha256>/``; the planner then loads the robot's collision geometry
with ``package_dirs`` pointing there. Nothing of an archive is trusted:

* its size (the body's bound), entry count (``CYCLETIME_MAX_BUNDLE_FILES``), total extracted
  size (``CYCLETIME_MAX_BUNDLE_UNPACKED_BYTES``), each file's size
  (``CYCLETIME_MAX_MESH_BYTES``) and the ratio of extracted to archive size
  (``CYCLETIME_MAX_BUNDLE_RATIO``, an archive bomb) are bounded, on the sizes the archive
  declares and again on the bytes actually decompressed, which are counted as they come;
* an entry whose path is absolute, has a ``..`` part, a drive or a NUL, or repeats another is
  refused (zip slip), as is any entry that is not a regular file or a folder (symbolic and
  hard links, devices, FIFOs) and an encrypted zip entry;
* a truncated or garbage archive, a bad CRC, a base64 that does not decode: refused.

Every refusal is a :class:`BundleError` (422, 413 for a size bound) naming ``mesh_bundle``, the
entry (``file``) and the reason. Whether the files are what the URDF needs is checked next, by
the planner's own loader in a helper process (:func:`app.services.offload.inspect_bundle`).
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import io
import os
import re
import secrets
import shutil
import stat
import tarfile
import zipfile
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import IO, Any

from app.core.config import Settings
from app.core.errors import ServiceError

__all__ = [
    "BUNDLE_FIELD",
    "MESH_SUFFIXES",
    "Bundle",
    "BundleError",
    "decode_bundle",
    "unpack_bundle",
]

BUNDLE_FIELD = "mesh_bundle"
"""The request field of a bundle."""
MESH_SUFFIXES = (".stl", ".obj")
"""Files of a bundle that are extracted (any case)."""
_CHUNK = 1024 * 1024
_DRIVE = re.compile(r"^[A-Za-z]:")


class BundleError(ServiceError):
    """A mesh bundle that is refused (``field`` ``mesh_bundle``; ``file`` the entry)."""


@dataclass(frozen=True, slots=True)
class Bundle:
    """An extracted bundle.

    Attributes
    ----------
    id
        SHA-256 of its files (their paths and contents): the name of its folder.
    path
        The folder (``Settings.bundles_dir / id``).
    files
        The extracted files' paths, relative, sorted.
    bytes
        Their total size.
    skipped
        Files of the archive that are not STL or OBJ (not extracted), at most 100 listed.
    created
        False when the same files were stored before (the folder is shared).
    """

    id: str
    path: Path
    files: tuple[str, ...]
    bytes: int
    skipped: tuple[str, ...]
    created: bool

    def describe(self) -> dict[str, Any]:
        """What a stored robot keeps of its bundle (``RobotRecord.bundle``)."""
        return {"id": self.id, "files": list(self.files), "bytes": self.bytes}


def decode_bundle(text: str) -> bytes:
    """The archive bytes of a base64 ``mesh_bundle`` (whitespace allowed).

    Raises
    ------
    BundleError
        It is not base64, or it is empty.
    """
    try:
        data = base64.b64decode("".join(text.split()), validate=True)
    except (binascii.Error, ValueError) as exc:
        raise BundleError(
            f"{BUNDLE_FIELD} must be a zip or tar.gz archive in base64: {exc}",
            field=BUNDLE_FIELD,
        ) from None
    if not data:
        raise BundleError(f"{BUNDLE_FIELD} is empty", field=BUNDLE_FIELD)
    return data


def _fail(
    message: str, entry: str | None = None, *, status: int = 422, **extra: Any
) -> BundleError:
    where = f"{BUNDLE_FIELD}: " + (f"entry {entry[:200]!r} " if entry is not None else "")
    about: dict[str, Any] = dict(extra)
    if entry is not None:
        about["file"] = entry[:200]
    return BundleError(where + message, field=BUNDLE_FIELD, status=status, **about)


def _safe_path(name: str) -> PurePosixPath:
    """The relative path of an entry, or a :class:`BundleError` (zip slip)."""
    if "\x00" in name:
        raise _fail("has a NUL in its name", name.replace("\x00", "\\0"))
    norm = name.replace("\\", "/")
    if norm.startswith("/") or _DRIVE.match(norm):
        raise _fail("has an absolute path: entries must be relative to the bundle", name)
    parts = [p for p in norm.split("/") if p not in ("", ".")]
    if ".." in parts:
        raise _fail("has a '..' part: entries must stay inside the bundle", name)
    if not parts:
        raise _fail("has an empty path", name)
    return PurePosixPath(*parts)


@dataclass(slots=True)
class _Entry:
    name: str
    path: PurePosixPath
    size: int  # declared
    is_dir: bool


class _Limits:
    """The bounds of one archive, and the bytes decompressed so far."""

    def __init__(self, settings: Settings, archive_bytes: int) -> None:
        self.max_files = settings.max_bundle_files
        self.max_file = settings.max_mesh_bytes
        self.max_ratio = settings.max_bundle_ratio
        self.max_total = min(
            settings.max_bundle_unpacked_bytes, int(settings.max_bundle_ratio * archive_bytes)
        )
        self.archive_bytes = archive_bytes
        self.total = 0
        self.declared = 0

    def entries(self, n: int) -> None:
        if n > self.max_files:
            raise _fail(
                f"has {n} entries or more, more than this service's bound of {self.max_files} "
                "(CYCLETIME_MAX_BUNDLE_FILES)",
                status=413,
                value=n,
            )

    def declare(self, entry: _Entry) -> None:
        if entry.size > self.max_file:
            raise _fail(
                f"declares {entry.size} bytes, more than this service's bound of a mesh file, "
                f"{self.max_file} (CYCLETIME_MAX_MESH_BYTES)",
                entry.name,
                status=413,
                value=entry.size,
            )
        self.declared += entry.size
        self._check(self.declared, "declares")

    def count(self, n: int, entry: str | None) -> None:
        self.total += n
        self._check(self.total, "expands to", entry)

    def _check(self, total: int, verb: str, entry: str | None = None) -> None:
        if total > self.max_total:
            if total > int(self.max_ratio * self.archive_bytes):
                why = (
                    f"more than {self.max_ratio:g} times its {self.archive_bytes} bytes "
                    "(CYCLETIME_MAX_BUNDLE_RATIO): an archive bomb?"
                )
            else:
                why = (
                    f"more than this service's bound of {self.max_total} "
                    "(CYCLETIME_MAX_BUNDLE_UNPACKED_BYTES)"
                )
            raise _fail(f"{verb} {total} bytes or more, {why}", entry, status=413, value=total)


def unpack_bundle(data: bytes, settings: Settings) -> Bundle:
    """Check a bundle archive and extract its mesh files into ``settings.bundles_dir``.

    Raises
    ------
    BundleError
        See the module docstring.
    """
    limits = _Limits(settings, len(data))
    root = settings.bundles_dir
    root.mkdir(parents=True, exist_ok=True)
    tmp = root / f".tmp-{secrets.token_hex(8)}"
    tmp.mkdir()
    try:
        files, skipped = _extract(data, tmp, limits)
        digest = hashlib.sha256()
        total = 0
        for rel in files:
            digest.update(rel.encode("utf-8") + b"\x00")
            with open(tmp / rel, "rb") as f:
                digest.update(hashlib.file_digest(f, "sha256").digest())
            total += (tmp / rel).stat().st_size
        bid = digest.hexdigest()
        final = root / bid
        created = not final.exists()
        if created:
            try:
                os.rename(tmp, final)
            except OSError:  # stored meanwhile by another request: the same files
                created = False
        return Bundle(bid, final, tuple(files), total, tuple(skipped[:100]), created)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def _extract(data: bytes, dest: Path, limits: _Limits) -> tuple[list[str], list[str]]:
    if data[:4] in (b"PK\x03\x04", b"PK\x05\x06"):
        return _extract_zip(data, dest, limits)
    if data[:2] == b"\x1f\x8b":
        return _extract_tar(data, dest, limits)
    raise _fail(
        "is neither a zip nor a gzipped tar archive (it starts with "
        f"{data[:8].hex()}; a zip starts with 504b0304, a .tar.gz with 1f8b)"
    )


def _wanted(path: PurePosixPath) -> bool:
    return path.suffix.lower() in MESH_SUFFIXES


class _Seen:
    """Paths already in the bundle (a repeat, or a file where a folder is, is refused)."""

    def __init__(self) -> None:
        self.files: set[PurePosixPath] = set()
        self.dirs: set[PurePosixPath] = set()

    def add(self, entry: _Entry) -> None:
        p = entry.path
        if p in self.files or (not entry.is_dir and p in self.dirs):
            raise _fail("repeats another entry's path", entry.name)
        for parent in p.parents:
            if parent in self.files:
                raise _fail(f"lies under {str(parent)!r}, which is a file", entry.name)
        if entry.is_dir:
            self.dirs.add(p)
        else:
            self.files.add(p)
        self.dirs.update(p.parents)


def _write(src: IO[bytes], entry: _Entry, dest: Path, limits: _Limits) -> None:
    target = dest.joinpath(*entry.path.parts)
    target.parent.mkdir(parents=True, exist_ok=True)
    written = 0
    with open(target, "xb") as out:
        while chunk := src.read(_CHUNK):
            written += len(chunk)
            if written > limits.max_file:
                raise _fail(
                    f"expands past this service's bound of a mesh file, {limits.max_file} "
                    "bytes (CYCLETIME_MAX_MESH_BYTES)",
                    entry.name,
                    status=413,
                )
            limits.count(len(chunk), entry.name)
            out.write(chunk)


def _extract_zip(data: bytes, dest: Path, limits: _Limits) -> tuple[list[str], list[str]]:
    try:
        archive = zipfile.ZipFile(io.BytesIO(data))
        infos = archive.infolist()
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, OSError, EOFError) as exc:
        raise _fail(f"is not a readable zip archive: {exc}") from None
    limits.entries(len(infos))
    entries: list[tuple[zipfile.ZipInfo, _Entry]] = []
    seen = _Seen()
    for info in infos:
        entry = _Entry(info.filename, _safe_path(info.filename), info.file_size, info.is_dir())
        kind_bits = stat.S_IFMT(info.external_attr >> 16) if info.create_system == 3 else 0
        if kind_bits not in (0, stat.S_IFREG, stat.S_IFDIR):  # Unix modes: links, devices
            kind = "a symbolic link" if kind_bits == stat.S_IFLNK else "not a regular file"
            raise _fail(f"is {kind}: a bundle holds files and folders only", info.filename)
        if info.flag_bits & 0x1:
            raise _fail("is encrypted", info.filename)
        seen.add(entry)
        limits.declare(entry)
        entries.append((info, entry))
    files: list[str] = []
    skipped: list[str] = []
    for info, entry in entries:
        if entry.is_dir:
            continue
        if not _wanted(entry.path):
            skipped.append(str(entry.path))
            continue
        try:
            with archive.open(info) as src:
                _write(src, entry, dest, limits)
        except BundleError:
            raise
        except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError,
                NotImplementedError, RuntimeError) as exc:  # fmt: skip
            raise _fail(f"cannot be extracted: {exc}", info.filename) from None
        files.append(str(entry.path))
    return sorted(files), skipped


class _CountingReader(io.RawIOBase):
    """The decompressed stream of a .tar.gz, refused once more than the bound has come out
    (a tar's headers and skipped files count too)."""

    def __init__(self, src: IO[bytes], limits: _Limits) -> None:
        self.src, self.limits = src, limits

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        chunk = self.src.read(len(buffer))
        self.limits.count(len(chunk), None)
        buffer[: len(chunk)] = chunk
        return len(chunk)


def _members(stream: tarfile.TarFile) -> Iterator[tarfile.TarInfo]:
    while True:
        member = stream.next()
        if member is None:
            return
        yield member


def _extract_tar(data: bytes, dest: Path, limits: _Limits) -> tuple[list[str], list[str]]:
    import gzip

    reader = _CountingReader(gzip.GzipFile(fileobj=io.BytesIO(data)), limits)  # type: ignore[arg-type]
    files: list[str] = []
    skipped: list[str] = []
    seen = _Seen()
    n = 0
    try:
        with tarfile.open(fileobj=reader, mode="r|") as stream:
            for member in _members(stream):
                n += 1
                limits.entries(n)
                entry = _Entry(member.name, _safe_path(member.name), member.size, member.isdir())
                if not (member.isreg() or member.isdir()):
                    kind = (
                        "a symbolic link"
                        if member.issym()
                        else "a hard link"
                        if member.islnk()
                        else "a device or FIFO"
                        if member.isdev()
                        else "not a regular file"
                    )
                    raise _fail(f"is {kind}: a bundle holds files and folders only", member.name)
                seen.add(entry)
                limits.declare(entry)
                if entry.is_dir:
                    continue
                if not _wanted(entry.path):
                    skipped.append(str(entry.path))
                    continue
                src = stream.extractfile(member)
                assert src is not None  # a regular file
                _write(src, entry, dest, limits)
                files.append(str(entry.path))
    except BundleError:
        raise
    except (tarfile.TarError, zlib.error, EOFError, OSError, ValueError) as exc:
        raise _fail(f"is not a readable tar.gz archive: {exc}") from None
    return sorted(files), skipped
