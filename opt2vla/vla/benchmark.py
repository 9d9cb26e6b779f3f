"""VLA planner benchmarks: the latency of one action chunk, and training throughput with cached features.

* Latency: one chunk at batch 1 from a raw chest image and a prompt, as the closed loop asks for it at 5 Hz: the
  vision encoder, the connectors and the action model's Euler steps (the frozen text encoder's output is cached per
  prompt, as a closed loop repeats its prompt; the first call for a prompt is a warm-up).
* Training: samples/s of T-H training steps fed by the cached features, against the same steps on the same rows
  fed without the cache: (a) LeRobot's own loader (``LeRobotDataset[i]`` with delta timestamps: what
  ``lerobot-train`` does, one video decode per item) and both encoders, the ``cached_vs_decoded_ratio``; (b) our
  leanest uncached path (a decoder kept open per video file, random frame access, both encoders), the
  ``cached_vs_own_decoder_ratio``: the lower bound of what the cache saves.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from opt2vla.vla.encoders import TextEncoder, VisionEncoder
from opt2vla.vla.features import ReleaseFeatures, episode_frames
from opt2vla.vla.modeling_opt2vla import Opt2VlaPolicy
from opt2vla.vla.samples import (
    ACTION_KEY,
    STATE_KEY,
    TEXT_TOKENS_KEY,
    VISION_TOKENS_KEY,
    ReleaseTable,
    history_deltas,
    make_batch,
)
from opt2vla.vla.threads import torch_threads
from opt2vla.vla.training import policy_config
from schemas.dataset import CAMERA_KEY, DATASET_FPS
from schemas.vla import CHUNK, VlaTrainingConfig

WARMUP = 5


def bench_latency(table: ReleaseTable, config: VlaTrainingConfig, variant: str = "C7", repeats: int = 50,
                  threads: int = 2) -> dict:
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    policy = Opt2VlaPolicy(policy_config(variant, table, config), dataset_stats=table.stats).eval()
    rng = np.random.default_rng(0)
    state = torch.from_numpy(table.state[rng.integers(0, len(table.state), 1)])[:, None].expand(-1, 10, -1)
    times = []
    for i in range(WARMUP + repeats):
        batch = {STATE_KEY: state, "task": ["Pick up the box firmly."],
                 CAMERA_KEY: torch.from_numpy(rng.integers(0, 256, (1, 3, 240, 320), dtype=np.uint8))}
        start = time.perf_counter()
        policy.predict_action_chunk(batch)
        if i >= WARMUP:
            times.append(1000.0 * (time.perf_counter() - start))
    return {"variant": variant, "threads": threads, "repeats": repeats,
            "p50_ms": float(np.percentile(times, 50)), "p95_ms": float(np.percentile(times, 95)),
            "inference_steps": config.model.inference_steps, "width": config.model.width,
            "dit_layers": config.model.dit_layers}


class _DecodingBatches:
    """Training batches without the cache, lean: the rows' frames decoded from open videos, both encoders run."""

    def __init__(self, root, table: ReleaseTable, features: ReleaseFeatures, config: VlaTrainingConfig):
        from torchcodec.decoders import VideoDecoder

        self.table, self.features = table, features
        self.vision = VisionEncoder(config.model.image_size, config.model.vision_tokens).eval()
        self.text = TextEncoder(config.model.text_tokens).eval()
        self.where: dict[int, tuple[VideoDecoder, int]] = {}
        decoders: dict = {}
        for video, first, length, start in episode_frames(root):
            decoder = decoders.setdefault(video, VideoDecoder(str(video)))
            for k in range(length):
                self.where[start + k] = (decoder, first + k)

    @torch.no_grad()
    def __call__(self, rows: np.ndarray, spec) -> dict:
        batch = make_batch(self.table, self.features, rows, spec)
        frames = torch.stack([self.where[int(r)][0].get_frame_at(self.where[int(r)][1]).data for r in rows])
        batch[VISION_TOKENS_KEY] = self.vision(frames)
        batch[TEXT_TOKENS_KEY] = self.text([self.features.prompts[t] for t in self.table.task[rows]])
        return batch


class _LeRobotLoaderBatches:
    """Training batches as LeRobot's own loader gives them: ``LeRobotDataset[i]`` with delta timestamps for the
    state history, the future torques and the action chunk (each item decodes its frame), then both encoders."""

    def __init__(self, root, table: ReleaseTable, features: ReleaseFeatures, config: VlaTrainingConfig, spec):
        from opt2vla.dataset.lerobot_writer import _lerobot

        self.history = history_deltas(spec.history).tolist()
        fps = DATASET_FPS
        deltas = {STATE_KEY: [d / fps for d in [*self.history, *range(1, CHUNK + 1)]],
                  ACTION_KEY: [k / fps for k in range(CHUNK)]}
        self.dataset = _lerobot()("opt2vla/bench", root=root, delta_timestamps=deltas)
        self.table, self.features = table, features
        self.vision = VisionEncoder(config.model.image_size, config.model.vision_tokens).eval()
        self.text = TextEncoder(config.model.text_tokens).eval()

    @torch.no_grad()
    def __call__(self, rows: np.ndarray, spec) -> dict:
        items = [self.dataset[int(r)] for r in rows]
        state = torch.stack([item[STATE_KEY] for item in items])
        pad = torch.stack([item[f"{STATE_KEY}_is_pad"] for item in items])
        n = len(self.history)
        return {STATE_KEY: state[:, :n], ACTION_KEY: torch.stack([item[ACTION_KEY] for item in items]),
                "action_is_pad": torch.stack([item[f"{ACTION_KEY}_is_pad"] for item in items]),
                "future_torque": state[:, n:][..., self.table.torque_columns], "future_torque_is_pad": pad[:, n:],
                VISION_TOKENS_KEY: self.vision(torch.stack([item[CAMERA_KEY] for item in items])),
                TEXT_TOKENS_KEY: self.text([item["task"] for item in items])}


def bench_training(root, table: ReleaseTable, features: ReleaseFeatures, config: VlaTrainingConfig,
                   variant: str = "C7", steps: int = 10) -> dict:
    """The three paths on the training's ``torch_threads``; the cached path also on one thread (what the training
    ran on before it set its threads: ``threads_ratio``)."""
    torch.set_num_threads(config.torch_threads)
    torch.manual_seed(0)
    policy = Opt2VlaPolicy(policy_config(variant, table, config), dataset_stats=table.stats).train()
    optimizer = policy.config.get_optimizer_preset().build(policy.get_optim_params())
    rng = np.random.default_rng(0)
    row_batches = [rng.integers(0, len(table.state), config.batch_size) for _ in range(steps + 1)]
    decoding = _DecodingBatches(root, table, features, config)

    def samples_per_s(batch_of) -> float:
        loss, _ = policy(batch_of(row_batches[0], policy.spec))  # warm-up
        start = time.perf_counter()
        for rows in row_batches[1:]:
            loss, _ = policy(batch_of(rows, policy.spec))
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        return steps * config.batch_size / (time.perf_counter() - start)

    cached = samples_per_s(lambda rows, spec: make_batch(table, features, rows, spec))
    with torch_threads(1):
        cached_one_thread = samples_per_s(lambda rows, spec: make_batch(table, features, rows, spec))
    decoded = samples_per_s(decoding)
    loader = samples_per_s(_LeRobotLoaderBatches(root, table, features, config, policy.spec))
    return {"variant": variant, "batch_size": config.batch_size, "steps": steps, "threads": config.torch_threads,
            "cached_samples_per_s": cached, "cached_one_thread_samples_per_s": cached_one_thread,
            "threads_ratio": cached / cached_one_thread, "lerobot_loader_samples_per_s": loader,
            "own_decoder_samples_per_s": decoded, "cached_vs_decoded_ratio": cached / loader,
            "cached_vs_own_decoder_ratio": cached / decoded}
