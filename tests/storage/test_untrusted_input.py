"""A store's manifests are untrusted input: a hand-crafted hostile release or artifact (on the local backend and on
S3) is refused by pull, fetch and verify before anything is read or written; bad store URLs, endpoints and
read-only keys are refused up front."""

import hashlib
import json
from pathlib import Path

import pytest

from storage import InvalidKeyError, StorageError, fetch_artifact, open_store, write_artifact
from storage.artifacts import manifest_key
from storage.errors import ArtifactCorruptError, CredentialsError
from storage.local import LocalStore
from storage.paths import check_writable, inside
from storage.releases import MARKER, RELEASE_STAGE, publish_release, pull_release, verify_release_dir
from storage.s3 import S3Store
from tests.storage.seaweed import READ_ONLY_ACCESS_KEY, READ_ONLY_SECRET_KEY, S3Server

HOSTILE_NAMES = ["../../../outside.txt", "/etc/passwd", "lerobot/../../outside.txt", "a\\..\\outside.txt",
                 "nul\x00.txt", "lerobot//x"]
EVIL = b"evil"


def _entry(data: bytes) -> dict:
    return {"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}


def hostile_release(store, name: str) -> dict:
    """A published release whose stored manifest was then edited to list the file `name`; returns its record."""
    with write_artifact(store, stage=RELEASE_STAGE, code_version="test", config={"hostile": name}) as writer:
        writer.add_bytes("README.md", b"# card")
    record = publish_release(store, "g1-evil", "v1", writer.digest, {})
    key = manifest_key(RELEASE_STAGE, writer.digest)
    manifest = json.loads(store.get_bytes(key))
    manifest["files"][name] = _entry(EVIL)
    store.put_bytes(key, json.dumps(manifest).encode())
    return record


def _files_under(folder: Path) -> set[Path]:
    return {p for p in folder.rglob("*")} if folder.exists() else set()


@pytest.mark.parametrize("name", HOSTILE_NAMES)
def test_pull_and_fetch_refuse_a_hostile_manifest_before_writing(store, tmp_path: Path, name: str) -> None:
    record = hostile_release(store, name)
    work = tmp_path / "work"
    work.mkdir()
    before = _files_under(tmp_path)
    with pytest.raises(ArtifactCorruptError, match="lists a bad file name"):
        pull_release(store, record, work / "pulled", ["lerobot"])
    with pytest.raises(ArtifactCorruptError, match="lists a bad file name"):
        fetch_artifact(store, RELEASE_STAGE, record["digest"], work / "fetched")
    assert _files_under(tmp_path) == before  # not even the destination folder was created


def test_pull_and_fetch_refuse_a_symlink_out_of_the_destination(store, tmp_path: Path) -> None:
    with write_artifact(store, stage=RELEASE_STAGE, code_version="test", config={}) as writer:
        writer.add_bytes("README.md", b"# card")
        writer.add_bytes("lerobot/data.bin", EVIL)
    record = publish_release(store, "g1-x", "v1", writer.digest, {})
    outside = tmp_path / "outside"
    outside.mkdir()
    for dest, call in [(tmp_path / "pulled", lambda d: pull_release(store, record, d, ["lerobot"])),
                       (tmp_path / "fetched", lambda d: fetch_artifact(store, RELEASE_STAGE, writer.digest, d))]:
        dest.mkdir()
        (dest / MARKER).write_text(json.dumps({"digest": record["digest"]}))  # a folder this release was pulled to
        (dest / "lerobot").symlink_to(outside)
        with pytest.raises(InvalidKeyError, match="resolves outside"):
            call(dest)
    assert not list(outside.iterdir())


@pytest.mark.parametrize("name", HOSTILE_NAMES)
def test_verify_refuses_a_pulled_manifest_that_points_outside(tmp_path: Path, name: str) -> None:
    dest = tmp_path / "pulled"
    dest.mkdir()
    (dest / MARKER).write_text("{}")
    (dest / "manifest.json").write_text(json.dumps({"files": {name: _entry(EVIL)}}))
    with pytest.raises(ArtifactCorruptError, match="lists a bad file name"):
        verify_release_dir(dest)


def test_verify_refuses_a_symlink_out_of_the_folder(tmp_path: Path) -> None:
    dest = tmp_path / "pulled"
    dest.mkdir()
    (dest / MARKER).write_text("{}")
    (dest / "meta").symlink_to(tmp_path)
    (dest / "manifest.json").write_text(json.dumps({"files": {"meta/secret": _entry(EVIL)}}))
    (tmp_path / "secret").write_bytes(EVIL)
    with pytest.raises(InvalidKeyError, match="resolves outside"):
        verify_release_dir(dest)


@pytest.mark.parametrize("manifest", ["[]", "{", json.dumps({"files": {"a": {"size": "1"}}})])
def test_verify_refuses_a_malformed_manifest(tmp_path: Path, manifest: str) -> None:
    (tmp_path / MARKER).write_text("{}")
    (tmp_path / "manifest.json").write_text(manifest)
    with pytest.raises(ArtifactCorruptError):
        verify_release_dir(tmp_path)


def test_inside_accepts_ordinary_names(tmp_path: Path) -> None:
    assert inside(tmp_path, "lerobot/meta/info.json") == tmp_path / "lerobot" / "meta" / "info.json"


def test_a_local_store_on_a_regular_file_is_refused(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    with pytest.raises(StorageError, match="is a file, not a folder"):
        open_store(str(tmp_path / "file"))
    with pytest.raises(StorageError, match="is not a folder"):
        LocalStore(tmp_path / "file" / "store").check(write=True)


@pytest.mark.parametrize(("path", "folder", "expected"), [
    ("file", True, "it is a file, not a folder"), ("dir", False, "it is a folder, not a file"),
    ("file/x.png", False, "file is not a folder"), ("file/a/b", True, "file is not a folder")])
def test_check_writable_names_the_problem_and_creates_nothing(tmp_path: Path, path: str, folder: bool,
                                                             expected: str) -> None:
    (tmp_path / "file").write_text("x")
    (tmp_path / "dir").mkdir()
    with pytest.raises(StorageError, match=expected):
        check_writable(tmp_path / path, folder=folder, what="out")
    assert check_writable(tmp_path / "new" / "deep", folder=True, what="out") == tmp_path / "new" / "deep"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir", "file"]


@pytest.mark.parametrize("url", ["not a url", "127.0.0.1:8333", "ftp://host", "http://", "http://host:99999",
                                 "http://user:secret@host"])
def test_malformed_endpoints_are_refused_without_echoing_credentials(url: str) -> None:
    with pytest.raises(StorageError, match="invalid S3 endpoint URL") as error:
        S3Store("bucket", endpoint_url=url)
    assert "secret" not in str(error.value)


def test_a_read_only_key_passes_the_read_check_and_fails_the_write_check(s3_server: S3Server) -> None:
    reader = s3_server.store("read-only", aws_access_key_id=READ_ONLY_ACCESS_KEY,
                             aws_secret_access_key=READ_ONLY_SECRET_KEY)
    reader.check()
    with pytest.raises(CredentialsError, match="may not write") as error:
        reader.check(write=True)
    assert READ_ONLY_SECRET_KEY not in str(error.value)
    writer = s3_server.store("read-write")
    writer.check(write=True)
    assert not [k for k in s3_server.all_keys() if k.startswith(("read-only/", "read-write/"))]  # probe removed
