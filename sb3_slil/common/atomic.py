"""Atomic file writes: a killed save must never leave a truncated file where a good one was.

SB3's own saves are not atomic (a killed save leaves a truncated zip), so every file the package writes — flows,
models, results — goes to a temporary file in the same folder and is moved into place with one ``os.replace``.
"""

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
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{suffix}", dir=path.parent)
    except OSError as exc:
        raise _naming(exc, path) from None
    os.close(fd)
    tmp = Path(tmp_name)
    umask = os.umask(0)
    os.umask(umask)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600 files; give the permissions a plain open() would
        os.replace(tmp, path)
    except OSError as exc:
        if exc.filename in (str(tmp), tmp) or exc.filename2 in (str(tmp), tmp):
            raise _naming(exc, path) from None
        raise
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def _naming(exc: OSError, path: Path) -> OSError:
    """The same kind of error, naming the file the caller asked for rather than our temporary one (which the
    caller never heard of and which is gone by the time they read the message)."""
    return type(exc)(exc.errno, exc.strerror or str(exc), str(path))


def write_text_atomic(path: PathLike, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def copy_atomic(source: PathLike, destination: PathLike) -> None:
    """Copy a file so that ``destination`` is either the old file or the whole new one."""
    import shutil

    with atomic_path(destination) as tmp:
        shutil.copyfile(source, tmp)
