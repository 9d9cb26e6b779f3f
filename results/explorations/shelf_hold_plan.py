"""Exploration, not a factory command: re-solve a preset's shelf TO library with a longer hold against the wall
(the last phase of ``opt2vla/trajopt/plans.py``'s ``shelf_plan``, patched in this process), then score the
privileged teacher and the open-loop replay on every trajectory (seed 0, the evaluation's reset noise: task success,
force MAE over the sustained window, falls) and print the closed loop's band ceiling on the new references
(``prompt_band_ceiling.py``). The shelf's strong prompt could not pass its band with the former 2 s hold: the 1.9 s
push at the box's friction force pulled the pooled command below 12 N (``plans.SHELF_HOLD_S`` is now 5 s). Writes
``.runs/shelf_plan/<TAG>/library.parquet`` (for ``dagger_rounds.py SKILL=shelf_push LIBRARY=...``) and ``teacher.json``.

    TAG=hold5 HOLD=5.0 OMP_NUM_THREADS=1 .venv/bin/python results/explorations/shelf_hold_plan.py

Environment: TAG (required), PRESET (local), HOLD (the hold's duration, s; default ``plans.SHELF_HOLD_S``)."""

import dataclasses
import json
import os
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from prompt_band_ceiling import report as band_ceiling

from opt2vla.control.env import ForceTrackingEnv
from opt2vla.control.references import ReferenceLibrary
from opt2vla.control.rollout import replay_actor, run_first_episodes, teacher_actor
from opt2vla.evaluation.force_tracking import EVALUATION_RANDOMIZATION
from opt2vla.trajopt import plans
from opt2vla.trajopt.library import case_groups, solve_group, tables
from schemas.control import ControlEnvConfig, Variant
from schemas.presets import get_preset

tag, preset = os.environ["TAG"], get_preset(os.environ.get("PRESET", "local"))
hold_s = float(os.environ.get("HOLD", plans.SHELF_HOLD_S))
original_plan = plans.shelf_plan


def longer_hold(robot, params, force_n):
    phases = original_plan(robot, params, force_n)
    assert phases[-1].name == "hold"
    return [*phases[:-1], dataclasses.replace(phases[-1], duration_s=hold_s)]


plans.shelf_plan = longer_hold
out = Path(f".runs/shelf_plan/{tag}")
out.mkdir(parents=True, exist_ok=True)
start = time.monotonic()
config = preset.to_generation["shelf_push"]
results = [r for group in case_groups(config) for r in solve_group(group, config.solver)]
knots, _ = tables(results)
pq.write_table(knots, out / "library.parquet")
library = ReferenceLibrary(knots)
print(f"hold {hold_s} s: solved {len(library)} trajectories in {time.monotonic() - start:.0f} s", flush=True)


def score(act) -> dict:
    index = np.arange(len(library))
    env = ForceTrackingEnv("shelf_push", library, Variant.FCT, len(index),
                           ControlEnvConfig(randomization=EVALUATION_RANDOMIZATION), seed=0, trajectories=index)
    try:
        outcomes = run_first_episodes(env, act)
    finally:
        env.close()
    return {"success": float(np.mean([o.success for o in outcomes])),
            "mae_n": float(np.mean([o.mae_n for o in outcomes if o.mae_n is not None])),
            "falls": float(np.mean([o.fell for o in outcomes])),
            "episode_s": float(library.n_knots.max() * library.knot_dt_s)}


summary = {"hold_s": hold_s, "teacher": score(teacher_actor), "replay": score(replay_actor)}
(out / "teacher.json").write_text(json.dumps(summary, indent=1))
print(json.dumps(summary, indent=1))
band_ceiling(library, "shelf_push", tag)
