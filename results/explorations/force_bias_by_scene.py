"""Exploration, not a factory command: whether a controller's force error is noise or a bias set by the scene. Per
scene parameter value, the mean over episodes of (sustained mean force − target), and the share of episodes that
hover (sustained mean under a quarter of the target), from what `opt2vla eval forces` writes per episode.

    .venv/bin/python results/explorations/force_bias_by_scene.py results/force_tracking_episodes.json shelf_push FCT

Arguments: a `force_tracking_episodes.json`, a skill, a controller row."""

import json
import sys
from collections import defaultdict

import numpy as np


def main(path: str, skill: str, controller: str) -> None:
    records = [r for r in json.loads(open(path).read())[skill][controller]["records"]
               if r["measured_mean_n"] is not None]
    errors = np.array([r["measured_mean_n"] - r["target_force_n"] for r in records])
    hover = np.array([r["measured_mean_n"] < 0.25 * r["target_force_n"] for r in records])
    print(f"{skill} {controller}: {len(records)} episodes, mean force − target {errors.mean():+.1f} N, "
          f"hovering {hover.mean():.0%}")
    for name in sorted(k for k, v in records[0]["scene"].items() if isinstance(v, float)):
        groups: dict[float, list[int]] = defaultdict(list)
        for i, r in enumerate(records):
            groups[r["scene"][name]].append(i)
        if len(groups) > 1:
            cells = ", ".join(f"{value:g}: {errors[ids].mean():+.1f} N (n {len(ids)})"
                              for value, ids in sorted(groups.items()))
            print(f"  {name}: {cells}")


if __name__ == "__main__":
    main(*sys.argv[1:4])
