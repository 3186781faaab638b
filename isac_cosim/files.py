"""Files the project writes and fingerprints (bottom layer: imports nothing from ``isac_cosim``).

* :func:`sha256_of`: the SHA-256 of a file (the input hashes of a run's or a training run's manifest);
* :func:`write_atomic`: write a file under a temporary name beside it and rename it into place (atomic on POSIX),
  so a process killed at any moment leaves the old file or the new one, never a torn one.
"""

from __future__ import annotations

import hashlib
import os
import secrets
from collections.abc import Callable
from pathlib import Path

CHUNK_BYTES = 1 << 20
"""Read size of :func:`sha256_of` [bytes]."""


def sha256_of(path: Path | str) -> str:
    """Hex SHA-256 of the file at ``path``, read in chunks of :data:`CHUNK_BYTES`."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(CHUNK_BYTES), b""):
            h.update(chunk)
    return h.hexdigest()


def write_atomic(path: Path, write: Callable[[Path], object]) -> None:
    """Call ``write(tmp)`` to write the file at a temporary path beside ``path``, then rename it to ``path``; the
    temporary file is removed if ``write`` fails (or the process is interrupted). Creates the parent folder."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


__all__ = ["CHUNK_BYTES", "sha256_of", "write_atomic"]
