"""S3 failures against the real SeaweedFS (and a plain web server): each becomes one clear `StorageError` line,
never showing the secret."""

import socket
import threading
import time
from collections.abc import Iterator
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from storage.errors import (
    BucketNotFoundError,
    CredentialsError,
    EndpointUnreachableError,
    NotAnS3EndpointError,
    StorageError,
)
from storage.s3 import S3Store
from tests.storage.seaweed import S3Server, free_port

WRONG_SECRET = "wrong-secret-3f9a1c7e5d"


def _every_request(store: S3Store, tmp_path: Path) -> list:
    source = tmp_path / "src.bin"
    source.write_bytes(b"x" * 10)
    return [
        store.check,
        lambda: store.put_bytes("k", b"x"),
        lambda: store.put_file("k", source),
        lambda: store.get_bytes("k"),
        lambda: store.get_file("k", tmp_path / "dest.bin"),
        lambda: store.exists("k"),
        lambda: store.size("k"),
        lambda: store.list(),
        lambda: store.delete_prefix("p"),
    ]


def _assert_one_line(error: BaseException, *, not_containing: str) -> str:
    message = str(error)
    assert "\n" not in message and not_containing not in message
    return message


def test_wrong_secret_is_refused_without_showing_it(s3_server: S3Server, tmp_path: Path) -> None:
    store = s3_server.store("creds", aws_secret_access_key=WRONG_SECRET)
    for request in _every_request(store, tmp_path):
        with pytest.raises(CredentialsError) as info:
            request()
        message = _assert_one_line(info.value, not_containing=WRONG_SECRET)
        assert message.startswith(f"S3 credentials were refused by {s3_server.endpoint_url}")
    assert not (tmp_path / "dest.bin").exists()


def test_unknown_access_key_is_refused(s3_server: S3Server) -> None:
    store = s3_server.store("creds", aws_access_key_id="NO-SUCH-KEY-ID")
    with pytest.raises(CredentialsError, match="InvalidAccessKeyId"):
        store.put_bytes("k", b"x")
    with pytest.raises(CredentialsError, match="refused"):
        store.check()


def test_missing_bucket_is_named(s3_server: S3Server, tmp_path: Path) -> None:
    store = s3_server.store("p", bucket="no-such-bucket-e2f1")
    for request in _every_request(store, tmp_path):
        with pytest.raises(BucketNotFoundError) as info:
            request()
        message = _assert_one_line(info.value, not_containing=s3_server.secret_key)
        assert message == f"S3 bucket 'no-such-bucket-e2f1' does not exist at {s3_server.endpoint_url}"
    buckets = [b["Name"] for b in s3_server.client().list_buckets()["Buckets"]]
    assert "no-such-bucket-e2f1" not in buckets  # no request created it on the way


def test_unreachable_endpoint_fails_fast(tmp_path: Path) -> None:
    endpoint = f"http://127.0.0.1:{free_port()}"
    store = S3Store("bucket", "", endpoint, "key", WRONG_SECRET, "us-east-1", max_attempts=1, connect_timeout_s=0.5)
    for request in _every_request(store, tmp_path):
        started = time.monotonic()
        with pytest.raises(EndpointUnreachableError) as info:
            request()
        assert time.monotonic() - started < 5.0
        message = _assert_one_line(info.value, not_containing=WRONG_SECRET)
        assert message.startswith(f"cannot reach S3 endpoint {endpoint}")


def test_a_web_server_that_is_not_s3_is_named_so(tmp_path: Path) -> None:
    """A plain HTTP server answers 404 / 501 without S3's headers: that is said, not "bucket does not exist"."""
    (tmp_path / "site").mkdir()

    class Quiet(SimpleHTTPRequestHandler):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, directory=str(tmp_path / "site"), **kwargs)

        def log_message(self, *args) -> None:
            pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    endpoint = f"http://127.0.0.1:{server.server_address[1]}"
    try:
        store = S3Store("bucket", "p", endpoint, "key", WRONG_SECRET, "us-east-1", max_attempts=1)
        for request in _every_request(store, tmp_path):
            with pytest.raises(NotAnS3EndpointError) as info:
                request()
            message = _assert_one_line(info.value, not_containing=WRONG_SECRET)
            assert message.startswith(f"{endpoint} answered HTTP ") and "is it an S3 server?" in message
    finally:
        server.shutdown()


def test_check_passes_on_a_good_store(s3_server: S3Server) -> None:
    s3_server.store("anything").check()


def test_credentials_come_from_the_standard_environment(
    s3_server: S3Server, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("AWS_CONFIG_FILE", str(tmp_path / "none"))
    monkeypatch.setenv("AWS_SHARED_CREDENTIALS_FILE", str(tmp_path / "none"))
    monkeypatch.setenv("AWS_ACCESS_KEY_ID", s3_server.access_key)
    monkeypatch.setenv("AWS_SECRET_ACCESS_KEY", s3_server.secret_key)
    store = S3Store(s3_server.bucket, "from-env", s3_server.endpoint_url, region=s3_server.region)
    store.put_bytes("k", b"env")
    assert store.get_bytes("k") == b"env"
    store.delete("k")
    monkeypatch.setenv("AWS_SECRET_ACCESS_KEY", WRONG_SECRET)
    with pytest.raises(CredentialsError) as info:
        S3Store(s3_server.bucket, "from-env", s3_server.endpoint_url, region=s3_server.region).check()
    assert WRONG_SECRET not in str(info.value)


def test_no_credentials_at_all_is_a_clear_error(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    for name in ("AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY", "AWS_SESSION_TOKEN", "AWS_PROFILE"):
        monkeypatch.delenv(name, raising=False)
    for name in ("AWS_CONTAINER_CREDENTIALS_RELATIVE_URI", "AWS_CONTAINER_CREDENTIALS_FULL_URI"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("AWS_CONFIG_FILE", str(tmp_path / "none"))
    monkeypatch.setenv("AWS_SHARED_CREDENTIALS_FILE", str(tmp_path / "none"))
    monkeypatch.setenv("AWS_EC2_METADATA_DISABLED", "true")  # no instance-metadata lookup (slow off EC2)
    store = S3Store("bucket", "", f"http://127.0.0.1:{free_port()}", region="us-east-1", max_attempts=1)
    with pytest.raises(CredentialsError, match="no S3 credentials found"):
        store.check()


def test_timeout_settings_reach_the_client() -> None:
    store = S3Store("bucket", "", "http://127.0.0.1:9", max_attempts=3, connect_timeout_s=1.5, read_timeout_s=7.0)
    config = store._client.meta.config  # the botocore client is the only place these live
    assert config.retries == {"total_max_attempts": 3, "mode": "standard"}
    assert (config.connect_timeout, config.read_timeout) == (1.5, 7.0)


@pytest.fixture
def hanging_up_endpoint() -> Iterator[tuple[str, list[int]]]:
    """An endpoint that accepts each connection and closes it at once (a transient failure); counts connections."""
    server = socket.create_server(("127.0.0.1", 0))
    server.settimeout(0.2)
    accepted = [0]
    stop = threading.Event()

    def serve() -> None:
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except TimeoutError:
                continue
            accepted[0] += 1
            conn.close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.getsockname()[1]}", accepted
    stop.set()
    thread.join(timeout=5)
    server.close()


@pytest.mark.parametrize("attempts", [1, 2])
def test_transient_failures_are_retried_max_attempts_times(
    attempts: int, hanging_up_endpoint: tuple[str, list[int]]
) -> None:
    endpoint, accepted = hanging_up_endpoint
    store = S3Store("bucket", "", endpoint, "key", WRONG_SECRET, "us-east-1", max_attempts=attempts)
    with pytest.raises(EndpointUnreachableError, match=f"cannot reach S3 endpoint {endpoint}"):
        store.get_bytes("k")
    assert accepted[0] == attempts


@pytest.mark.parametrize(
    "kwargs",
    [{"max_attempts": 0}, {"connect_timeout_s": 0}, {"multipart_chunksize_bytes": 1 << 20}],
)
def test_bad_tuning_is_refused(kwargs: dict) -> None:
    with pytest.raises(StorageError):
        S3Store("bucket", "", "http://127.0.0.1:9", **kwargs)


@pytest.mark.parametrize("bucket", ["", "a", "has/slash", "-leading"])
def test_bad_bucket_names_are_refused(bucket: str) -> None:
    with pytest.raises(StorageError, match="bucket"):
        S3Store(bucket)
