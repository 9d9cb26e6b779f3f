"""The VLA stage from the CLI on a published (smoke-sized) release: features once, one policy per variant, LeRobot
loads what it wrote, and an unchanged rerun is two cache hits."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch

from opt2vla.vla.modeling_opt2vla import Opt2VlaPolicy
from storage import fetch_artifact, list_artifacts, open_store, write_artifact
from storage.releases import RELEASE_STAGE, publish_release
from tests.vla.conftest import write_release

CLI = [sys.executable, "-m", "cli"]
NAME = "g1-vla-test"


def _publish(folder: Path, store_url: str) -> None:
    store = open_store(store_url)
    with write_artifact(store, stage=RELEASE_STAGE, code_version="0+test", config={"name": NAME}) as writer:
        for path in sorted(p for p in folder.rglob("*") if p.is_file()):
            writer.add_file(path.relative_to(folder).as_posix(), path)
    publish_release(store, NAME, "v1", writer.manifest["digest"], {"episodes": 3})


def _stage(args: list[str], env: dict) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, "stage", "vla", "--preset", "smoke", *args], env=env, capture_output=True,
                          text=True, timeout=900)


def test_stage_vla_trains_each_variant_once_and_caches(prefect_api, tmp_path: Path) -> None:
    store_url = str(tmp_path / "store")
    _publish(write_release(tmp_path / "release"), store_url)
    env = {**os.environ, "PREFECT_API_URL": prefect_api, "OMP_NUM_THREADS": "1"}
    args = ["--release", NAME, "--store", store_url]
    first = _stage(args, env)
    assert first.returncode == 0, first.stderr[-3000:]
    store = open_store(store_url)
    [features] = list_artifacts(store, "vla_features")
    trained = {(m["summary"]["variant"], m["summary"]["seed"]): m for m in list_artifacts(store, "vla_training")}
    assert sorted(trained) == [("C0", 0), ("C7", 0), ("C7", 1)] and features["summary"]["frames"] == 120  # C7: 2 seeds
    seeds = [fetch_artifact(store, "vla_training", trained["C7", k]["digest"], tmp_path / f"s{k}") for k in (0, 1)]
    weights = [Opt2VlaPolicy.from_pretrained(f / "policy").state_dict()["vision_proj.weight"] for f in seeds]
    assert not torch.equal(*weights)  # another training seed: other weights
    trained = {"C0": trained["C0", 0], "C7": trained["C7", 0], "C7@1": trained["C7", 1]}
    assert all(m["upstream"]["vla_features"] == features["digest"] for m in trained.values())

    again = _stage(args, env)
    assert again.returncode == 0, again.stderr[-3000:]
    assert again.stderr.count("cache hit") + again.stdout.count("cache hit") == 4
    assert len(list_artifacts(store, "vla_training")) == 3

    folder = fetch_artifact(store, "vla_training", trained["C7"]["digest"], tmp_path / "c7")
    assert {"policy/config.json", "policy/model.safetensors", "curves.json", "curves.png", "offline.json"} <= {
        p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()}
    policy = Opt2VlaPolicy.from_pretrained(folder / "policy")
    assert policy.config.variant == "C7" and policy.aux_head is not None
    offline = json.loads((folder / "offline.json").read_text())
    assert offline["validation_episodes"] == 1 and np.isfinite(offline["force_mae_n"])
    batch = {"observation.state": torch.zeros(1, 10, 78), "observation.images.chest": torch.zeros(
        1, 3, 240, 320, dtype=torch.uint8), "task": ["Pick up the box gently."]}
    assert policy.select_action(batch).shape == (1, 14)  # raw image and prompt: the encoders run at inference

    offline_run = subprocess.run([*CLI, "eval", "vla-offline", "--preset", "smoke", "--out", str(tmp_path / "res"),
                                  *args], env=env, capture_output=True, text=True, timeout=300)
    assert offline_run.returncode == 0, offline_run.stderr[-2000:]
    table = json.loads((tmp_path / "res" / "vla_offline.json").read_text())
    assert sorted(table) == ["C0", "C7", "C7@1"] and table["C7"]["train_steps"] == 4
    assert table["C7"]["force_mae_n"] == offline["force_mae_n"]
    provenance = json.loads((tmp_path / "res" / "vla_provenance.json").read_text())
    assert provenance["vla_training"]["C7"] == trained["C7"]["digest"]


def test_stage_vla_names_a_missing_release_and_an_unknown_variant(tmp_path: Path) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    missing = _stage(["--release", "nope@v9", "--store", str(tmp_path / "store")], env)
    assert missing.returncode != 0 and "no release 'nope@v9'" in missing.stderr
    assert "Traceback" not in missing.stderr
    unknown = _stage(["--variant", "C9", "--store", str(tmp_path / "store")], env)
    assert unknown.returncode != 0 and "unknown VLA variant 'C9'" in unknown.stderr
    store_url = str(tmp_path / "store2")
    _publish(write_release(tmp_path / "release"), store_url)
    untrained = subprocess.run([*CLI, "eval", "vla-offline", "--preset", "smoke", "--release", NAME, "--store",
                                store_url, "--out", str(tmp_path / "res")], env=env, capture_output=True, text=True)
    assert untrained.returncode == 2 and "no trained VLA C0" in untrained.stderr and "opt2vla stage vla" in (
        untrained.stderr)
