"""An artifact's commit, as each backend does it: the files first, the manifest (made from their checksums) last,
so an artifact exists at once or not at all. ``ObjectStore.commit`` is the generic way (S3: clear leftovers, upload,
manifest last); ``LocalStore.commit`` stages the whole folder and renames it into place."""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from storage.atomic import read_chunks

MANIFEST = "manifest.json"
FileEntries = dict[str, dict[str, Any]]


@dataclass(frozen=True)
class PendingArtifact:
    """What a store commits under ``prefix``: ``files`` (name -> a local file or bytes), then the manifest that
    ``manifest`` makes from their entries (``{"size", "sha256"}`` per name): the manifest and its text."""

    name: str  # "stage/digest", for errors
    prefix: str
    files: Mapping[str, Path | bytes]
    manifest: Callable[[FileEntries], tuple[dict[str, Any], bytes]]


def chunks_of(item: Path | bytes) -> Iterable[bytes]:
    return [item] if isinstance(item, bytes) else read_chunks(item)


class Hashing:
    """Counts and hashes the chunks that pass through it."""

    def __init__(self, chunks: Iterable[bytes]) -> None:
        self._chunks = chunks
        self._sha = hashlib.sha256()
        self._size = 0

    def __iter__(self) -> Iterator[bytes]:
        for chunk in self._chunks:
            self._sha.update(chunk)
            self._size += len(chunk)
            yield chunk

    def entry(self) -> dict[str, Any]:
        return {"size": self._size, "sha256": self._sha.hexdigest()}


def file_entry(chunks: Iterable[bytes]) -> dict[str, Any]:
    """`{"size", "sha256"}` of a stream of bytes."""
    hashing = Hashing(chunks)
    for _ in hashing:
        pass
    return hashing.entry()
