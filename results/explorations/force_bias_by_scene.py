"""Exploration, not a factory command: whether a controller's force error and task outcome are noise or set by the
scene. Per scene parameter value and per target force level: the mean over episodes of (sustained mean force −
target), over the episodes that reached their sustained window, and task success and falls over all episodes; overall
also the share of episodes that hover (sustained mean under a quarter of the target). From what `opt2vla eval
forces` writes per episode.

    .venv/bin/python results/explorations/force_bias_by_scene.py results/force_tracking_episodes.json shelf_push FCT

Arguments: a `force_tracking_episodes.json`, a skill, a controller row."""

import json
import sys
from collections import defaultdict

import numpy as np


def main(path: str, skill: str, controller: str) -> None:
    records = json.loads(open(path).read())[skill][controller]["records"]
    mean_n = np.array([np.nan if r["measured_mean_n"] is None else r["measured_mean_n"] for r in records])
    target_n = np.array([r["target_force_n"] for r in records])
    measured, errors = ~np.isnan(mean_n), mean_n - target_n
    success = np.array([r["success"] for r in records])
    fell = np.array([r["fell"] for r in records])
    hover = mean_n[measured] < 0.25 * target_n[measured]
    print(f"{skill} {controller}: {measured.sum()} of {len(records)} episodes sustained, mean force − target "
          f"{errors[measured].mean():+.1f} N, hovering {hover.mean():.0%}, success {success.mean():.0%}, "
          f"falls {fell.mean():.0%}")
    keys = {name: [r["scene"][name] for r in records]
            for name in sorted(k for k, v in records[0]["scene"].items() if isinstance(v, float))}
    keys["target_force_n"] = list(target_n)
    for name, values in keys.items():
        groups: dict[float, list[int]] = defaultdict(list)
        for i, value in enumerate(values):
            groups[value].append(i)
        if len(groups) > 1:
            cells = ", ".join(f"{value:g}: {_bias(errors[ids])}, success {success[ids].mean():.0%}, falls "
                              f"{fell[ids].mean():.0%} (n {measured[ids].sum()}/{len(ids)})"
                              for value, ids in sorted(groups.items()))
            print(f"  {name}: {cells}")


def _bias(errors: np.ndarray) -> str:
    sustained = errors[~np.isnan(errors)]
    return f"{sustained.mean():+.1f} N" if sustained.size else "no sustained window"


if __name__ == "__main__":
    main(*sys.argv[1:4])
