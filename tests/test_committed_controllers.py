"""The controllers committed under ``results/controllers/`` (so that a fresh store rebuilds a release without
retraining, ``make seed-store``) are complete artifacts addressed by their own inputs, and their exported policies run.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from opt2vla.control.observations import N_JOINTS, group_dims
from schemas.control import Variant
from storage import LocalStore, find_artifact, put_artifact

COMMITTED = Path(__file__).resolve().parents[1] / "results" / "controllers"
FOLDERS = sorted(path.parent for path in COMMITTED.glob("*/*/manifest.json"))


def test_controllers_are_committed() -> None:
    assert FOLDERS, f"no committed controller under {COMMITTED}"


@pytest.mark.parametrize("folder", FOLDERS, ids=lambda path: f"{path.parent.name}/{path.name}")
def test_a_committed_controller_seeds_a_fresh_store_and_its_policy_acts(folder: Path, tmp_path: Path) -> None:
    store = LocalStore(tmp_path / "store")
    manifest, stored = put_artifact(store, folder)  # checks the digest against its inputs and every file's sha256
    assert stored and find_artifact(store, "fct_training", manifest["digest"]) is not None
    config = manifest["config"]
    assert manifest["stage"] == "fct_training" and folder.name == f"{config['skill']}-{config['variant']}"
    assert manifest["summary"]["skill"] == config["skill"]
    policy = torch.jit.load(str(folder / "policy.pt"))
    action = policy(torch.zeros(1, group_dims(Variant(config["variant"]))["policy"]))
    assert action.shape == (1, N_JOINTS) and torch.isfinite(action).all()
