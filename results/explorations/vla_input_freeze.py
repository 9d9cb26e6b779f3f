"""Exploration, not a factory command: which input a trained planner reads its pickup squeeze from.

On the release's held-out episodes (the training split's validation episodes) of box_pickup, at the frames 0.4, 0.6,
0.8 and 1.0 s after the release's command starts to squeeze, the planner's first-step palm force (both hands'
mean) with the true inputs, and with one input replaced by its value 0.3 s *before* the squeeze: the whole state
history (kinematics and arm torques), the chest camera's vision tokens, or both; and with the arm torque columns of
the true history replaced by the episode's first frame's. The input whose earlier value takes the squeeze away is
the one the planner reads the squeeze's moment from (the phase, or the squeeze's own effect on the robot or the
image: an earlier input shows both as not yet there, so this test does not tell them apart); an input it does not
read changes nothing.

    .venv/bin/python results/explorations/vla_input_freeze.py .factory/store bench C7

Arguments: the store folder, the preset, the variant (trained on the preset's latest release)."""

import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

from opt2vla.skills.success import CONTACT_THRESHOLD_N
from opt2vla.vla.features import load_features
from opt2vla.vla.modeling_opt2vla import Opt2VlaPolicy
from opt2vla.vla.samples import STATE_KEY, VISION_TOKENS_KEY, load_release_table, make_batch, split_episodes
from opt2vla.vla.training import FORCE_DIMS
from schemas.dataset import DATASET_FPS
from schemas.presets import get_preset
from schemas.vla import variant_spec
from storage import fetch_artifact, open_store
from storage.releases import resolve_release
from tasks.vla import FEATURES_STAGE, TRAINING_STAGE, _pull, trained_variant

AFTER_S = (0.4, 0.6, 0.8, 1.0)
BEFORE_S = 0.3


def main(store_url: str, preset_name: str, variant: str) -> None:
    preset = get_preset(preset_name)
    store = open_store(store_url)
    release = resolve_release(store, preset.release.name)
    features_ref, trained_ref = trained_variant(preset_name, store_url, release, variant)
    with tempfile.TemporaryDirectory(prefix="input_freeze_") as tmp:
        table = load_release_table(_pull(release, store_url, Path(tmp) / "release"))
        features = load_features(fetch_artifact(store, FEATURES_STAGE, features_ref.digest, Path(tmp) / "features"))
        folder = fetch_artifact(store, TRAINING_STAGE, trained_ref.digest, Path(tmp) / "policy")
        policy = Opt2VlaPolicy.from_pretrained(folder / "policy").eval()
    spec = variant_spec(variant)
    _, validation = split_episodes(table, preset.vla.validation_fraction, preset.vla.seed)
    by_index = {e["episode_index"]: e for e in table.episodes}
    for episode in validation:
        record = by_index[int(episode)]
        if record["skill"] != "box_pickup":
            continue
        rows = np.flatnonzero(table.episode == episode)
        onset = int(np.argmax(table.action[rows][:, FORCE_DIMS].max(axis=1) > CONTACT_THRESHOLD_N))
        late = rows[onset + np.round(np.array(AFTER_S) * DATASET_FPS).astype(int)]
        before = make_batch(table, features, rows[[onset - round(BEFORE_S * DATASET_FPS)]], spec)
        forces = {}
        for frozen in ("none", "state", "vision", "both", "torques"):
            batch = make_batch(table, features, late, spec)
            if frozen in ("state", "both"):
                batch[STATE_KEY][:] = before[STATE_KEY]
            if frozen in ("vision", "both"):
                batch[VISION_TOKENS_KEY][:] = before[VISION_TOKENS_KEY]
            if frozen == "torques":
                batch[STATE_KEY][..., table.torque_columns] = torch.from_numpy(
                    table.state[rows[0], table.torque_columns])
            torch.manual_seed(0)
            with torch.no_grad():
                forces[frozen] = float(policy.predict_action_chunk(batch)[:, 0, FORCE_DIMS].mean())
        commanded = float(table.action[late][:, FORCE_DIMS].mean())
        print(f"{record['band']}: commanded {commanded:.1f} N; predicted with the true inputs {forces['none']:.1f} N, "
              f"frozen before the squeeze: state {forces['state']:.1f}, vision {forces['vision']:.1f}, both "
              f"{forces['both']:.1f}; torques of the first frame {forces['torques']:.1f} N", flush=True)


if __name__ == "__main__":
    main(*sys.argv[1:4])
