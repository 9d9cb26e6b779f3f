"""One behaviour, two backends: every test taking `store` runs on a local folder and on a real SeaweedFS."""

import os
import random
import subprocess
import sys
from pathlib import Path

import pytest

from storage.errors import InvalidKeyError, ObjectNotFoundError, StorageError
from storage.keys import TEMP_MARKER
from storage.local import LocalStore
from storage.s3 import S3Store
from storage.store import ObjectStore, open_store
from tests.storage.seaweed import S3Server, free_port
from tests.storage.test_keys import HOSTILE_KEYS

MIB = 1 << 20


def test_bytes_round_trip(store: ObjectStore) -> None:
    payload = bytes(range(256)) * 10
    store.put_bytes("a/b/c.bin", payload)
    assert store.get_bytes("a/b/c.bin") == payload
    assert store.exists("a/b/c.bin")
    assert store.size("a/b/c.bin") == len(payload)
    assert b"".join(store.iter_bytes("a/b/c.bin", chunk_bytes=100)) == payload


def test_put_replaces_and_empty_objects_work(store: ObjectStore) -> None:
    store.put_bytes("k", b"first version")
    store.put_bytes("k", bytearray(b"second"))
    assert store.get_bytes("k") == b"second"
    store.put_bytes("empty", b"")
    assert store.exists("empty") and store.size("empty") == 0 and store.get_bytes("empty") == b""


def test_file_round_trip(store: ObjectStore, tmp_path: Path) -> None:
    source = tmp_path / "source.bin"
    source.write_bytes(random.Random(1).randbytes(100_000))
    store.put_file("files/source.bin", source)
    dest = tmp_path / "out" / "deep" / "copy.bin"
    assert store.get_file("files/source.bin", dest) == dest
    assert dest.read_bytes() == source.read_bytes()
    assert [p.name for p in dest.parent.iterdir()] == ["copy.bin"]  # no temporary file left beside it


def test_get_file_of_a_missing_key_leaves_the_destination_alone(store: ObjectStore, tmp_path: Path) -> None:
    dest = tmp_path / "downloads" / "keep.txt"
    dest.parent.mkdir()
    dest.write_text("old")
    with pytest.raises(ObjectNotFoundError):
        store.get_file("nope/missing.txt", dest)
    assert dest.read_text() == "old"
    assert list(dest.parent.iterdir()) == [dest]  # no temporary file left


def test_list_is_sorted_recursive_and_folder_scoped(store: ObjectStore) -> None:
    for key in ["b/2", "a/1", "a/sub/3", "ab/4", "c"]:
        store.put_bytes(key, key.encode())
    assert store.list() == ["a/1", "a/sub/3", "ab/4", "b/2", "c"]
    assert store.list("a") == ["a/1", "a/sub/3"]  # a folder: "ab/4" is not under "a"
    assert store.list("a/") == ["a/1", "a/sub/3"]
    assert store.list("a/sub") == ["a/sub/3"]
    assert store.list("missing") == []


def test_delete_and_delete_prefix(store: ObjectStore) -> None:
    for key in ["keep/1", "drop/1", "drop/deep/2", "dropped-not/3"]:
        store.put_bytes(key, b"x")
    store.delete("keep/1")
    assert not store.exists("keep/1")
    store.delete("keep/1")  # idempotent, as on S3
    store.delete_prefix("drop")
    assert store.list() == ["dropped-not/3"]
    with pytest.raises(StorageError, match="refusing"):
        store.delete_prefix("")
    assert store.list() == ["dropped-not/3"]


def test_missing_keys_raise_naming_the_key(store: ObjectStore) -> None:
    assert not store.exists("no/such/key")
    for call in (store.get_bytes, store.size, store.iter_bytes):
        with pytest.raises(ObjectNotFoundError, match="no/such/key"):
            call("no/such/key")


def test_a_folder_is_not_an_object(store: ObjectStore) -> None:
    store.put_bytes("folder/file", b"x")
    assert not store.exists("folder")
    with pytest.raises(ObjectNotFoundError):
        store.get_bytes("folder")


def _call_everything(store: ObjectStore, key: str, tmp_path: Path) -> None:
    """Every public method with a hostile key (or prefix): each must refuse it before touching anything."""
    source = tmp_path / "hostile-source"
    source.write_bytes(b"payload")
    calls = [
        lambda: store.put_bytes(key, b"payload"),
        lambda: store.put_file(key, source),
        lambda: store.get_bytes(key),
        lambda: store.get_file(key, tmp_path / "hostile-dest"),
        lambda: store.iter_bytes(key),
        lambda: store.exists(key),
        lambda: store.size(key),
        lambda: store.delete(key),
    ]
    if key not in ("", "a/"):  # valid prefixes: the whole store, the folder "a"
        calls += [lambda: store.list(key), lambda: store.delete_prefix(key)]
    for call in calls:
        with pytest.raises(InvalidKeyError):
            call()
    assert not (tmp_path / "hostile-dest").exists()


@pytest.mark.parametrize("key", HOSTILE_KEYS.values(), ids=HOSTILE_KEYS.keys())
def test_hostile_keys_are_refused_before_any_io_locally(key: str, tmp_path: Path) -> None:
    outer = tmp_path / "outer"
    outer.mkdir()
    store = LocalStore(outer / "root")
    _call_everything(store, key, tmp_path)
    assert list(outer.iterdir()) == []  # the root was never created, nothing escaped next to it


@pytest.fixture(scope="module")
def unreachable_store() -> S3Store:
    """An S3 store whose endpoint has nothing listening: any request raises EndpointUnreachableError."""
    return S3Store("bucket", "p", f"http://127.0.0.1:{free_port()}", "k", "s", "us-east-1", max_attempts=1)


@pytest.mark.parametrize("key", HOSTILE_KEYS.values(), ids=HOSTILE_KEYS.keys())
def test_hostile_keys_are_refused_before_any_io_on_s3(key: str, unreachable_store: S3Store, tmp_path: Path) -> None:
    _call_everything(unreachable_store, key, tmp_path)


def test_hostile_keys_leave_the_real_bucket_untouched(s3_server: S3Server, tmp_path: Path) -> None:
    store = s3_server.store("hostile")
    before = s3_server.all_keys()
    for key in HOSTILE_KEYS.values():
        _call_everything(store, key, tmp_path)
    assert s3_server.all_keys() == before


def _dead_pid() -> int:
    """The pid of a process that has exited (and been reaped)."""
    done = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    return int(done.stdout)


def test_local_writes_are_atomic_list_skips_temporary_files_and_the_next_write_sweeps_dead_ones(tmp_path: Path):
    store = LocalStore(tmp_path / "root")
    store.put_bytes("a/x", b"1")
    folder = tmp_path / "root" / "a"
    (folder / f"{TEMP_MARKER}crashed").write_bytes(b"half a write")  # an older name, without a pid
    staging = folder / f"{TEMP_MARKER}{_dead_pid()}-folder"  # a killed writer's staging folder
    staging.mkdir()
    (staging / "inside").write_bytes(b"staged")
    live = folder / f"{TEMP_MARKER}{os.getpid()}-writing"  # a writer still at work
    live.write_bytes(b"in progress")
    assert store.list() == ["a/x"]
    store.put_bytes("a/x", b"2")
    assert store.get_bytes("a/x") == b"2"
    assert sorted(p.name for p in folder.iterdir()) == sorted(["x", live.name])


def test_local_files_keep_umask_permissions(tmp_path: Path) -> None:
    store = LocalStore(tmp_path)
    store.put_bytes("f", b"x")
    old = os.umask(0o022)
    os.umask(old)
    assert (tmp_path / "f").stat().st_mode & 0o777 == 0o666 & ~old


def test_local_file_and_folder_with_one_name_is_an_error(tmp_path: Path) -> None:
    store = LocalStore(tmp_path)
    store.put_bytes("a", b"x")
    with pytest.raises(StorageError, match="share a name"):
        store.put_bytes("a/b", b"y")
    assert store.list() == ["a"]


def test_s3_prefix_isolates_stores(s3_server: S3Server) -> None:
    one, two = s3_server.store("iso/one"), s3_server.store("iso/two")
    one.put_bytes("k", b"1")
    two.put_bytes("k", b"2")
    assert one.get_bytes("k") == b"1" and one.list() == ["k"]
    assert "iso/one/k" in s3_server.all_keys()
    s3_server.store().delete_prefix("iso")
    assert one.list() == [] and two.list() == []


def test_s3_list_paginates(s3_server: S3Server) -> None:
    store = s3_server.store("paging")
    keys = [f"k{i:04d}" for i in range(1005)]  # ListObjectsV2 returns at most 1000 per page
    for key in keys:
        store.put_bytes(key, b"")
    assert store.list() == keys
    s3_server.store().delete_prefix("paging")  # more than one DeleteObjects batch
    assert store.list() == []


def test_s3_large_objects_go_multipart(s3_server: S3Server, tmp_path: Path) -> None:
    store = s3_server.store("multipart", multipart_threshold_bytes=5 * MIB, multipart_chunksize_bytes=5 * MIB)
    payload = random.Random(7).randbytes(12 * MIB)
    source = tmp_path / "big.bin"
    source.write_bytes(payload)
    store.put_file("big.bin", source)
    store.put_bytes("big-bytes.bin", payload)
    client = s3_server.client()
    for key in ("big.bin", "big-bytes.bin"):
        etag = client.head_object(Bucket=s3_server.bucket, Key=f"multipart/{key}")["ETag"]
        assert etag.strip('"').endswith("-3"), etag  # a multipart ETag counts its parts: 5 + 5 + 2 MiB
        assert store.size(key) == len(payload)
    out = store.get_file("big.bin", tmp_path / "back.bin")
    assert out.read_bytes() == payload
    assert store.get_bytes("big-bytes.bin") == payload
    s3_server.store().delete_prefix("multipart")


def test_open_store_local_forms(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    by_uri = open_store(f"file://{tmp_path}/a b")
    assert isinstance(by_uri, LocalStore) and by_uri.root == tmp_path / "a b"
    assert open_store(f"file://localhost{tmp_path}").root == tmp_path  # type: ignore[attr-defined]
    assert open_store("file:///x%20y/z").root == Path("/x y/z")  # type: ignore[attr-defined]
    relative = open_store(".factory/store")
    assert isinstance(relative, LocalStore) and relative.root == tmp_path / ".factory" / "store"
    assert open_store(str(tmp_path)).root == tmp_path  # type: ignore[attr-defined]
    assert open_store(relative.url).root == relative.root  # type: ignore[attr-defined]
    assert not (tmp_path / ".factory").exists()  # opening does no I/O


def test_open_store_s3_forms() -> None:
    store = open_store(
        "s3://my-bucket/runs/2024/",
        s3_endpoint_url="http://127.0.0.1:9",
        aws_access_key_id="AKIDEXAMPLE",
        aws_secret_access_key="very-secret-value",
        region="eu-west-1",
    )
    assert isinstance(store, S3Store)
    assert (store.bucket, store.prefix, store.endpoint_url) == ("my-bucket", "runs/2024", "http://127.0.0.1:9")
    assert store.url == "s3://my-bucket/runs/2024"
    assert "very-secret-value" not in repr(store) and "AKIDEXAMPLE" not in store.url
    bare = open_store("s3://my-bucket", s3_endpoint_url="http://127.0.0.1:9")
    assert bare.url == "s3://my-bucket" and bare.prefix == ""  # type: ignore[attr-defined]


@pytest.mark.parametrize("url", ["ftp://host/x", "http://example.com/data", "gs://bucket/p", "S3X://b"])
def test_open_store_refuses_other_schemes_naming_the_accepted_forms(url: str) -> None:
    with pytest.raises(StorageError) as info:
        open_store(url)
    message = str(info.value)
    assert url in message and "file:///" in message and "s3://bucket" in message and "\n" not in message


@pytest.mark.parametrize("url", ["", "s3://", "s3:///prefix", "file://otherhost/x", "file://", "s3://bad/bucket/../x"])
def test_open_store_refuses_malformed_urls(url: str) -> None:
    with pytest.raises(StorageError):
        open_store(url)


def test_open_store_never_echoes_credentials_in_a_url() -> None:
    with pytest.raises(StorageError) as info:
        open_store("s3://AKIDEXAMPLE:hunter2-secret@bucket/prefix")
    assert "hunter2-secret" not in str(info.value) and "credentials" in str(info.value)
