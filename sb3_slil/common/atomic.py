"""Atomic file writes: a killed save must never leave a truncated file where a good one was (DESIGN §5)."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Iterator, Union

PathLike = Union[str, os.PathLike]


@contextlib.contextmanager
def atomic_path(path: PathLike, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path in the same folder; on success it replaces ``path`` in one ``os.replace``.

    :param suffix: kept on the temporary name, for writers that insist on an extension (numpy adds ``.npz``,
        SB3 adds ``.zip`` when it is missing).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{suffix}", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    umask = os.umask(0)
    os.umask(umask)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600 files; give the permissions a plain open() would
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def write_text_atomic(path: PathLike, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def copy_atomic(source: PathLike, destination: PathLike) -> None:
    """Copy a file so that ``destination`` is either the old file or the whole new one."""
    import shutil

    with atomic_path(destination) as tmp:
        shutil.copyfile(source, tmp)
