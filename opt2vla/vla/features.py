"""The frozen encoders' outputs for a whole release, computed once: vision tokens for every frame (indexed by the
dataset's global ``index``) and text tokens for every task prompt (indexed by ``task_index``).

T-H training then reads these arrays and never decodes video or runs an encoder. Vision tokens are stored as
float16 (the encoder's output precision is not the bottleneck of a 2-core CPU training run; the disk is).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from opt2vla import progress
from opt2vla.vla.encoders import VISION_DIM, TextEncoder, VisionEncoder
from schemas.dataset import CAMERA_KEY
from schemas.vla import VlaModelConfig

VISION_FILE = "vision_tokens.npy"
TEXT_FILE = "text_tokens.npy"
INFO_FILE = "features.json"
BATCH = 64


@dataclass(frozen=True)
class ReleaseFeatures:
    vision: np.ndarray  # (frames, vision tokens, 1280) float16
    text: np.ndarray  # (tasks, text tokens, 384) float32
    prompts: list[str]  # by task_index


def episode_frames(root: Path) -> list[tuple[Path, int, int, int]]:
    """(video file, first frame in the file, length, first global index) per episode of a LeRobot v3.0 dataset."""
    import pandas as pd

    info = json.loads((root / "meta" / "info.json").read_text())
    fps = info["fps"]
    episodes = pd.concat([pd.read_parquet(p) for p in sorted((root / "meta" / "episodes").rglob("*.parquet"))])
    prefix = f"videos/{CAMERA_KEY}/"
    out = []
    for _, e in episodes.sort_values("episode_index").iterrows():
        video = root / info["video_path"].format(video_key=CAMERA_KEY, chunk_index=int(e[prefix + "chunk_index"]),
                                                 file_index=int(e[prefix + "file_index"]))
        out.append((video, round(float(e[prefix + "from_timestamp"]) * fps), int(e["length"]),
                    int(e["dataset_from_index"])))
    return out


def prompts_by_task(root: Path) -> list[str]:
    import pandas as pd

    tasks = pd.read_parquet(root / "meta" / "tasks.parquet")
    return [str(task) for task, _ in sorted(tasks["task_index"].items(), key=lambda kv: int(kv[1]))]


def _decoded_batches(root: Path) -> Iterator[tuple[int, torch.Tensor]]:
    """(first global index, uint8 frames (B, 3, H, W)) over every frame of the dataset, episode by episode."""
    from torchcodec.decoders import VideoDecoder

    decoders: dict[Path, VideoDecoder] = {}
    for video, first, length, start in progress.track(episode_frames(root), description="decoding frames"):
        decoder = decoders.setdefault(video, VideoDecoder(str(video)))
        for offset in range(0, length, BATCH):
            n = min(BATCH, length - offset)
            yield start + offset, decoder.get_frames_in_range(first + offset, first + offset + n).data


def _frame_count(root: Path) -> int:
    return sum(length for _, _, length, _ in episode_frames(root))


@torch.no_grad()
def decode_frames(root: Path, image_size: tuple[int, int]) -> np.ndarray:
    """Every frame, resized to ``image_size``, as uint8 (N, 3, H, W): the images full fine-tuning (C8) feeds its
    encoders (decoded once into memory, not per training step)."""
    frames = np.zeros((_frame_count(root), 3, *image_size), dtype=np.uint8)
    for start, batch in _decoded_batches(root):
        resized = torch.nn.functional.interpolate(batch.float(), size=tuple(image_size), mode="bilinear",
                                                  antialias=True, align_corners=False)
        frames[start:start + len(batch)] = resized.round().clamp(0, 255).to(torch.uint8).numpy()
    return frames


@torch.no_grad()
def compute_features(root: Path, out: Path, config: VlaModelConfig) -> Path:
    """Encode every frame and prompt of the LeRobot dataset at ``root`` into ``out`` (a new folder)."""
    vision = VisionEncoder(config.image_size, config.vision_tokens).eval()
    n_tokens = config.vision_tokens[0] * config.vision_tokens[1]
    tokens = np.zeros((_frame_count(root), n_tokens, VISION_DIM), dtype=np.float16)
    for start, batch in _decoded_batches(root):
        tokens[start:start + len(batch)] = vision(batch).numpy().astype(np.float16)
    prompts = prompts_by_task(root)
    text = TextEncoder(config.text_tokens).eval()(prompts).numpy()
    out.mkdir(parents=True)
    np.save(out / VISION_FILE, tokens)
    np.save(out / TEXT_FILE, text)
    (out / INFO_FILE).write_text(json.dumps({"prompts": prompts, "frames": len(tokens),
                                             "model": config.model_dump(mode="json")}, indent=2))
    return out


def load_features(folder: Path) -> ReleaseFeatures:
    info = json.loads((folder / INFO_FILE).read_text())
    return ReleaseFeatures(vision=np.load(folder / VISION_FILE, mmap_mode="r"), text=np.load(folder / TEXT_FILE),
                           prompts=info["prompts"])
