"""Files written whole or not at all: a temporary file beside the target, given the user's
umask, renamed into place only when its writer succeeds; and the leftovers a killed writer
can leave."""
from __future__ import annotations

import os
import re
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator


def current_umask() -> int:
    """The process's umask (read by setting it and putting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def new_temporary(path: str | os.PathLike) -> Path:
    """A new empty file beside `path`, '.STEM.XXXXXXXX.SUFFIX' (leftover_temporaries finds
    it), with the user's umask; OSError named by `path` where it cannot be made."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise OSError(f"{folder}: output folder does not exist")
    try:
        handle, temporary = tempfile.mkstemp(prefix=temporary_prefix(path),
                                             suffix=temporary_suffix(path), dir=folder)
    except OSError as error:  # read-only, full, not ours: named by the file the user asked for
        raise OSError(error.errno, error.strerror, str(path)) from None
    os.close(handle)
    os.chmod(temporary, 0o666 & ~current_umask())  # mkstemp's 0600 would survive the rename
    return Path(temporary)


@contextmanager
def atomic_write(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path next to `path`; rename it into place only if the block succeeds."""
    temporary = new_temporary(path)
    try:
        yield temporary
        os.replace(temporary, path)
    except OSError as error:  # e.g. the disk filled up while writing
        raise OSError(error.errno, error.strerror, str(path)) from None
    finally:
        if os.path.exists(temporary):
            os.remove(temporary)


def temporary_prefix(path: Path) -> str:
    return f".{path.stem}."


def temporary_suffix(path: Path) -> str:
    return path.suffix or ".tmp"


# What tempfile.mkstemp puts between the prefix and the suffix: 8 of a-z, 0-9 and "_".
MKSTEMP_RANDOM = "[a-z0-9_]{8}"


def leftover_temporaries(path: str | os.PathLike) -> list[Path]:
    """Temporary files of `path` that a killed writer left (a process killed by SIGKILL
    runs no cleanup): atomic_write's '.STEM.XXXXXXXX.SUFFIX' beside it, and nothing else
    (a user's own '.STEM.notes' is not ours)."""
    path = Path(path)
    if not path.parent.is_dir():
        return []
    name = re.compile(re.escape(temporary_prefix(path)) + MKSTEMP_RANDOM
                      + re.escape(temporary_suffix(path)))
    return sorted(p for p in path.parent.glob(temporary_prefix(path) + "*")
                  if name.fullmatch(p.name) and p.is_file())


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write bytes to `path`, atomically."""
    with atomic_write(path) as temporary:
        Path(temporary).write_bytes(data)
