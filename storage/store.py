"""The object-store interface and `open_store`, which turns a store URL into a backend.

Every public method validates its key or prefix before any I/O, here in the base class, so no backend can forget;
backends implement the underscored methods.
"""

from __future__ import annotations  # the `list` method would shadow the builtin in later annotations

import os
import re
from abc import ABC, abstractmethod
from collections.abc import Iterator
from pathlib import Path

from storage.commit import MANIFEST, PendingArtifact, chunks_of, file_entry
from storage.errors import ArtifactExistsError, StorageError
from storage.keys import validate_key, validate_prefix

ACCEPTED_URLS = "file:///absolute/path, a plain relative or absolute path, or s3://bucket/optional/prefix"

_SCHEME = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]*)://")

BytesLike = bytes | bytearray | memoryview


class ObjectStore(ABC):
    """Objects (bytes) under "/"-separated keys. Missing objects raise `ObjectNotFoundError` naming the key."""

    @property
    @abstractmethod
    def url(self) -> str:
        """Where the store is, as a URL `open_store` accepts; never contains credentials."""

    def put_bytes(self, key: str, data: BytesLike) -> None:
        """Store `data` at `key`, replacing any object there."""
        validate_key(key)
        if not isinstance(data, bytes | bytearray | memoryview):
            raise TypeError(f"put_bytes needs bytes, got {type(data).__name__}")
        self._put_bytes(key, bytes(data))

    def put_file(self, key: str, path: str | os.PathLike[str]) -> None:
        """Store the local file `path` at `key`, replacing any object there."""
        validate_key(key)
        source = Path(path)
        if not source.is_file():
            raise FileNotFoundError(f"cannot store {source} at '{key}': no such local file")
        self._put_file(key, source)

    def get_bytes(self, key: str) -> bytes:
        """The bytes stored at `key`."""
        return self._get_bytes(validate_key(key))

    def get_file(self, key: str, path: str | os.PathLike[str]) -> Path:
        """Download `key` to the local `path` (atomically: a temporary file, then a rename) and return the path."""
        validate_key(key)
        dest = Path(path)
        self._get_file(key, dest)
        return dest

    def iter_bytes(self, key: str, chunk_bytes: int = 1 << 20) -> Iterator[bytes]:
        """The bytes at `key` in chunks, without holding the whole object in memory."""
        return self._iter_bytes(validate_key(key), chunk_bytes)

    def exists(self, key: str) -> bool:
        """Whether an object is stored at `key`."""
        return self._exists(validate_key(key))

    def size(self, key: str) -> int:
        """The size in bytes of the object at `key`."""
        return self._size(validate_key(key))

    def list(self, prefix: str = "") -> list[str]:
        """Every key under the folder `prefix` ("" = the whole store), recursively, sorted."""
        return sorted(self._list(validate_prefix(prefix)))

    def delete(self, key: str) -> None:
        """Remove the object at `key`; a missing object is not an error (deleting is idempotent, as on S3)."""
        self._delete(validate_key(key))

    def delete_prefix(self, prefix: str) -> None:
        """Remove every object under the folder `prefix`. The whole store ("") is refused, as a safety."""
        folder = validate_prefix(prefix)
        if not folder:
            raise StorageError(f"refusing to delete every object in {self.url}: give a non-empty prefix")
        self._delete_prefix(folder)

    def commit(self, pending: PendingArtifact) -> dict:
        """Write an artifact so that it exists only once complete (generic, S3): refuse a complete one, clear the
        leftovers of an interrupted write, upload the files, then the manifest. On a failure every key this call
        may have written is removed again (the manifest first, so the artifact vanishes at once). Returns the
        manifest."""
        entries = {name: file_entry(chunks_of(item)) for name, item in pending.files.items()}
        manifest, text = pending.manifest(entries)
        manifest_key = f"{pending.prefix}/{MANIFEST}"
        if self.exists(manifest_key):
            raise ArtifactExistsError(f"artifact {pending.name} already exists in {self.url}")
        self.delete_prefix(pending.prefix)
        written: list[str] = []
        try:
            for name, item in pending.files.items():
                key = f"{pending.prefix}/{name}"
                written.append(key)  # before the call: a request that fails may still have landed
                if isinstance(item, bytes):
                    self.put_bytes(key, item)
                else:
                    self.put_file(key, item)
            written.insert(0, manifest_key)
            self.put_bytes(manifest_key, text)
        except BaseException:
            for key in written:
                try:
                    self.delete(key)
                except Exception:
                    pass  # best effort: the original error is the one to report
            raise
        return manifest

    @abstractmethod
    def check(self, *, write: bool = False) -> None:
        """Fail now, in one `StorageError` line, if the store cannot be read (or, with `write`, written): called
        before any work so that a bad URL, key or permission is not found out by a stage halfway through."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.url!r})"

    @abstractmethod
    def _put_bytes(self, key: str, data: bytes) -> None: ...

    @abstractmethod
    def _put_file(self, key: str, source: Path) -> None: ...

    @abstractmethod
    def _get_bytes(self, key: str) -> bytes: ...

    @abstractmethod
    def _get_file(self, key: str, dest: Path) -> None: ...

    @abstractmethod
    def _iter_bytes(self, key: str, chunk_bytes: int) -> Iterator[bytes]: ...

    @abstractmethod
    def _exists(self, key: str) -> bool: ...

    @abstractmethod
    def _size(self, key: str) -> int: ...

    @abstractmethod
    def _list(self, prefix: str) -> list[str]: ...

    @abstractmethod
    def _delete(self, key: str) -> None: ...

    @abstractmethod
    def _delete_prefix(self, prefix: str) -> None: ...


def validate_endpoint_url(url: str) -> str:
    """`url` if it is an http(s)://host[:port][/path] endpoint, else `StorageError` naming what is accepted."""
    from urllib.parse import urlsplit

    try:
        parts = urlsplit(url)
        parts.port  # noqa: B018  (a bad port raises here)
    except ValueError:
        parts = None
    if parts is None or parts.scheme not in ("http", "https") or not parts.hostname or "@" in parts.netloc:
        shown = url if "@" not in url else "***"  # never echo credentials
        raise StorageError(f"invalid S3 endpoint URL {shown!r}: expected http(s)://host[:port], e.g. "
                           "http://127.0.0.1:8333")
    return url


def open_store(
    url: str,
    *,
    s3_endpoint_url: str | None = None,
    aws_access_key_id: str | None = None,
    aws_secret_access_key: str | None = None,
    region: str | None = None,
) -> ObjectStore:
    """Open the store at `url`: `file:///abs/path` or a plain path (local folder), or `s3://bucket/prefix`.

    S3 credentials come from the arguments, else from boto3's default chain (AWS_ACCESS_KEY_ID /
    AWS_SECRET_ACCESS_KEY, ~/.aws/credentials, ...); `s3_endpoint_url` selects a non-AWS server such as SeaweedFS.
    """
    if not isinstance(url, str) or not url.strip():
        raise StorageError(f"store URL is empty; accepted forms: {ACCEPTED_URLS}")
    match = _SCHEME.match(url)
    if match is None:
        from storage.local import LocalStore

        return LocalStore(url)
    scheme = match.group(1).lower()
    rest = url[match.end() :]
    authority = rest.split("/", 1)[0]
    if "@" in authority:
        # Do not echo the URL: the part before "@" is credentials.
        raise StorageError(f"store URL {scheme}://***@... carries credentials; pass them separately or use AWS_* vars")
    if scheme == "file":
        return _open_file_url(url, rest)
    if scheme == "s3":
        return _open_s3_url(url, rest, s3_endpoint_url, aws_access_key_id, aws_secret_access_key, region)
    raise StorageError(f"unsupported store URL {url!r}; accepted forms: {ACCEPTED_URLS}")


def _open_file_url(url: str, rest: str) -> ObjectStore:
    from urllib.parse import unquote

    from storage.local import LocalStore

    host, _, path = rest.partition("/")
    if host not in ("", "localhost") or not path:
        raise StorageError(f"file URL {url!r} must be file:///absolute/path; accepted forms: {ACCEPTED_URLS}")
    return LocalStore("/" + unquote(path))


def _open_s3_url(
    url: str,
    rest: str,
    endpoint_url: str | None,
    access_key: str | None,
    secret_key: str | None,
    region: str | None,
) -> ObjectStore:
    from storage.s3 import S3Store

    if "?" in rest or "#" in rest:  # not echoed past the '?': a query may carry a signature or a key
        raise StorageError(f"S3 URL s3://{rest.split('?')[0].split('#')[0]}?... has a query or fragment; accepted "
                           f"forms: {ACCEPTED_URLS}")
    bucket, _, prefix = rest.partition("/")
    if not bucket:
        raise StorageError(f"S3 URL {url!r} names no bucket; accepted forms: {ACCEPTED_URLS}")
    return S3Store(
        bucket,
        prefix,
        endpoint_url=endpoint_url,
        aws_access_key_id=access_key,
        aws_secret_access_key=secret_key,
        region=region,
    )
