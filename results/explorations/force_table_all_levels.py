"""Exploration, not a factory command: what `opt2vla eval forces` writes per episode, read over every library
trajectory (1-20 N) and not only the table's 5 / 10 / 15 / 20 N: per skill and controller, task success and falls
at the table's levels, over all trajectories and over 1-10 / 11-20 N, and success *at the force* over all and at
the table's levels (the skill's test passed with the sustained mean within the closed-loop protocol's 5 N of the
target, the DAgger selection's score).

    .venv/bin/python results/explorations/force_table_all_levels.py results/force_tracking_episodes.json

Argument: a `force_tracking_episodes.json` of `opt2vla eval forces`."""

import json
import sys

import numpy as np

from opt2vla.control.training import success_at_force_rate
from opt2vla.control.force_tracking import TARGET_FORCES_N


def share(records: list[dict], key: str) -> str:
    return f"{100 * np.mean([bool(r[key]) for r in records]):.0f} %"


def main(path: str) -> None:
    print("| skill | controller | success (5-20 N) | success (1-20 N) | falls (5-20 / all) | at the force (1-20 N) "
          "| at the force (5-20 N) | success 1-10 / 11-20 N | falls 1-10 / 11-20 N (count) | episodes |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | --- | --- | ---: |")
    for skill, rows in json.loads(open(path).read()).items():
        for controller, result in rows.items():
            every = result["records"]
            table = [r for r in every if r["target_force_n"] in TARGET_FORCES_N]
            low, high = ([r for r in every if (r["target_force_n"] <= 10) == is_low] for is_low in (True, False))
            print(f"| {skill} | {controller} | {share(table, 'success')} | {share(every, 'success')} | "
                  f"{share(table, 'fell')} / {share(every, 'fell')} | {100 * success_at_force_rate(every):.0f} % | "
                  f"{100 * success_at_force_rate(table):.1f} % | {share(low, 'success')} / {share(high, 'success')} | "
                  f"{sum(r['fell'] for r in low)} / {sum(r['fell'] for r in high)} | {len(table)} / {len(every)} |")


if __name__ == "__main__":
    main(*sys.argv[1:])
