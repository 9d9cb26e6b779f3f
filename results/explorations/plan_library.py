"""Shared by the plan explorations (``wipe_stroke_plan.py``, ``shelf_hold_plan.py``): re-solve a preset's TO library
for one skill, with whatever plan the caller patched into ``opt2vla.trajopt.plans``, and run a controller on every
trajectory of it (seed 0, the evaluation's reset noise)."""

import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from opt2vla.control.env import ForceTrackingEnv
from opt2vla.control.references import ReferenceLibrary
from opt2vla.control.rollout import run_first_episodes
from opt2vla.control.force_tracking import EVALUATION_RANDOMIZATION
from opt2vla.trajopt.library import case_groups, solve_group, tables
from schemas.control import ControlEnvConfig, Variant


def solve_library(preset, skill: str, out: Path) -> ReferenceLibrary:
    """Solve the preset's grid for ``skill`` and write it to ``out/library.parquet``."""
    start = time.monotonic()
    config = preset.to_generation[skill]
    results = [r for group in case_groups(config) for r in solve_group(group, config.solver)]
    knots, _ = tables(results)
    pq.write_table(knots, out / "library.parquet")
    library = ReferenceLibrary(knots)
    print(f"solved {len(library)} trajectories in {time.monotonic() - start:.0f} s", flush=True)
    return library


def run_every_trajectory(skill: str, library: ReferenceLibrary, act) -> tuple[list, dict]:
    """Each trajectory once with ``act`` in the loop: the episodes' outcomes and their success, force MAE, falls and
    the episode length."""
    index = np.arange(len(library))
    env = ForceTrackingEnv(skill, library, Variant.FCT, len(index),
                           ControlEnvConfig(randomization=EVALUATION_RANDOMIZATION), seed=0, trajectories=index)
    try:
        outcomes = run_first_episodes(env, act)
    finally:
        env.close()
    return outcomes, {"success": float(np.mean([o.success for o in outcomes])),
                      "mae_n": float(np.mean([o.mae_n for o in outcomes if o.mae_n is not None])),
                      "falls": float(np.mean([o.fell for o in outcomes])),
                      "episode_s": float(library.n_knots.max() * library.knot_dt_s)}
