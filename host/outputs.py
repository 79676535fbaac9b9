"""Output files written whole or not at all.

Every file swarm-emu writes for its user (metrics.json, recordings, figures, tables) and for
itself (the plate-mode cache) is written to a temporary file beside its final name and renamed
over it only when complete: a reader never sees half a file, an interrupted run leaves no
half-written result, and the previous version survives a failed write.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO


def current_umask() -> int:
    """The process's file mode creation mask (read by setting it and putting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def whole_file_path(path: Path) -> Iterator[Path]:
    """A temporary path beside ``path``, renamed to ``path`` when the block ends without an
    exception, removed otherwise (for writers that take a file name)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        # mkstemp makes the file private (0600); an output gets the mode a plain open() gives.
        os.chmod(tmp, 0o666 & ~current_umask())
        yield Path(tmp)
        os.replace(tmp, path)
        tmp = ""
    finally:
        if tmp:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


@contextlib.contextmanager
def whole_file(path: Path, mode: str = "w") -> Iterator[IO]:
    """An open file whose content replaces ``path`` when the block ends without an exception."""
    with whole_file_path(path) as tmp, open(tmp, mode) as handle:  # noqa: SIM117
        yield handle


def check_output_dir(path: Path, what: str) -> None:
    """Refuse, before any work is done, a directory that cannot receive outputs: an existing
    file, a path below a file, or a directory that cannot be written. Raises ValueError."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{what} {path} is a file, not a directory")
    _check_can_be_made(path, path, what)


def check_output_file(path: Path, what: str) -> None:
    """Refuse, before any work is done, a file that cannot be written: a directory, a path below
    a file, a directory that cannot be written. Raises ValueError."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{what} {path} is a directory")
    _check_can_be_made(path, path.parent if str(path.parent) else Path("."), what)


def _check_can_be_made(path: Path, start: Path, what: str) -> None:
    """``path`` (``start`` and what lies below it) can be made: the nearest existing directory
    above ``start`` is a writable directory, not a file."""
    parent = start
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ValueError(f"{what} {path} lies below the file {parent}")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{what} {path}: {parent} is not writable")
