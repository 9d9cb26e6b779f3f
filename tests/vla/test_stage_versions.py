"""The VLA stages' behaviour probes against the behaviour recorded for their versions (``tests/stage_behaviour.py``):
the frozen encoders' features of the smoke release, and a few training steps of the paper's planner (C7) on them."""

from __future__ import annotations

import numpy as np

from opt2vla.vla.training import train_variant
from schemas.vla import VlaModelConfig, VlaTrainingConfig
from tests.stage_behaviour import Probe, check_behaviour, sums


def test_vla_features_behave_as_recorded(smoke_features) -> None:
    check_behaviour("vla_features", {"prompts": repr(smoke_features.prompts)} | sums(
        "vision", smoke_features.vision.astype(np.float64)) | sums("text", smoke_features.text))


def test_vla_training_behaves_as_recorded(smoke_table, smoke_features) -> None:
    config = VlaTrainingConfig(steps=4, batch_size=4, eval_every=2, model=VlaModelConfig(width=32, heads=2,
                                                                                         dit_layers=2))
    trained = train_variant(smoke_table, smoke_features, "C7", config)
    probe: Probe = {"validation_episodes": repr(trained.validation_episodes)}
    for name, curve in sorted(trained.curves.items()):
        probe |= sums(f"curve.{name}", np.nan_to_num(np.asarray(curve, dtype=float)))
    for name, value in sorted(trained.offline.items()):
        probe[f"offline.{name}"] = None if value is None else float(value)
    for name, parameter in sorted(trained.policy.state_dict().items()):
        probe |= sums(f"weights.{name}", parameter.detach().double().numpy())
    check_behaviour("vla_training", probe)
