"""Exploration, not a factory command: the privileged teacher on the closed-loop evaluation's shelf scenes (the
reference commands through `run_closed_loop`, simulator seed 123, as the `oracle_teacher` row of `opt2vla eval vla`),
with the box's final wall gap per episode: shows a push that stops short of the wall, which the task gate alone
does not explain.

    OMP_NUM_THREADS=1 .venv/bin/python results/explorations/shelf_teacher_closed_loop.py .factory/store local

Arguments: the store, the preset whose shelf library is used (its TO stage must have run)."""

import sys

import numpy as np

from opt2vla.control.rollout import teacher_actor
from opt2vla.evaluation.closed_loop import run_closed_loop
from opt2vla.evaluation.protocol import score_episode
from opt2vla.evaluation.scenes import SIMULATOR_SEED, scene_set
from opt2vla.skills.shelf_push import wall_gap_m
from schemas.presets import get_preset
from tasks.to_generation import existing_library, load_library


def main(store: str, preset: str) -> None:
    library = load_library(existing_library(get_preset(preset).to_generation["shelf_push"], store))
    for band, episodes in scene_set("shelf_push", library).items():
        runs = run_closed_loop("shelf_push", library, teacher_actor, None, episodes, seed=SIMULATOR_SEED)
        scores = [score_episode(run.trace) for run in runs]
        gaps_mm = [1000 * wall_gap_m(r.trace.object_pose[-1:, :3], r.trace.object_pose[-1:, 3:])[0] for r in runs]
        print(f"{band}: task {sum(s.task for s in scores)}/{len(scores)}, joint {sum(s.joint for s in scores)}/"
              f"{len(scores)}, final wall gap (mm) {np.round(gaps_mm, 2).tolist()}", flush=True)


if __name__ == "__main__":
    main(*sys.argv[1:3])
