"""The planner as a LeRobot plugin (``plugins/lerobot_policy_opt2vla``): LeRobot's own training command trains it on
a release, and LeRobot's factories, in an interpreter that has imported nothing of this project, build and load it
from plugin discovery alone."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch

from opt2vla.vla.configuration_opt2vla import Opt2VlaConfig
from opt2vla.vla.modeling_opt2vla import Opt2VlaPolicy
from opt2vla.vla.samples import ACTION_KEY, STATE_KEY, make_batch

REPO = Path(__file__).resolve().parents[2]
COMMITTED_C7 = REPO / "results" / "vla-policies" / "bench" / "C7" / "policy"
SMALL = ("--policy.width=32", "--policy.heads=2", "--policy.dit_layers=2")

LOAD_FROM_DISCOVERY = """
import json, sys
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
from lerobot.policies.factory import get_policy_class, make_policy, make_pre_post_processors
from lerobot.utils.import_utils import register_third_party_plugins

assert not any(name.startswith("opt2vla") for name in sys.modules)
register_third_party_plugins()
root, folders = sys.argv[1], sys.argv[2:]
meta = LeRobotDatasetMetadata("test/vla", root=root)
out = []
for folder in folders:
    config = PreTrainedConfig.from_pretrained(folder)
    config.pretrained_path = folder
    policy = make_policy(config, ds_meta=meta)
    pre, post = make_pre_post_processors(config)
    loaded = get_policy_class(config.type).from_pretrained(folder)
    same = all((a == b).all().item() for a, b in zip(loaded.state_dict().values(), policy.state_dict().values()))
    out.append({"class": type(policy).__name__, "variant": config.variant, "same_weights": same,
                "steps": len(pre.steps) + len(post.steps)})
print(json.dumps(out))
"""


def _env() -> dict[str, str]:
    return {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1", "PYTHONPATH": str(REPO)}


def test_lerobot_train_trains_the_planner_and_the_factories_load_it(smoke_release: Path, tmp_path: Path) -> None:
    out = tmp_path / "train"
    command = [str(Path(sys.executable).parent / "lerobot-train"), "--policy.type=opt2vla_vla", "--policy.variant=C7",
               "--policy.push_to_hub=false", "--policy.device=cpu", *SMALL, "--dataset.repo_id=test/vla",
               f"--dataset.root={smoke_release / 'lerobot'}", "--steps=2", "--batch_size=2", "--num_workers=0",
               "--save_freq=2", "--eval_freq=0", "--wandb.enable=false", f"--output_dir={out}"]
    trained = subprocess.run(command, capture_output=True, text=True, env=_env(), timeout=300)
    assert trained.returncode == 0, trained.stderr[-3000:]
    checkpoint = out / "checkpoints" / "last" / "pretrained_model"
    assert json.loads((checkpoint / "config.json").read_text())["type"] == "opt2vla_vla"

    loaded = subprocess.run([sys.executable, "-c", LOAD_FROM_DISCOVERY, str(smoke_release / "lerobot"),
                             str(checkpoint), str(COMMITTED_C7)], capture_output=True, text=True, env=_env(),
                            timeout=300)
    assert loaded.returncode == 0, loaded.stderr[-3000:]
    checked = json.loads(loaded.stdout.strip().splitlines()[-1])
    assert [c["class"] for c in checked] == ["Opt2VlaPolicy", "Opt2VlaPolicy"]
    assert all(c["variant"] == "C7" and c["same_weights"] and c["steps"] == 4 for c in checked)


def test_the_loader_batch_is_the_factory_batch(smoke_release: Path, smoke_table, smoke_features) -> None:
    """What ``lerobot-train`` feeds the policy (``LeRobotDataset`` at the config's delta indices) splits into the
    same history, action chunk, future torques and padding as the factory's own sampler gives."""
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata

    root = smoke_release / "lerobot"
    config = Opt2VlaConfig(variant="C7", device="cpu", width=32, heads=2, dit_layers=2)
    deltas = resolve_delta_timestamps(config, LeRobotDatasetMetadata("test/vla", root=root))
    dataset = LeRobotDataset("test/vla", root=root, delta_timestamps=deltas)
    rows = np.array([0, 5, 39, 41, 119])  # an episode's start and end (both paddings), the next episode's start
    items = [dataset[int(r)] for r in rows]
    loader = {k: torch.stack([item[k] for item in items]) for k in items[0] if isinstance(items[0][k], torch.Tensor)}
    split = Opt2VlaPolicy(config).split_loader_batch(loader)
    ours = make_batch(smoke_table, smoke_features, rows, config.spec)
    for key in (STATE_KEY, ACTION_KEY, "action_is_pad", "future_torque", "future_torque_is_pad"):
        assert split[key].shape == ours[key].shape, key
        if key.endswith("_is_pad"):
            assert torch.equal(split[key], ours[key]), key
        else:
            torch.testing.assert_close(split[key].float(), ours[key].float(), atol=1e-6, rtol=0, msg=key)
    assert ours["future_torque_is_pad"].any() and ours["action_is_pad"].any()
    assert split["observation.images.chest"].shape == (len(rows), 3, 240, 320)
