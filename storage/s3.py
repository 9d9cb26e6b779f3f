"""The S3 backend (AWS or any S3-compatible server such as SeaweedFS), through boto3.

Transient failures are retried by botocore ("standard" mode: exponential backoff with jitter on throttling, 5xx and
connection errors); large objects go through boto3's managed multipart transfers. Every botocore failure is turned
into one `StorageError` line that names the endpoint and bucket and never the secret key.

Over 300 lines on purpose: one class per backend (``store.ObjectStore``); the error translation is most of it.
"""

from __future__ import annotations  # the inherited `list` method name is safe here, but keep annotations lazy

import io
import re
from collections.abc import Iterator
from pathlib import Path

import boto3
import botocore.exceptions as bexc
from boto3.exceptions import S3UploadFailedError
from boto3.s3.transfer import TransferConfig
from botocore.config import Config
from botocore.response import StreamingBody

from storage.atomic import atomic_path, temp_name
from storage.errors import (
    BucketNotFoundError,
    CredentialsError,
    EndpointUnreachableError,
    InvalidKeyError,
    NotAnS3EndpointError,
    ObjectNotFoundError,
    S3Error,
    StorageError,
)
from storage.keys import MAX_KEY_BYTES, validate_key, validate_prefix
from storage.store import ObjectStore, validate_endpoint_url

MIB = 1 << 20
PROBE_TIMEOUT_S = 5.0
"""`check` waits this long for the endpoint to connect and to answer, and tries twice: a server that accepts the
connection but never answers fails in seconds, not after the transfers' long read timeout and five retries."""
MIN_PART_BYTES = 5 * MIB  # S3's smallest multipart part (all but the last)
_BUCKET = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{1,254}$")
_NOT_FOUND = {"404", "NoSuchKey", "NotFound"}
_REFUSED = {
    "403",
    "AccessDenied",
    "InvalidAccessKeyId",
    "SignatureDoesNotMatch",
    "InvalidToken",
    "ExpiredToken",
    "InvalidClientTokenId",
}
_UNREACHABLE = (bexc.ConnectionError, bexc.ConnectionClosedError, bexc.ReadTimeoutError)
_BOTO_ERRORS = (bexc.BotoCoreError, bexc.ClientError, S3UploadFailedError)


class S3Store(ObjectStore):
    """Objects under `prefix` in an S3 bucket.

    Credentials: the arguments, else boto3's default chain (AWS_ACCESS_KEY_ID / AWS_SECRET_ACCESS_KEY,
    ~/.aws/credentials, instance roles). Creating the store does no I/O; call `check()` to fail fast.
    `max_attempts` is the number of requests per call, the first included (1 = no retry).
    """

    def __init__(
        self,
        bucket: str,
        prefix: str = "",
        endpoint_url: str | None = None,
        aws_access_key_id: str | None = None,
        aws_secret_access_key: str | None = None,
        region: str | None = None,
        *,
        max_attempts: int = 5,
        connect_timeout_s: float = 5.0,
        read_timeout_s: float = 60.0,
        multipart_threshold_bytes: int = 8 * MIB,
        multipart_chunksize_bytes: int = 8 * MIB,
        max_concurrency: int = 4,
    ) -> None:
        if not isinstance(bucket, str) or not _BUCKET.match(bucket):
            raise StorageError(f"invalid S3 bucket name {bucket!r} (3-255 letters, digits, '.', '_' or '-')")
        if max_attempts < 1 or connect_timeout_s <= 0 or read_timeout_s <= 0:
            raise StorageError("S3 max_attempts must be >= 1 and the timeouts > 0 s")
        if multipart_chunksize_bytes < MIN_PART_BYTES or multipart_threshold_bytes < 1:
            raise StorageError(f"S3 multipart_chunksize_bytes must be >= {MIN_PART_BYTES} (S3's smallest part)")
        if endpoint_url is not None:
            validate_endpoint_url(endpoint_url)
        self._bucket = bucket
        self._prefix = validate_prefix(prefix)
        self._secret = aws_secret_access_key
        config = Config(
            # botocore's "max_attempts" counts retries (N + 1 requests); "total_max_attempts" counts requests.
            retries={"total_max_attempts": max_attempts, "mode": "standard"},
            connect_timeout=connect_timeout_s,
            read_timeout=read_timeout_s,
            # Non-AWS servers (SeaweedFS, MinIO) serve buckets as paths, not as virtual hosts.
            s3={"addressing_style": "path"} if endpoint_url else None,
        )
        session = boto3.session.Session(
            aws_access_key_id=aws_access_key_id,
            aws_secret_access_key=aws_secret_access_key,
            region_name=region,
        )
        probe_config = config.merge(Config(connect_timeout=PROBE_TIMEOUT_S, read_timeout=PROBE_TIMEOUT_S,
                                           retries={"total_max_attempts": 2, "mode": "standard"}))
        try:
            self._client = session.client("s3", endpoint_url=endpoint_url, config=config)
            self._probe = session.client("s3", endpoint_url=endpoint_url, config=probe_config)
        except ValueError:  # e.g. a malformed AWS_ENDPOINT_URL_S3 in the environment (not echoed: it may hold keys)
            raise StorageError(f"cannot open S3 bucket '{bucket}': the S3 endpoint URL (AWS_ENDPOINT_URL_S3 or "
                               "AWS_ENDPOINT_URL in the environment) is malformed") from None
        # Validated whatever its source (the argument, AWS_ENDPOINT_URL_S3, AWS_ENDPOINT_URL, a profile): a URL
        # with user:secret@ is refused without being echoed, so no error message below can carry a secret.
        self._endpoint = validate_endpoint_url(endpoint_url or self._client.meta.endpoint_url)
        self._transfer = TransferConfig(
            multipart_threshold=multipart_threshold_bytes,
            multipart_chunksize=multipart_chunksize_bytes,
            max_concurrency=max_concurrency,
            use_threads=True,
            preferred_transfer_client="classic",
        )
        self._threshold = multipart_threshold_bytes
        self._bucket_ok = False

    @property
    def url(self) -> str:
        return f"s3://{self._bucket}/{self._prefix}" if self._prefix else f"s3://{self._bucket}"

    @property
    def bucket(self) -> str:
        return self._bucket

    @property
    def prefix(self) -> str:
        return self._prefix

    @property
    def endpoint_url(self) -> str:
        return self._endpoint

    def check(self, *, write: bool = False) -> None:
        """Verify with one cheap request (HEAD bucket) that the endpoint answers, the keys work, the bucket exists;
        with `write`, also that the key may write under the prefix: a probe object is put there and removed (it has
        a temporary name, so listings skip it even if a key that may write but not delete leaves it behind)."""
        try:
            self._probe.head_bucket(Bucket=self._bucket)
        except _BOTO_ERRORS as exc:
            raise self._translate(exc, None) from exc
        self._bucket_ok = True
        if not write:
            return
        probe = self._full(temp_name())
        try:
            self._client.put_object(Bucket=self._bucket, Key=probe, Body=b"")
            self._client.delete_object(Bucket=self._bucket, Key=probe)
        except _BOTO_ERRORS as exc:
            error = self._translate(exc, None)
            if isinstance(error, CredentialsError):
                raise CredentialsError(
                    f"S3 credentials for bucket '{self._bucket}' at {self._endpoint} may not write and delete under "
                    f"{self.url} (a read-only key?): this command writes there"
                ) from exc
            raise error from exc

    def _put_bytes(self, key: str, data: bytes) -> None:
        full = self._full(key)
        try:
            if len(data) < self._threshold:
                self._client.put_object(Bucket=self._bucket, Key=full, Body=data)
            else:
                self._client.upload_fileobj(io.BytesIO(data), self._bucket, full, Config=self._transfer)
        except _BOTO_ERRORS as exc:
            raise self._translate(exc, key) from exc

    def _put_file(self, key: str, source: Path) -> None:
        try:
            self._client.upload_file(str(source), self._bucket, self._full(key), Config=self._transfer)
        except _BOTO_ERRORS as exc:
            raise self._translate(exc, key) from exc

    def _get_bytes(self, key: str) -> bytes:
        try:
            return self._client.get_object(Bucket=self._bucket, Key=self._full(key))["Body"].read()
        except _BOTO_ERRORS as exc:
            raise self._translate(exc, key) from exc

    def _get_file(self, key: str, dest: Path) -> None:
        full = self._full(key)
        try:
            with atomic_path(dest) as tmp:
                self._client.download_file(self._bucket, full, str(tmp), Config=self._transfer)
        except _BOTO_ERRORS as exc:
            raise self._translate(exc, key) from exc

    def _iter_bytes(self, key: str, chunk_bytes: int) -> Iterator[bytes]:
        try:
            body = self._client.get_object(Bucket=self._bucket, Key=self._full(key))["Body"]
        except _BOTO_ERRORS as exc:
            raise self._translate(exc, key) from exc
        return self._stream(key, body, chunk_bytes)

    def _stream(self, key: str, body: StreamingBody, chunk_bytes: int) -> Iterator[bytes]:
        try:
            yield from body.iter_chunks(chunk_bytes)
        except _BOTO_ERRORS as exc:
            raise self._translate(exc, key) from exc
        finally:
            body.close()

    def _exists(self, key: str) -> bool:
        try:
            self._head(key)
        except ObjectNotFoundError:
            return False
        return True

    def _size(self, key: str) -> int:
        return int(self._head(key)["ContentLength"])

    def _head(self, key: str) -> dict:
        try:
            return self._client.head_object(Bucket=self._bucket, Key=self._full(key))
        except _BOTO_ERRORS as exc:
            raise self._translate(exc, key) from exc

    def _list(self, prefix: str) -> list[str]:
        strip = len(self._prefix) + 1 if self._prefix else 0
        keys = []
        for full in self._list_full(prefix):
            key = full[strip:]
            try:
                keys.append(validate_key(key))
            except InvalidKeyError:
                continue  # folder markers ("a/") and keys written by other tools that this API could not address
        return keys

    def _list_full(self, prefix: str) -> Iterator[str]:
        """Every full key (store prefix included) under the folder `prefix`, one page at a time."""
        folder = "/".join(p for p in (self._prefix, prefix) if p)
        paginator = self._client.get_paginator("list_objects_v2")
        try:
            for page in paginator.paginate(Bucket=self._bucket, Prefix=f"{folder}/" if folder else ""):
                for item in page.get("Contents", []):
                    yield item["Key"]
        except _BOTO_ERRORS as exc:
            raise self._translate(exc, None) from exc

    def _delete(self, key: str) -> None:
        try:
            self._client.delete_object(Bucket=self._bucket, Key=self._full(key))
        except _BOTO_ERRORS as exc:
            raise self._translate(exc, key) from exc

    def _delete_prefix(self, prefix: str) -> None:
        batch: list[str] = []
        for full in self._list_full(prefix):
            batch.append(full)
            if len(batch) == 1000:  # the most one DeleteObjects request takes
                self._delete_batch(batch)
                batch = []
        if batch:
            self._delete_batch(batch)

    def _delete_batch(self, full_keys: list[str]) -> None:
        try:
            answer = self._client.delete_objects(
                Bucket=self._bucket, Delete={"Objects": [{"Key": k} for k in full_keys], "Quiet": True}
            )
        except _BOTO_ERRORS as exc:
            raise self._translate(exc, None) from exc
        errors = answer.get("Errors") or []
        if errors:
            first = errors[0]
            raise S3Error(
                f"S3 could not delete {len(errors)} object(s) in bucket '{self._bucket}' at {self._endpoint}, "
                f"e.g. '{first.get('Key')}': {first.get('Code')} {first.get('Message', '')}".rstrip()
            )

    def _full(self, key: str) -> str:
        full = f"{self._prefix}/{key}" if self._prefix else key
        if len(full.encode("utf-8")) > MAX_KEY_BYTES:
            raise InvalidKeyError(f"object key '{key[:60]}...' with the prefix '{self._prefix}' exceeds 1024 bytes")
        return full

    def _translate(self, exc: BaseException, key: str | None) -> StorageError:
        """One clear error for a botocore/boto3 failure; `key` is None for bucket-level requests."""
        cause = _boto_cause(exc)
        where = f"bucket '{self._bucket}' at {self._endpoint}"
        if isinstance(cause, bexc.ClientError):
            error = cause.response.get("Error", {})
            code = str(error.get("Code", ""))
            if code.isdigit() and not _speaks_s3(cause.response):
                return NotAnS3EndpointError(
                    f"{self._endpoint} answered HTTP {code} without any S3 response header (x-amz-*) or XML error: "
                    "is it an S3 server? (check --s3-endpoint-url / AWS_ENDPOINT_URL_S3 / AWS_ENDPOINT_URL)")
            if code == "NoSuchBucket" or (key is None and code in _NOT_FOUND):
                return BucketNotFoundError(f"S3 bucket '{self._bucket}' does not exist at {self._endpoint}")
            if code in _NOT_FOUND:
                if not self._bucket_ok:
                    self.check()  # HEAD answers a bare 404 for a missing bucket too: tell the two apart once
                return ObjectNotFoundError(f"no object '{key}' in {self.url} (endpoint {self._endpoint})")
            if code in _REFUSED:
                return CredentialsError(
                    f"S3 credentials were refused by {self._endpoint} ({code}) for bucket '{self._bucket}': check "
                    "the access key id, the secret and the key's permissions (arguments, AWS_ACCESS_KEY_ID / "
                    "AWS_SECRET_ACCESS_KEY or ~/.aws)"
                )
            message = self._one_line(f"{code}: {error.get('Message', '')}")
            return S3Error(f"S3 request for '{key or self.url}' failed on {where}: {message}")
        if isinstance(cause, bexc.NoCredentialsError | bexc.PartialCredentialsError):
            return CredentialsError(
                f"no S3 credentials found for {self._endpoint}: pass an access key id and secret or set "
                "AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY"
            )
        if isinstance(cause, bexc.ReadTimeoutError):
            return EndpointUnreachableError(f"S3 endpoint {self._endpoint} accepted the connection but did not "
                                            "answer in time (is it an S3 server?)")
        if isinstance(cause, _UNREACHABLE):
            return EndpointUnreachableError(f"cannot reach S3 endpoint {self._endpoint}: {self._one_line(str(cause))}")
        return S3Error(f"S3 request for '{key or self.url}' failed on {where}: {self._one_line(str(exc))}")

    def _one_line(self, text: str) -> str:
        text = " ".join(text.split())
        if self._secret and len(self._secret) >= 4:
            text = text.replace(self._secret, "***")
        return text


def _speaks_s3(response: dict) -> bool:
    """Whether an error answer came from an S3 server: S3 servers (AWS, MinIO, SeaweedFS, Ceph) send an
    ``x-amz-request-id`` (or other ``x-amz-*``) header and XML errors; a plain web server sends neither."""
    headers = {k.lower(): str(v) for k, v in response.get("ResponseMetadata", {}).get("HTTPHeaders", {}).items()}
    return any(k.startswith("x-amz-") for k in headers) or "xml" in headers.get("content-type", "")


def _boto_cause(exc: BaseException) -> BaseException:
    """The botocore error inside `exc` (boto3 wraps some, e.g. S3UploadFailedError around a ClientError)."""
    seen: BaseException | None = exc
    while seen is not None:
        if isinstance(seen, bexc.ClientError | bexc.BotoCoreError):
            return seen
        seen = seen.__cause__ or seen.__context__
    return exc
