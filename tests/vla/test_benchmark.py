"""`opt2vla bench vla`'s training measurement on a smoke release: the three paths and the one-thread baseline run
the real training step, and the ratios are reported against them (no timing is asserted)."""

from __future__ import annotations

import torch

from opt2vla.vla.benchmark import bench_training
from opt2vla.vla.threads import torch_threads
from schemas.presets import get_preset


def test_the_training_benchmark_reports_each_path_and_the_threads_ratio(smoke_release, smoke_table,
                                                                         smoke_features) -> None:
    config = get_preset("smoke").vla
    with torch_threads(torch.get_num_threads()):  # the benchmark sets its own: the session's comes back after
        result = bench_training(smoke_release / "lerobot", smoke_table, smoke_features, config, "C7", steps=2)
    assert result["threads"] == config.torch_threads
    for key in ("cached_samples_per_s", "cached_one_thread_samples_per_s", "lerobot_loader_samples_per_s",
                "own_decoder_samples_per_s"):
        assert result[key] > 0, key
    assert result["threads_ratio"] == result["cached_samples_per_s"] / result["cached_one_thread_samples_per_s"]
