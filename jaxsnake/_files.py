"""Atomic file writes: a file appears complete under its name or not at all.

Each write goes to a temporary file in the same folder (same filesystem), is flushed and
fsynced, and is then renamed into place with `os.replace`, which is atomic on POSIX and
Windows. An interrupted write leaves the previous file (or none), never a truncated one.
"""

import os
import tempfile
from pathlib import Path


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write `data` to `path` through a temporary sibling and `os.replace`.

    **Raises:** `OSError` if the folder is missing or not writable (the temporary file is
    removed)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def atomic_write_text(path, text: str, encoding: str = "utf-8") -> Path:
    """`atomic_write_bytes` of `text` encoded with `encoding`."""
    return atomic_write_bytes(path, text.encode(encoding))
