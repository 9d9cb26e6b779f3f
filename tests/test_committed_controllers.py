"""The controllers committed under ``results/controllers/`` (so that a fresh store rebuilds a release without
retraining, ``make seed-store``) and the VLA planners under ``results/vla-policies/`` (the weights behind the committed
closed-loop numbers) are complete artifacts addressed by their own inputs, and their policies load and run.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from opt2vla.control.observations import N_JOINTS, group_dims
from opt2vla.vla.encoders import TEXT_DIM, VISION_DIM
from opt2vla.vla.modeling_opt2vla import Opt2VlaPolicy
from opt2vla.vla.samples import STATE_KEY, TEXT_TOKENS_KEY, VISION_TOKENS_KEY
from schemas.control import Variant
from schemas.vla import CHUNK
from storage import LocalStore, find_artifact, put_artifact

RESULTS = Path(__file__).resolve().parents[1] / "results"
COMMITTED = RESULTS / "controllers"
FOLDERS = sorted(path.parent for path in COMMITTED.glob("*/*/manifest.json"))
PLANNERS = sorted(path.parent for path in (RESULTS / "vla-policies").glob("*/*/manifest.json"))


def test_controllers_and_planners_are_committed() -> None:
    assert FOLDERS, f"no committed controller under {COMMITTED}"
    assert PLANNERS, f"no committed VLA planner under {RESULTS / 'vla-policies'}"


def _seed(folder: Path, tmp_path: Path, stage: str) -> dict:
    """``folder`` put into a fresh store (digest checked against its inputs, every file its sha256), found there."""
    store = LocalStore(tmp_path / "store")
    manifest, stored = put_artifact(store, folder)
    assert stored and manifest["stage"] == stage and find_artifact(store, stage, manifest["digest"]) is not None
    return manifest


@pytest.mark.parametrize("folder", FOLDERS, ids=lambda path: f"{path.parent.name}/{path.name}")
def test_a_committed_controller_seeds_a_fresh_store_and_its_policy_acts(folder: Path, tmp_path: Path) -> None:
    manifest = _seed(folder, tmp_path, "fct_training")
    config = manifest["config"]
    assert folder.name == f"{config['skill']}-{config['variant']}"
    assert manifest["summary"]["skill"] == config["skill"]
    policy = torch.jit.load(str(folder / "policy.pt"))
    action = policy(torch.zeros(1, group_dims(Variant(config["variant"]))["policy"]))
    assert action.shape == (1, N_JOINTS) and torch.isfinite(action).all()


@pytest.mark.parametrize("folder", PLANNERS, ids=lambda path: f"{path.parent.name}/{path.name}")
def test_a_committed_planner_seeds_a_fresh_store_and_plans(folder: Path, tmp_path: Path) -> None:
    manifest = _seed(folder, tmp_path, "vla_training")
    assert folder.name == manifest["config"]["variant"] == manifest["summary"]["variant"]
    policy = Opt2VlaPolicy.from_pretrained(folder / "policy").eval()
    assert policy.config.variant == folder.name
    config, state_dim = policy.config, policy.observation_state_mean.numel()
    torch.manual_seed(0)
    batch = {VISION_TOKENS_KEY: torch.zeros(1, config.vision_grid[0] * config.vision_grid[1], VISION_DIM),
             TEXT_TOKENS_KEY: torch.zeros(1, config.text_tokens, TEXT_DIM),
             STATE_KEY: torch.zeros(1, policy.spec.history, state_dim)}
    chunk = policy.predict_action_chunk(batch)  # the frozen encoders' tokens replaced by zeros: no encoder is built
    assert chunk.shape == (1, CHUNK, policy.action_mean.numel()) and torch.isfinite(chunk).all()
