"""The local-directory backend (the embedded default): one file per object under a root folder."""

import errno
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

from storage.atomic import atomic_path, read_chunks, sweep_strays, temp_name, write_chunks
from storage.commit import MANIFEST, Hashing, PendingArtifact, chunks_of
from storage.errors import ArtifactExistsError, ObjectNotFoundError, StorageError
from storage.keys import TEMP_MARKER, validate_key
from storage.paths import check_writable
from storage.store import ObjectStore


class LocalStore(ObjectStore):
    """Objects as files under `root` (created on the first write). Writes are atomic (temporary file + rename)."""

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self._root = Path(root).expanduser().absolute()
        if self._root.exists() and not self._root.is_dir():
            raise StorageError(f"local store {self._root} is a file, not a folder: give a folder (new or existing)")

    def check(self, *, write: bool = False) -> None:
        """With `write`, refuse a root that could not be created or written (creates nothing)."""
        if write:
            check_writable(self._root, folder=True, what="to the local store")

    @property
    def root(self) -> Path:
        return self._root

    @property
    def url(self) -> str:
        return self._root.as_uri()

    def path(self, key: str) -> Path:
        """The local file that holds `key` (validated, always inside the root)."""
        return self._root.joinpath(*validate_key(key).split("/"))

    def commit(self, pending: PendingArtifact) -> dict:
        """Stage the artifact's folder under a hidden temporary name next to its place, then rename it into place:
        the whole file set appears at once. A folder there without a manifest (a killed writer) is replaced."""
        target = self.path(pending.prefix)
        if (target / MANIFEST).is_file():
            raise ArtifactExistsError(f"artifact {pending.name} already exists in {self.url}")
        sweep_strays(target.parent)  # what a killed commit of this stage left
        staging = target.parent / temp_name()
        staging.mkdir(parents=True)
        try:
            entries = {}
            for name, item in pending.files.items():
                hashing = Hashing(chunks_of(item))
                write_chunks(staging.joinpath(*name.split("/")), iter(hashing))
                entries[name] = hashing.entry()
            manifest, text = pending.manifest(entries)
            write_chunks(staging / MANIFEST, [text])
            _rename_into_place(staging, target, pending.name)
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)
            raise
        return manifest

    def _put_bytes(self, key: str, data: bytes) -> None:
        self._write(key, [data])

    def _put_file(self, key: str, source: Path) -> None:
        self._write(key, read_chunks(source))

    def _write(self, key: str, chunks: Iterator[bytes] | list[bytes]) -> None:
        dest = self.path(key)
        try:
            write_chunks(dest, chunks)
        except (NotADirectoryError, IsADirectoryError, FileExistsError) as exc:
            clash = "a folder and an object would share a name"
            raise StorageError(f"cannot store '{key}' in {self.url}: {clash}") from exc

    def _get_bytes(self, key: str) -> bytes:
        try:
            return self._existing(key).read_bytes()
        except (FileNotFoundError, IsADirectoryError):
            raise self._missing(key) from None

    def _get_file(self, key: str, dest: Path) -> None:
        source = self._existing(key)
        with atomic_path(dest) as tmp:
            shutil.copyfile(source, tmp)

    def _iter_bytes(self, key: str, chunk_bytes: int) -> Iterator[bytes]:
        return read_chunks(self._existing(key), chunk_bytes)

    def _exists(self, key: str) -> bool:
        return self.path(key).is_file()

    def _size(self, key: str) -> int:
        return self._existing(key).stat().st_size

    def _list(self, prefix: str) -> list[str]:
        top = self.path(prefix) if prefix else self._root
        keys: list[str] = []
        for folder, dirs, files in os.walk(top):
            dirs[:] = [d for d in dirs if not d.startswith(TEMP_MARKER)]
            rel = Path(folder).relative_to(self._root).as_posix()
            for name in files:
                if not name.startswith(TEMP_MARKER):
                    keys.append(name if rel == "." else f"{rel}/{name}")
        return keys

    def _delete(self, key: str) -> None:
        path = self.path(key)
        if path.is_file():
            path.unlink(missing_ok=True)

    def _delete_prefix(self, prefix: str) -> None:
        folder = self.path(prefix)
        if folder.is_dir():
            shutil.rmtree(folder)

    def _existing(self, key: str) -> Path:
        path = self.path(key)
        if not path.is_file():
            raise self._missing(key)
        return path

    def _missing(self, key: str) -> ObjectNotFoundError:
        return ObjectNotFoundError(f"no object '{key}' in {self.url}")


def _rename_into_place(staging: Path, target: Path, name: str) -> None:
    try:
        os.rename(staging, target)  # replaces a missing or empty folder atomically
        return
    except OSError as exc:
        if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
            raise
    if (target / MANIFEST).is_file():
        raise ArtifactExistsError(f"artifact {name} was completed by another writer")
    shutil.rmtree(target)  # an incomplete folder: files without a manifest
    os.rename(staging, target)
