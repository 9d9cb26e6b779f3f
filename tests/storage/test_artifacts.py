"""Content-addressed artifacts (DESIGN §2) on both backends: digests, manifests, atomic commit, verification."""

import hashlib
import json
import os
from datetime import UTC, datetime
from pathlib import Path

import pytest

import storage.local as local
from storage.artifacts import (
    MANIFEST,
    artifact_digest,
    artifact_prefix,
    fetch_artifact,
    find_artifact,
    list_artifacts,
    put_artifact,
    verify_artifact,
    write_artifact,
)
from storage.errors import (
    ArtifactCorruptError,
    ArtifactError,
    ArtifactExistsError,
    ArtifactNotFoundError,
    InvalidKeyError,
    StorageError,
)
from storage.keys import TEMP_MARKER
from storage.local import LocalStore
from storage.s3 import S3Store
from storage.store import ObjectStore
from tests.storage.seaweed import S3Server

STAGE = "to_generation"
CONFIG = {"skill": "wipe", "force_grid_n": [10.0, 20.0], "solver": {"iterations": 200}}
UPSTREAM = {"scenes": "ab" * 32}


def _write(store: ObjectStore, config: dict = CONFIG, **files: bytes) -> str:
    with write_artifact(store, stage=STAGE, code_version="v1", config=config, seed=7, upstream=UPSTREAM) as w:
        for name, data in files.items():
            w.add_bytes(name.replace("__", "/"), data)
        w.summary.update({"trajectories": len(files)})
    return w.digest


def _visible_files(store: ObjectStore) -> list[str]:
    """Every key the store shows; for the local backend also every file on disk, hidden ones included."""
    if isinstance(store, LocalStore):
        return sorted(str(p.relative_to(store.root)) for p in store.root.rglob("*") if p.is_file())
    return store.list()


# --- digests -------------------------------------------------------------------------------------------------------


def test_digest_is_sha256_of_the_canonical_json() -> None:
    canonical = '{"code_version":"v1","config":{"a":1,"b":"\\u00e9"},"stage":"s","upstream":{"up":"x"}}'
    expected = hashlib.sha256(canonical.encode("ascii")).hexdigest()
    assert artifact_digest("s", "v1", {"b": "é", "a": 1}, {"up": "x"}) == expected


def test_digest_is_stable_and_ignores_dict_order() -> None:
    one = artifact_digest(STAGE, "v1", {"a": 1, "b": {"c": 2, "d": 3}}, {"x": "1", "y": "2"})
    two = artifact_digest(STAGE, "v1", {"b": {"d": 3, "c": 2}, "a": 1}, {"y": "2", "x": "1"})
    assert one == two and len(one) == 64


@pytest.mark.parametrize(
    "change",
    [
        {"stage": "rollouts"},
        {"code_version": "v2"},
        {"config": {"skill": "wipe", "force_grid_n": [10.0, 20.5], "solver": {"iterations": 200}}},
        {"config": {"skill": "wipe", "force_grid_n": [20.0, 10.0], "solver": {"iterations": 200}}},
        {"config": {**CONFIG, "solver": {"iterations": "200"}}},
        {"config": {**CONFIG, "extra": None}},
        {"upstream": {"scenes": "cd" * 32}},
        {"upstream": {}},
    ],
)
def test_any_change_changes_the_digest(change: dict) -> None:
    base = {"stage": STAGE, "code_version": "v1", "config": CONFIG, "upstream": UPSTREAM}
    assert artifact_digest(**{**base, **change}) != artifact_digest(**base)


def test_digest_refuses_what_is_not_json_or_not_a_stage() -> None:
    with pytest.raises(ArtifactError, match="not JSON"):
        artifact_digest(STAGE, "v1", {"path": Path("/x")}, {})
    with pytest.raises(InvalidKeyError):
        artifact_digest("a/b", "v1", {}, {})
    with pytest.raises(ArtifactError):
        artifact_digest(STAGE, "v1", {}, {"up": 3})  # type: ignore[dict-item]


# --- writing, finding, verifying ---------------------------------------------------------------------------------


def test_write_find_verify_fetch_round_trip(store: ObjectStore, tmp_path: Path) -> None:
    big = os.urandom(3000)
    source = tmp_path / "table.parquet"
    source.write_bytes(big)
    digest = artifact_digest(STAGE, "v1", CONFIG, UPSTREAM)
    with write_artifact(
        store, stage=STAGE, digest=digest, code_version="v1", config=CONFIG, seed=7, upstream=UPSTREAM
    ) as w:
        w.add_file("table.parquet", source)
        w.add_bytes("stats/solver.json", b'{"ok": true}')
        w.summary.update({"trajectories": 12})
        assert find_artifact(store, STAGE, digest) is None  # nothing visible before the block ends
    prefix = artifact_prefix(STAGE, digest)
    assert store.list(prefix) == [f"{prefix}/{MANIFEST}", f"{prefix}/stats/solver.json", f"{prefix}/table.parquet"]

    manifest = find_artifact(store, STAGE, digest)
    assert manifest == w.manifest
    assert manifest is not None
    assert {k: manifest[k] for k in ("stage", "digest", "code_version", "config", "seed", "upstream", "summary")} == {
        "stage": STAGE,
        "digest": digest,
        "code_version": "v1",
        "config": CONFIG,
        "seed": 7,
        "upstream": UPSTREAM,
        "summary": {"trajectories": 12},
    }
    assert manifest["files"] == {
        "table.parquet": {"size": 3000, "sha256": hashlib.sha256(big).hexdigest()},
        "stats/solver.json": {"size": 12, "sha256": hashlib.sha256(b'{"ok": true}').hexdigest()},
    }
    created = datetime.fromisoformat(manifest["created_at"])
    assert created.utcoffset() is not None and created.utcoffset().total_seconds() == 0
    assert abs((datetime.now(UTC) - created).total_seconds()) < 300
    assert json.loads(store.get_bytes(f"{prefix}/{MANIFEST}")) == manifest

    assert verify_artifact(store, STAGE, digest) == []
    assert [m["digest"] for m in list_artifacts(store)] == [digest]
    assert [m["digest"] for m in list_artifacts(store, STAGE)] == [digest]
    assert list_artifacts(store, "rollouts") == []

    out = fetch_artifact(store, STAGE, digest, tmp_path / "fetched")
    assert (out / "table.parquet").read_bytes() == big
    assert (out / "stats" / "solver.json").read_bytes() == b'{"ok": true}'
    assert json.loads((out / MANIFEST).read_text()) == manifest


def test_config_is_snapshotted_when_the_writer_is_made(store: ObjectStore) -> None:
    config = {"n": 1}
    with write_artifact(store, stage=STAGE, code_version="v1", config=config) as w:
        config["n"] = 2
    assert find_artifact(store, STAGE, w.digest)["config"] == {"n": 1}  # type: ignore[index]
    assert w.digest == artifact_digest(STAGE, "v1", {"n": 1}, {})


def test_a_digest_that_does_not_match_the_inputs_is_refused(store: ObjectStore) -> None:
    with pytest.raises(ArtifactError, match="does not match"):
        write_artifact(store, stage=STAGE, digest="0" * 64, code_version="v1", config=CONFIG, upstream=UPSTREAM)


def test_an_exception_inside_the_block_commits_nothing(store: ObjectStore, tmp_path: Path) -> None:
    source = tmp_path / "f.bin"
    source.write_bytes(b"data")
    with pytest.raises(RuntimeError, match="solver diverged"):
        with write_artifact(store, stage=STAGE, code_version="v1", config=CONFIG, upstream=UPSTREAM) as w:
            w.add_file("f.bin", source)
            w.add_bytes("g.bin", b"more")
            raise RuntimeError("solver diverged")
    assert find_artifact(store, STAGE, w.digest) is None
    assert list_artifacts(store) == []
    assert _visible_files(store) == []
    assert _write(store, a=b"1") == w.digest
    assert verify_artifact(store, STAGE, w.digest) == []


def test_a_complete_artifact_is_immutable(store: ObjectStore) -> None:
    digest = _write(store, a=b"1")
    with pytest.raises(ArtifactExistsError, match=digest):
        _write(store, a=b"2")
    assert store.get_bytes(f"{artifact_prefix(STAGE, digest)}/a") == b"1"


def test_a_leftover_incomplete_prefix_is_invisible_and_replaced(store: ObjectStore) -> None:
    digest = artifact_digest(STAGE, "v1", CONFIG, UPSTREAM)
    prefix = artifact_prefix(STAGE, digest)
    store.put_bytes(f"{prefix}/a", b"half-written by a killed run")
    store.put_bytes(f"{prefix}/stale/only-in-the-old-run", b"x")
    assert find_artifact(store, STAGE, digest) is None
    assert list_artifacts(store) == []
    assert "no manifest" in verify_artifact(store, STAGE, digest)[0]
    with pytest.raises(ArtifactNotFoundError):
        fetch_artifact(store, STAGE, digest, "/nonexistent-never-created")
    assert _write(store, a=b"fresh") == digest
    assert store.list(prefix) == [f"{prefix}/a", f"{prefix}/{MANIFEST}"]
    assert store.get_bytes(f"{prefix}/a") == b"fresh"
    assert verify_artifact(store, STAGE, digest) == []


def test_a_killed_local_staging_folder_is_ignored(tmp_path: Path) -> None:
    store = LocalStore(tmp_path)
    digest = _write(store, a=b"1")
    leftover = tmp_path / "artifacts" / STAGE / f"{TEMP_MARKER}killed"
    (leftover / "sub").mkdir(parents=True)
    (leftover / MANIFEST).write_text("{}")
    (leftover / "sub" / "x").write_bytes(b"x")
    assert [m["digest"] for m in list_artifacts(store)] == [digest]
    assert all(TEMP_MARKER not in key for key in store.list())


def test_a_failed_local_rename_leaves_no_staging_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    store = LocalStore(tmp_path)

    def disk_full(*args: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(local, "_rename_into_place", disk_full)
    with pytest.raises(OSError, match="No space"):
        _write(store, a=b"1", b=b"2")
    assert [p for p in tmp_path.rglob("*") if p.is_file()] == []


class _FailingSecondPut(S3Store):
    """A real S3 store whose second upload fails, as a dropped connection would."""

    puts = 0

    def _put_bytes(self, key: str, data: bytes) -> None:
        type(self).puts += 1
        if type(self).puts == 2:
            raise StorageError("simulated failure on the second upload")
        super()._put_bytes(key, data)


def test_a_failed_s3_upload_removes_what_was_uploaded(s3_server: S3Server) -> None:
    store = s3_server.store("failing-upload", cls=_FailingSecondPut)
    with pytest.raises(StorageError, match="simulated"):
        _write(store, a=b"1", b=b"2", c=b"3")
    assert _FailingSecondPut.puts == 2
    assert store.list() == []
    assert [k for k in s3_server.all_keys() if k.startswith("failing-upload/")] == []


@pytest.mark.parametrize(
    ("name", "error"),
    [("../escape", InvalidKeyError), ("/abs", InvalidKeyError), ("a//b", InvalidKeyError), (MANIFEST, InvalidKeyError)],
)
def test_file_names_are_validated_like_keys(store: ObjectStore, name: str, error: type[Exception]) -> None:
    with pytest.raises(error):
        with write_artifact(store, stage=STAGE, code_version="v1", config={}) as w:
            w.add_bytes(name, b"x")
    assert _visible_files(store) == []


def test_duplicate_and_clashing_names_are_refused(store: ObjectStore) -> None:
    with write_artifact(store, stage=STAGE, code_version="v1", config={}) as w:
        w.add_bytes("a", b"1")
        with pytest.raises(ArtifactError, match="twice"):
            w.add_bytes("a", b"2")
        with pytest.raises(ArtifactError, match="folder"):
            w.add_bytes("a/b", b"3")
    assert find_artifact(store, STAGE, w.digest)["files"].keys() == {"a"}  # type: ignore[index]
    with pytest.raises(ArtifactError, match="inside"):
        w.add_bytes("late", b"x")


def test_an_unserializable_summary_commits_nothing(store: ObjectStore) -> None:
    with pytest.raises(ArtifactError, match="summary"):
        with write_artifact(store, stage=STAGE, code_version="v1", config={}) as w:
            w.add_bytes("a", b"1")
            w.summary["when"] = datetime.now(UTC)
    assert _visible_files(store) == []


# --- tampering -----------------------------------------------------------------------------------------------------


def _tamper(store: ObjectStore, key: str, new: bytes) -> None:
    """Change a stored file behind the artifact's back (local: edit the file in place)."""
    if isinstance(store, LocalStore):
        store.path(key).write_bytes(new)
    else:
        store.put_bytes(key, new)


def test_one_flipped_byte_is_found_and_named(store: ObjectStore, tmp_path: Path) -> None:
    digest = _write(store, good=b"fine", shards__bad=b"0123456789")
    key = f"{artifact_prefix(STAGE, digest)}/shards/bad"
    data = bytearray(store.get_bytes(key))
    data[4] ^= 0x01
    _tamper(store, key, bytes(data))
    problems = verify_artifact(store, STAGE, digest)
    assert len(problems) == 1 and "sha256 mismatch" in problems[0] and "'shards/bad'" in problems[0]
    with pytest.raises(ArtifactCorruptError, match="shards/bad"):
        fetch_artifact(store, STAGE, digest, tmp_path / "out")
    assert not (tmp_path / "out" / "shards" / "bad").exists()  # a corrupt file never lands in the destination
    assert not (tmp_path / "out" / MANIFEST).exists()


def test_truncated_missing_and_extra_files_are_reported(store: ObjectStore) -> None:
    digest = _write(store, short=b"0123456789", gone=b"x", ok=b"y")
    prefix = artifact_prefix(STAGE, digest)
    _tamper(store, f"{prefix}/short", b"01234")
    store.delete(f"{prefix}/gone")
    store.put_bytes(f"{prefix}/intruder", b"!")
    problems = verify_artifact(store, STAGE, digest)
    assert len(problems) == 3
    assert "missing file 'gone'" in problems[0]
    assert "size mismatch for 'short'" in problems[1] and "10 bytes" in problems[1] and "5 bytes" in problems[1]
    assert "unexpected file 'intruder'" in problems[2]


def test_a_corrupt_manifest_is_reported_not_trusted(store: ObjectStore) -> None:
    digest = _write(store, a=b"1")
    key = f"{artifact_prefix(STAGE, digest)}/{MANIFEST}"
    _tamper(store, key, b"{not json")
    with pytest.raises(ArtifactCorruptError, match="not valid JSON"):
        find_artifact(store, STAGE, digest)
    assert list_artifacts(store) == []
    assert "not valid JSON" in verify_artifact(store, STAGE, digest)[0]
    _tamper(store, key, json.dumps({"stage": STAGE, "digest": digest, "files": {"../../etc/passwd": {}}}).encode())
    with pytest.raises(ArtifactCorruptError, match="bad file name"):
        find_artifact(store, STAGE, digest)


def test_lookups_validate_stage_and_digest(store: ObjectStore) -> None:
    for stage, digest in [("../x", "a" * 64), (STAGE, "short"), (STAGE, "A" * 64), (STAGE, "../" + "a" * 61)]:
        with pytest.raises(InvalidKeyError):
            find_artifact(store, stage, digest)


# --- a fetched artifact put into another store (committed controllers seeding a fresh one) -------------------------


def test_a_fetched_artifact_put_into_another_store_is_found_under_its_digest(store: ObjectStore,
                                                                             tmp_path: Path) -> None:
    source = LocalStore(tmp_path / "source")
    digest = _write(source, **{"policy.pt": b"weights", "curves__train.json": b"{}"})
    folder = fetch_artifact(source, STAGE, digest, tmp_path / "committed")
    manifest, stored = put_artifact(store, folder)
    assert stored and manifest["digest"] == digest
    found, original = find_artifact(store, STAGE, digest), find_artifact(source, STAGE, digest)
    assert found is not None and original is not None
    assert {k: v for k, v in found.items() if k != "created_at"} == {k: v for k, v in original.items()
                                                                     if k != "created_at"}
    assert verify_artifact(store, STAGE, digest) == []
    assert store.get_bytes(f"{artifact_prefix(STAGE, digest)}/curves/train.json") == b"{}"
    assert put_artifact(store, folder) == (found, False)  # a second put leaves the stored one as it is


@pytest.mark.parametrize(("tamper", "error", "message"), [
    ("changed file", ArtifactCorruptError, "does not match its manifest"),
    ("missing file", ArtifactCorruptError, "missing"),
    ("extra file", ArtifactCorruptError, "does not list: notes.txt"),
    ("changed config", ArtifactError, "does not match its inputs"),
    ("no manifest", ArtifactCorruptError, "no readable manifest.json"),
])
def test_a_folder_unlike_its_manifest_is_refused_before_anything_is_stored(
        store: ObjectStore, tmp_path: Path, tamper: str, error: type, message: str) -> None:
    source = LocalStore(tmp_path / "source")
    digest = _write(source, **{"policy.pt": b"weights"})
    folder = fetch_artifact(source, STAGE, digest, tmp_path / "committed")
    manifest = json.loads((folder / MANIFEST).read_text())
    if tamper == "changed file":
        (folder / "policy.pt").write_bytes(b"weightz")
    elif tamper == "missing file":
        (folder / "policy.pt").unlink()
    elif tamper == "extra file":
        (folder / "notes.txt").write_text("not an artifact file")
    elif tamper == "changed config":
        changed = {**manifest, "config": {**manifest["config"], "skill": "shelf_push"}}
        (folder / MANIFEST).write_text(json.dumps(changed))
    else:
        (folder / MANIFEST).unlink()
    with pytest.raises(error, match=message):
        put_artifact(store, folder)
    assert _visible_files(store) == []
