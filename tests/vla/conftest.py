"""A smoke release (three short episodes written with the factory's LeRobot writer) and its frozen features."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from opt2vla.dataset.lerobot_writer import G1_LAYOUT, write_episodes
from opt2vla.vla.features import compute_features, load_features
from opt2vla.vla.samples import load_release_table
from schemas.dataset import CAMERA_SHAPE, FrameLayout
from schemas.vla import VlaModelConfig

EPISODES = (("wipe", "gentle", "Wipe the table with gentle pressure.", 4.0),
            ("box_pickup", "strong", "Pick up the box strongly.", 17.0),
            ("wipe", "firm", "Wipe the table with firm pressure.", 10.0))
FRAMES = 40


def _frames(n: int, seed: int, force: float) -> dict[str, np.ndarray]:
    """Smooth images; a state that drifts; actions that follow the state (something to learn)."""
    rng = np.random.default_rng(seed)
    image = np.zeros((n, *CAMERA_SHAPE), dtype=np.uint8)
    for i in range(n):
        image[i, :, :, 0] = np.linspace(0, 255, CAMERA_SHAPE[1])[None, :]
        image[i, 60 + i:100 + i, 80:160] = (30 * seed, 180, 60)
    state = np.cumsum(rng.normal(scale=0.05, size=(n, 78)), axis=0)
    action = np.concatenate([state[:, :12], np.full((n, 2), force)], axis=1)
    return {"image": image, "observation.state": state, "action": action,
            "observation.ee_pos": state[:, :12], "observation.palm_force": np.full((n, 2), force),
            "observation.palm_contact": np.ones((n, 2)), "observation.palm_force_vec": np.zeros((n, 6)),
            "observation.wrist_wrench": np.zeros((n, 12)), "target_force_n": np.full((n, 1), force)}


def write_release(root: Path, layout: FrameLayout = G1_LAYOUT) -> Path:
    episodes = [(_frames(FRAMES, k + 1, force), prompt) for k, (_, _, prompt, force) in enumerate(EPISODES)]
    write_episodes(episodes, root / "lerobot", "test/vla", layout)
    (root / "meta").mkdir()
    records = [{"episode_index": k, "skill": skill, "band": band, "prompt": prompt, "target_force_n": force}
               for k, (skill, band, prompt, force) in enumerate(EPISODES)]
    (root / "meta" / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    return root


@pytest.fixture(scope="session")
def smoke_release(tmp_path_factory: pytest.TempPathFactory) -> Path:
    torch.set_num_threads(1)
    return write_release(tmp_path_factory.mktemp("vla") / "release")


@pytest.fixture(scope="session")
def smoke_features(smoke_release: Path):
    out = smoke_release.parent / "features"
    compute_features(smoke_release / "lerobot", out, VlaModelConfig())
    return load_features(out)


@pytest.fixture(scope="session")
def smoke_table(smoke_release: Path):
    return load_release_table(smoke_release)
