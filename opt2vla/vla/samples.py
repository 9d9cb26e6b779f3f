"""Training samples from a pulled release: state and torque histories, the 16-step action chunk and the future
torques of the auxiliary head, with the frozen features of :mod:`opt2vla.vla.features`.

The frames come from the release's LeRobot dataset (``LeRobotDataset.hf_dataset``: the tabular columns, no video).
Histories and chunks use LeRobot's ``delta_timestamps`` semantics (indices clamped at the episode's ends, padded
steps flagged): the first observation is repeated where an episode has no history yet, and chunk steps beyond the
episode's end are masked out of the loss. They are gathered here with numpy over the whole table at once, because
one ``LeRobotDataset[i]`` per sample would also decode a video frame that T-H training does not need.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from opt2vla.vla.features import ReleaseFeatures
from schemas.dataset import CAMERA_KEY
from schemas.errors import ConfigError
from schemas.vla import CHUNK, HISTORY_SPACING_FRAMES, VariantSpec

LEROBOT_DIR = "lerobot"
TORQUE_SUFFIX = ".torque"
ACTION_KEY = "action"
STATE_KEY = "observation.state"
VISION_TOKENS_KEY = "observation.vision_tokens"
TEXT_TOKENS_KEY = "observation.text_tokens"


@dataclass(frozen=True)
class ReleaseTable:
    """Every frame of a release, in global ``index`` order."""

    state: np.ndarray  # (N, 78): kinematic state then arm torques
    action: np.ndarray  # (N, 14)
    episode: np.ndarray  # (N,) episode_index
    frame: np.ndarray  # (N,) frame_index
    task: np.ndarray  # (N,) task_index
    episode_start: np.ndarray  # (N,) global index of the episode's first frame
    episode_length: np.ndarray  # (N,)
    torque_columns: np.ndarray  # indices into the state of the measured arm torques
    stats: dict[str, dict[str, np.ndarray]]  # LeRobot's meta/stats.json: mean and std per feature
    episodes: list[dict]  # the release's meta/episodes.jsonl (skill, band, prompt per episode)


def load_release_table(release: Path) -> ReleaseTable:
    """Read a pulled release folder (``opt2vla dataset pull``); a release without arm torques in its state, or
    without actions, is refused with the missing feature named."""
    from opt2vla.dataset.lerobot_writer import load

    root = release / LEROBOT_DIR
    if not (root / "meta" / "info.json").exists():
        raise ConfigError(f"{release} holds no LeRobot dataset ({LEROBOT_DIR}/meta/info.json is missing): pull it "
                          "with `opt2vla dataset pull NAME --to DIR --format lerobot`")
    info = json.loads((root / "meta" / "info.json").read_text())
    features = info["features"]
    for key in (STATE_KEY, ACTION_KEY):
        if key not in features:
            raise ConfigError(f"{release}: the dataset has no {key!r} feature, which the VLA planner needs")
    names = features[STATE_KEY]["names"]
    torque = np.array([i for i, n in enumerate(names) if n.endswith(TORQUE_SUFFIX)])
    if len(torque) == 0:
        raise ConfigError(f"{release}: {STATE_KEY!r} has no '*{TORQUE_SUFFIX}' entries (no measured arm torque); "
                          "the torque variants and the auxiliary head need them")
    table = load(root, "opt2vla/release").hf_dataset.with_format("numpy")
    columns = {k: np.asarray(table[k]) for k in (STATE_KEY, ACTION_KEY, "episode_index", "frame_index",
                                                 "task_index", "index")}
    order = np.argsort(columns["index"])
    columns = {k: v[order] for k, v in columns.items()}
    episode = columns["episode_index"].astype(int)
    _, first, counts = np.unique(episode, return_index=True, return_counts=True)
    start = np.repeat(first, counts)
    stats = {k: {s: np.asarray(v, dtype=np.float32) for s, v in d.items() if s in ("mean", "std")}
             for k, d in json.loads((root / "meta" / "stats.json").read_text()).items() if k in (STATE_KEY, ACTION_KEY)}
    episodes = [json.loads(line) for line in (release / "meta" / "episodes.jsonl").read_text().splitlines() if line]
    return ReleaseTable(state=columns[STATE_KEY].astype(np.float32), action=columns[ACTION_KEY].astype(np.float32),
                        episode=episode, frame=columns["frame_index"].astype(int),
                        task=columns["task_index"].astype(int), episode_start=start,
                        episode_length=np.repeat(counts, counts), torque_columns=torque, stats=stats,
                        episodes=episodes)


def split_episodes(table: ReleaseTable, validation_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Train and validation episode indices, a seeded split by episode (at least one validation episode when
    the fraction is positive)."""
    episodes = np.unique(table.episode)
    shuffled = np.random.default_rng(seed).permutation(episodes)
    n_val = max(1, round(validation_fraction * len(episodes))) if validation_fraction > 0 else 0
    return np.sort(shuffled[n_val:]), np.sort(shuffled[:n_val])


def _offsets(table: ReleaseTable, rows: np.ndarray, deltas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Global rows ``rows + deltas`` clamped to each row's episode, and which were clamped (padding)."""
    frame = table.frame[rows, None] + deltas[None, :]
    last = table.episode_length[rows, None] - 1
    clamped = np.clip(frame, 0, last)
    return table.episode_start[rows, None] + clamped, frame != clamped


def history_deltas(history: int) -> np.ndarray:
    """Frame offsets of a history of ``history`` samples at 200 ms spacing, oldest first, ending at the frame."""
    return -HISTORY_SPACING_FRAMES * np.arange(history - 1, -1, -1)


def make_batch(table: ReleaseTable, features: ReleaseFeatures, rows: np.ndarray, spec: VariantSpec,
               frames: np.ndarray | None = None) -> dict:
    """The policy's training inputs for the frames ``rows`` (raw units; the policy normalizes): the cached vision
    and text tokens, or, with ``frames`` (decoded images, for full fine-tuning), the images and the prompts."""
    hist, _ = _offsets(table, rows, history_deltas(spec.history))
    chunk, chunk_pad = _offsets(table, rows, np.arange(CHUNK))
    future, future_pad = _offsets(table, rows, np.arange(1, CHUNK + 1))
    if frames is None:
        observation = {VISION_TOKENS_KEY: torch.from_numpy(features.vision[rows].astype(np.float32)),
                       TEXT_TOKENS_KEY: torch.from_numpy(features.text[table.task[rows]])}
    else:
        observation = {CAMERA_KEY: torch.from_numpy(frames[rows]),
                       "task": [features.prompts[t] for t in table.task[rows]]}
    return {
        STATE_KEY: torch.from_numpy(table.state[hist]),  # (B, H, 78)
        **observation,
        ACTION_KEY: torch.from_numpy(table.action[chunk]),  # (B, 16, 14)
        "action_is_pad": torch.from_numpy(chunk_pad),
        "future_torque": torch.from_numpy(table.state[future][..., table.torque_columns]),
        "future_torque_is_pad": torch.from_numpy(future_pad),
    }
