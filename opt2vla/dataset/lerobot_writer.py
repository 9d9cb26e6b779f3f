"""LeRobot v3.0 datasets written with LeRobot's own writer: one per rollout shard, merged by LeRobot's aggregation.

The shard writer streams camera frames straight into the h264 encoder (LeRobot's ``streaming_encoding``) instead of
LeRobot's default path, which saves every frame as a PNG and encodes the episode from those files afterwards.
LeRobot's streaming encoder is made for live cameras: when its frame queue stays full for 0.1 s it drops the frame
with a warning. Recorded frames come from memory faster than h264 encodes them, so under CPU load frames were lost
(an episode's video one frame shorter than its data). The shard writer therefore uses an unbounded queue (an
episode's frames, at most a few hundred MB) and checks every episode's frame count in the written videos.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterable
from pathlib import Path

import av
import numpy as np

from opt2vla.robot import g1_constants as g1
from schemas.dataset import CAMERA_KEY, DATASET_FPS, ROBOT_TYPE, FrameLayout

G1_LAYOUT = FrameLayout(g1.JOINT_NAMES, g1.ARM_JOINT_NAMES)
"""The frame layout of the G1's shards and releases."""

VIDEO_CODEC = "h264"
UNBOUNDED_QUEUE = 0
"""``queue.Queue``'s maxsize for no bound: the streaming encoder never drops a recorded frame."""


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
                                    streaming_encoding=streaming, encoder_queue_maxsize=UNBOUNDED_QUEUE)
    try:
        for frames, task in episodes:
            keys = [k for k in frames if k != "image"]
            for i in range(len(frames["image"])):
                row = {k: frames[k][i].astype(np.float32) for k in keys}
                dataset.add_frame({CAMERA_KEY: frames["image"][i], **row, "task": task})
            dataset.save_episode()
    finally:
        dataset.finalize()
    check_video_frames(root)
    return root


def check_video_frames(root: Path) -> None:
    """Raise ValueError naming the first episode whose video holds another number of frames than its data rows."""
    from lerobot.datasets.utils import load_episodes, load_info

    if not any((root / "meta" / "episodes").rglob("*.parquet")):
        return  # no episode was saved (a shard whose every slot failed)
    info = load_info(root)
    for ep in load_episodes(root):
        for key in (k for k, f in info["features"].items() if f["dtype"] == "video"):
            video = root / info["video_path"].format(video_key=key, chunk_index=ep[f"videos/{key}/chunk_index"],
                                                     file_index=ep[f"videos/{key}/file_index"])
            found = count_frames(video, ep[f"videos/{key}/from_timestamp"], ep[f"videos/{key}/to_timestamp"],
                                 info["fps"])
            if found != ep["length"]:
                raise ValueError(f"{root}: episode {ep['episode_index']} has {ep['length']} rows but {found} frames "
                                 f"in {video.name} ({key})")


def count_frames(video: Path, from_s: float, to_s: float, fps: int) -> int:
    """The frames of ``video`` shown in [from_s, to_s), counted by their packets (nothing is decoded)."""
    lo, hi = from_s - 0.5 / fps, to_s - 0.5 / fps
    with av.open(str(video)) as container:
        stream = container.streams.video[0]
        return sum(1 for packet in container.demux(stream)
                   if packet.pts is not None and lo <= packet.pts * stream.time_base < hi)


def aggregate(roots: list[Path], repo_ids: list[str], out_root: Path, repo_id: str) -> Path:
    """Merge shard datasets into one with LeRobot's ``aggregate_datasets`` (episodes renumbered in order)."""
    _lerobot()
    from lerobot.datasets.aggregate import aggregate_datasets

    if out_root.exists():
        shutil.rmtree(out_root)
    aggregate_datasets(repo_ids=repo_ids, aggr_repo_id=repo_id, roots=roots, aggr_root=out_root)
    check_video_frames(out_root)
    return out_root


def load(root: Path, repo_id: str):
    """The dataset as LeRobot loads it, offline."""
    return _lerobot()(repo_id, root=root)
