"""Atomic file writes (a temporary file in the same folder, then os.replace), the check of an
output path before any work, and a file's sha256 (``file_sha256``).

Every failure to write (a read-only folder, a full disk, a path under a file) is an
``OutputError``: one line naming the path and the reason, never a traceback.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from pathlib import Path

from .errors import OutputError


def _cannot_write(path: str | Path, err: OSError) -> OutputError:
    if isinstance(err, OutputError):
        return err
    reason = err.strerror or str(err) or type(err).__name__
    return OutputError(f"{path}: cannot write it ({reason})")


@dataclass(frozen=True)
class OutputKind:
    """What a command writes, and how to recognise an existing file of that kind: a run may
    replace an earlier output of its own kind, never another file (an episode file, a scene)."""

    name: str
    """e.g. "a results file"."""
    recognises: Callable[[Path], bool]
    """True for an existing file of this kind (reads at most what it needs)."""


def check_output_path(
    path: str | Path, *, folder: bool = False, replaces: OutputKind | None = None
) -> None:
    """Refuse at once an output that could not be written at the end: an existing folder where a
    file is wanted (or a file where a folder is wanted, ``folder=True``), a path below a file,
    or a folder this process may not write in; with ``replaces``, also an existing file that is
    not of that kind (it would be lost). Creates nothing."""
    path = Path(path)
    if path.is_dir() and not folder:
        raise OutputError(f"{path}: is a folder; name a file to write")
    if replaces is not None and path.is_file() and not replaces.recognises(path):
        raise OutputError(
            f"{path}: exists and is not {replaces.name}; writing there would replace it. "
            "Choose another output (or remove the file first)"
        )
    if path.exists() and folder and not path.is_dir():
        raise OutputError(f"{path}: exists and is a file; name a folder to write")
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        if parent.is_symlink():  # a dangling link: mkdir would fail below it
            raise OutputError(f"{path}: {parent} is a broken symbolic link")
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"{path}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(
            f"{path}: the folder {parent} is not writable (read-only or not "
            "yours); choose another output"
        )


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically.
    An OSError while writing (ENOSPC, EROFS, EACCES, ...) becomes an OutputError."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as err:
        raise _cannot_write(path, err) from None
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; finished files get the usual mode
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException as err:
        with suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(err, OSError):
            raise _cannot_write(path, err) from None
        raise


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(data)


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def file_sha256(path: str | Path) -> str:
    """Hex sha256 digest of the file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
