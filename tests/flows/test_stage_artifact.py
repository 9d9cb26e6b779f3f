"""The one stage helper every task uses: the digest follows config, upstream and code; a written artifact is found
again under that digest (a cache hit, announced), and an artifact whose writing failed is not."""

from __future__ import annotations

import pytest

from storage import artifact_digest
from tasks.stage import StageArtifact


def _artifact(config: dict, upstream: dict[str, str] | None = None) -> StageArtifact:
    return StageArtifact("release", config, upstream or {"rollouts/wipe/0": "a" * 64})


def test_the_digest_is_the_storage_digest_of_stage_code_config_and_upstream():
    artifact = _artifact({"name": "x"})
    assert artifact.digest == artifact_digest("release", artifact.code_version, {"name": "x"},
                                              {"rollouts/wipe/0": "a" * 64})
    assert _artifact({"name": "y"}).digest != artifact.digest
    assert _artifact({"name": "x"}, {"rollouts/wipe/0": "b" * 64}).digest != artifact.digest


def test_a_written_artifact_is_found_and_announced_and_a_failed_write_leaves_none(tmp_path, capsys):
    store_url = str(tmp_path / "store")
    artifact, failed = _artifact({"name": "x"}), _artifact({"name": "broken"})
    assert artifact.existing(store_url) is None
    with artifact.writer(store_url, seed=3) as writer:
        writer.add_bytes("a.txt", b"hello")
        writer.summary["episodes"] = 2
    ref = artifact.ref(writer.manifest, store_url)
    found = artifact.existing(store_url, announce="g1-force-x")
    assert found == ref and found.digest == artifact.digest and found.summary["episodes"] == 2
    assert f"release: cache hit {artifact.digest[:12]} for g1-force-x" in capsys.readouterr().out

    with pytest.raises(RuntimeError), failed.writer(store_url, seed=3) as writer:
        writer.add_bytes("a.txt", b"half")
        raise RuntimeError("killed mid-write")
    assert failed.existing(store_url) is None
