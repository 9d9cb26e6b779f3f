"""Exploration, not a factory command: where a success-gated release lost attempts, and what force its episodes ask
a planner for. Two reads of one release:

1. the failed attempts of a skill by target force (from each rollout shard's `attempts.json`, which the release's
   manifest names as upstream): how many fail at which level, which fell, which never pressed (force MAE equal to
   the target within 0.2 N);
2. per prompt band of the skill, the released episodes' targets and the mean force reference of their `action`
   over the frames where it is above 0.5 N (the hand's larger one), from the pulled LeRobot Parquet: what C7 learns.

    .venv/bin/opt2vla dataset pull g1-force-bench@v7 --to DIR --format lerobot
    .venv/bin/python results/explorations/release_attempts_and_references.py .factory/store g1-force-bench@v7 DIR \
        shelf_push

Arguments: a store, NAME@VERSION, the pulled folder, a skill."""

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from schemas.dataset import FORCE_BANDS
from storage import open_store
from storage.artifacts import artifact_prefix
from storage.releases import release_manifest, resolve_release

FORCE_REF_DIMS = slice(12, 14)  # action: 12 end-effector coordinates, then the two palms' force references


def failed_attempts(store_url: str, release: str, skill: str) -> None:
    store = open_store(store_url)
    upstream = release_manifest(store, resolve_release(store, release))["upstream"]
    attempts = [row for key, digest in upstream.items() if key.startswith(f"rollouts/{skill}/")
                for row in json.loads(store.get_bytes(f"{artifact_prefix('rollouts', digest)}/attempts.json"))]
    failed = sorted((a for a in attempts if not a["success"]), key=lambda a: a["target_force_n"])
    low = [a for a in attempts if a["target_force_n"] <= 5.0]
    print(f"{skill}: {len(failed)} of {len(attempts)} attempts failed; {sum(a in failed for a in low)} of the "
          f"{len(low)} attempts at 1-5 N")
    for a in failed:
        never_pressed = a["force_mae_n"] is not None and abs(a["force_mae_n"] - a["target_force_n"]) < 0.2
        notes = (", fell" if a["fell"] else "") + (", never pressed" if never_pressed else "")
        print(f"  {a['band']:6s} {a['target_force_n']:4.1f} N, slot {a['episode']} attempt {a['attempt']}, "
              f"trajectory {a['trajectory']}{notes}")


def released_references(pulled: Path, skill: str) -> None:
    lerobot = pulled / "lerobot"
    frames = pd.concat(pd.read_parquet(f) for f in sorted((lerobot / "data").rglob("*.parquet")))
    tasks = pd.read_parquet(lerobot / "meta" / "tasks.parquet")
    info = json.loads((lerobot / "meta" / "info.json").read_text())
    assert info["features"]["action"]["names"][FORCE_REF_DIMS] == ["left_palm.force_ref", "right_palm.force_ref"]
    frames["force_ref"] = np.stack(frames["action"].to_numpy())[:, FORCE_REF_DIMS].max(axis=1)
    prompts = {index: prompt for prompt, index in tasks["task_index"].items()}
    frames["prompt"] = frames["task_index"].map(prompts)
    words = {"wipe": "Wipe", "shelf_push": "Push the box", "box_pickup": "Pick up"}
    for band in FORCE_BANDS:
        episodes = frames[frames["prompt"].str.startswith(words[skill]) & frames["prompt"].str.contains(
            {"gentle": "gentl", "firm": "firm", "strong": "strong"}[band])].groupby("episode_index")
        targets = episodes["target_force_n"].first()
        active = episodes["force_ref"].apply(lambda f: f[f > 0.5].mean())
        print(f"{skill} {band}: {len(targets)} episodes, targets {targets.min():.0f}-{targets.max():.0f} N "
              f"(mean {targets.mean():.1f}), force reference over its active frames {active.mean():.1f} N")


if __name__ == "__main__":
    store_url, release, pulled, skill = sys.argv[1:5]
    failed_attempts(store_url, release, skill)
    released_references(Path(pulled), skill)
