"""Atomic local writes: write a temporary file in the destination's folder, then `os.replace` it into place.

Readers see the old file or the new one, never a half-written one; a crash leaves only a temporary file whose name
starts with `TEMP_MARKER`, which the local store's listing skips. A temporary name carries its writer's process id,
so a later write into the same folder removes what a killed writer left there (`sweep_strays`).
"""

import os
import shutil
import tempfile
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from storage.keys import TEMP_MARKER


def temp_name() -> str:
    """A fresh temporary file or folder name (hidden, reserved, unique): ``TEMP_MARKER<pid>-<uuid>``."""
    return f"{TEMP_MARKER}{os.getpid()}-{uuid.uuid4().hex}"


def process_alive(pid: int) -> bool:
    """Whether a process of this machine with that pid runs (another user's counts as running)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def is_stray(name: str) -> bool:
    """Whether ``name`` is a temporary file or folder whose writer (on this machine) is gone: an interrupted write.
    A temporary name without a process id (an older layout) counts as stray."""
    if not name.startswith(TEMP_MARKER):
        return False
    pid, dash, _ = name[len(TEMP_MARKER):].partition("-")
    return not (dash and pid.isdigit() and process_alive(int(pid)))


def sweep_strays(folder: Path) -> list[Path]:
    """Remove the strays (`is_stray`) directly in ``folder``; returns what was removed."""
    removed = []
    if folder.is_dir():
        for path in folder.iterdir():
            if is_stray(path.name):
                shutil.rmtree(path) if path.is_dir() and not path.is_symlink() else path.unlink(missing_ok=True)
                removed.append(path)
    return removed


@contextmanager
def atomic_path(dest: Path) -> Iterator[Path]:
    """Yield a temporary path next to `dest`; on success move it onto `dest`, on an exception remove it."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    sweep_strays(dest.parent)
    tmp = dest.parent / temp_name()
    try:
        yield tmp
        os.replace(tmp, dest)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextmanager
def scratch_folder() -> Iterator[Path]:
    """A fresh folder in the system's temporary folder, removed afterwards; the strays of killed runs there (a
    release build is twice the release) are removed first (`sweep_strays`)."""
    root = Path(tempfile.gettempdir())
    sweep_strays(root)
    folder = root / temp_name()
    folder.mkdir()
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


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
