"""Exploration, not a factory command: per closed-loop row, skill and prompt, the issued and measured palm force
means over the command windows (per hand, averaged over the scenes), how many episodes fail the task gate, and each
episode whose first unmet gate is the mean force (issued -> measured, first hand), from a committed
``closed_loop_episodes.json``.

    .venv/bin/python results/explorations/closed_loop_forces.py results/vla/closed_loop_episodes.json oracle C7
"""

import json
import sys

import numpy as np


def main(episodes_json: str, *rows: str) -> None:
    episodes = json.loads(open(episodes_json).read())
    for row in rows:
        for skill, by_prompt in episodes[row].items():
            for prompt, runs in by_prompt.items():
                issued = np.mean([run["issued_mean_n"] for run in runs if run["issued_mean_n"]], axis=0)
                measured = np.mean([run["measured_mean_n"] for run in runs if run["measured_mean_n"]], axis=0)
                failed = sum(not run["task"] for run in runs)
                issued_n, measured_n = (" / ".join(f"{f:.1f}" for f in means) for means in (issued, measured))
                print(f"{row} {skill} {prompt}: issued {issued_n} N, measured {measured_n} N (per hand), "
                      f"task failed in {failed} of {len(runs)}")
                mean_force = [f"{run['issued_mean_n'][0]:.1f} -> {run['measured_mean_n'][0]:.1f}"
                              for run in runs if run["first_unmet"] == "mean_force"]
                if mean_force:
                    print(f"  mean-force failures ({len(mean_force)}): {', '.join(mean_force)} N")


if __name__ == "__main__":
    main(*sys.argv[1:])
