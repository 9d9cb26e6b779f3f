"""Atomic local writes: write a temporary file in the destination's folder, then `os.replace` it into place.

Readers see the old file or the new one, never a half-written one; a crash leaves only a temporary file whose name
starts with `TEMP_MARKER`, which the local store's listing skips.
"""

import os
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from storage.keys import TEMP_MARKER


def temp_name() -> str:
    """A fresh temporary file or folder name (hidden, reserved, unique)."""
    return f"{TEMP_MARKER}{uuid.uuid4().hex}"


@contextmanager
def atomic_path(dest: Path) -> Iterator[Path]:
    """Yield a temporary path next to `dest`; on success move it onto `dest`, on an exception remove it."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.parent / temp_name()
    try:
        yield tmp
        os.replace(tmp, dest)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_chunks(dest: Path, chunks: Iterator[bytes] | list[bytes]) -> None:
    """Write `chunks` to `dest` atomically and durably (fsync before the rename)."""
    with atomic_path(dest) as tmp:
        # os.open with 0o666 lets the umask decide the final mode (mkstemp would leave 0o600).
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        with os.fdopen(fd, "wb") as f:
            for chunk in chunks:
                f.write(chunk)
            f.flush()
            os.fsync(f.fileno())


def read_chunks(path: Path, chunk_bytes: int = 1 << 20) -> Iterator[bytes]:
    """Yield the bytes of a local file in chunks."""
    with open(path, "rb") as f:
        while chunk := f.read(chunk_bytes):
            yield chunk
