"""Releases on both backends: immutable versions, latest, pull by format with verification and resume, a folder that
holds another dataset is refused, `verify` names a corrupted file."""

import json

import pytest

from storage import write_artifact
from storage.releases import (
    RELEASE_STAGE,
    ReleaseError,
    download_and_load,
    list_releases,
    next_version,
    publish_release,
    pull_release,
    resolve_release,
    verify_release_dir,
)

FILES = {"README.md": b"# card", "meta/episodes.jsonl": b"{}\n", "lerobot/data/file-000.parquet": b"p" * 100,
         "gr00t/meta/modality.json": b"{}", "mcap/episode_000000.mcap": b"m" * 50}


def _release_artifact(store, tag: str) -> str:
    with write_artifact(store, stage=RELEASE_STAGE, code_version="test", config={"tag": tag}, seed=0,
                        upstream={}) as writer:
        for name, data in FILES.items():
            writer.add_bytes(name, data + tag.encode())
    return writer.digest


def test_versions_are_immutable_and_latest_moves(store):
    a, b = _release_artifact(store, "a"), _release_artifact(store, "b")
    publish_release(store, "g1-test", "v1", a, {"episodes": 1})
    with pytest.raises(ReleaseError, match="already exists"):
        publish_release(store, "g1-test", "v1", b, {})
    publish_release(store, "g1-test", "v2", b, {"episodes": 2})
    assert resolve_release(store, "g1-test")["digest"] == b
    assert resolve_release(store, "g1-test@v1")["digest"] == a
    assert [(r["version"], r["latest"]) for r in list_releases(store)] == [("v1", False), ("v2", True)]
    with pytest.raises(ReleaseError, match=r"versions: v1, v2"):
        resolve_release(store, "g1-test@v9")


def test_the_download_hint_names_the_store_and_an_s3_endpoint(store):
    record = publish_release(store, "g1-test", "v1", _release_artifact(store, "a"), {"episodes": 1})
    download, load = download_and_load(record, store)
    endpoint = getattr(store, "endpoint_url", None)
    expected = f"--store {store.url}" + (f" --s3-endpoint-url {endpoint}" if endpoint else "")
    assert download == f"opt2vla dataset pull g1-test@v1 {expected} --to DIR"
    assert ("--s3-endpoint-url" in download) == store.url.startswith("s3://")
    assert load == "LeRobotDataset('opt2vla/g1-test', root='DIR/lerobot')"


def test_the_next_version_follows_the_highest_number_not_the_count(store):
    a, b = _release_artifact(store, "a"), _release_artifact(store, "b")
    assert next_version(store, "g1-test") == "v1"
    publish_release(store, "g1-test", "v3", a, {})  # a store that holds only a later version (the others lost)
    publish_release(store, "g1-test", "rc-1", b, {})
    assert next_version(store, "g1-test") == "v4"
    assert next_version(store, "g1-other") == "v1"


def test_pull_by_format_resumes_and_verify_names_a_corrupted_file(store, tmp_path):
    record = publish_release(store, "g1-test", "v1", _release_artifact(store, "a"), {})
    dest = tmp_path / "pulled"
    counts = pull_release(store, record, dest, ["lerobot"])
    assert counts == {"downloaded": 3, "kept": 0}  # card, metadata and the LeRobot files
    assert (dest / "lerobot/data/file-000.parquet").read_bytes() == b"p" * 100 + b"a"
    assert not (dest / "mcap").exists() and verify_release_dir(dest) == []
    (dest / "lerobot/data/file-000.parquet").unlink()  # an interrupted pull
    assert pull_release(store, record, dest, ["lerobot", "mcap"]) == {"downloaded": 2, "kept": 2}
    (dest / "mcap/episode_000000.mcap").write_bytes(b"x" * 51)
    assert verify_release_dir(dest) == ["sha256 mismatch for 'mcap/episode_000000.mcap' (corrupted or modified)"]


def test_a_folder_holding_another_dataset_is_refused(store, tmp_path):
    one = publish_release(store, "g1-test", "v1", _release_artifact(store, "a"), {})
    two = publish_release(store, "g1-test", "v2", _release_artifact(store, "b"), {})
    pull_release(store, one, tmp_path / "d", ["mcap"])
    before = json.loads((tmp_path / "d/manifest.json").read_text())
    with pytest.raises(ReleaseError, match="holds g1-test@v1, not g1-test@v2"):
        pull_release(store, two, tmp_path / "d", ["mcap"])
    assert json.loads((tmp_path / "d/manifest.json").read_text()) == before
    (tmp_path / "other").mkdir()
    (tmp_path / "other/notes.txt").write_text("mine")
    with pytest.raises(ReleaseError, match="not empty and holds no release"):
        pull_release(store, one, tmp_path / "other", ["mcap"])
    with pytest.raises(ReleaseError, match="unknown format 'zarr'"):
        pull_release(store, one, tmp_path / "e", ["zarr"])


def test_verify_reports_what_an_interrupted_pull_left_and_the_next_pull_removes_it(store, tmp_path):
    from storage.keys import TEMP_MARKER
    from tests.storage.test_store import _dead_pid

    record = publish_release(store, "g1-test", "v1", _release_artifact(store, "a"), {})
    dest = tmp_path / "pulled"
    pull_release(store, record, dest, ["mcap"])
    stray = dest / "mcap" / f"{TEMP_MARKER}{_dead_pid()}-partial"
    stray.write_bytes(b"half a file")
    assert verify_release_dir(dest) == [f"stray partial file 'mcap/{stray.name}' (an interrupted pull; the next pull "
                                        "of this release removes it)"]
    assert pull_release(store, record, dest, ["mcap"]) == {"downloaded": 0, "kept": 3}
    assert not stray.exists() and verify_release_dir(dest) == []
