"""LeRobot v3.0 datasets written with LeRobot's own writer: one per rollout shard, merged by LeRobot's aggregation.

The shard writer streams camera frames straight into the h264 encoder (LeRobot's ``streaming_encoding``) instead of
LeRobot's default path, which saves every frame as a PNG and encodes the episode from those files afterwards.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from schemas.dataset import CAMERA_KEY, DATASET_FPS, ROBOT_TYPE, FrameLayout

VIDEO_CODEC = "h264"


def _lerobot():
    """LeRobot imports ``datasets``, which reads ``HF_HOME`` at import: keep its caches out of the home folder."""
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset


def write_episodes(episodes: Iterable[tuple[dict[str, np.ndarray], str]], root: Path, repo_id: str,
                   layout: FrameLayout, streaming: bool = True) -> Path:
    """Write episodes (frames as in ``RecordedEpisode.frames``, and the task prompt) as a LeRobot v3.0 dataset at
    ``root`` (which must not exist). ``streaming=False`` is LeRobot's default PNG path (the write benchmark)."""
    LeRobotDataset = _lerobot()
    dataset = LeRobotDataset.create(repo_id, fps=DATASET_FPS, features=layout.features(), root=root,
                                    robot_type=ROBOT_TYPE, use_videos=True, vcodec=VIDEO_CODEC,
                                    streaming_encoding=streaming)
    try:
        for frames, task in episodes:
            keys = [k for k in frames if k != "image"]
            for i in range(len(frames["image"])):
                row = {k: frames[k][i].astype(np.float32) for k in keys}
                dataset.add_frame({CAMERA_KEY: frames["image"][i], **row, "task": task})
            dataset.save_episode()
    finally:
        dataset.finalize()
    return root


def aggregate(roots: list[Path], repo_ids: list[str], out_root: Path, repo_id: str) -> Path:
    """Merge shard datasets into one with LeRobot's ``aggregate_datasets`` (episodes renumbered in order)."""
    _lerobot()
    from lerobot.datasets.aggregate import aggregate_datasets

    if out_root.exists():
        shutil.rmtree(out_root)
    aggregate_datasets(repo_ids=repo_ids, aggr_repo_id=repo_id, roots=roots, aggr_root=out_root)
    return out_root


def load(root: Path, repo_id: str):
    """The dataset as LeRobot loads it, offline."""
    return _lerobot()(repo_id, root=root)
