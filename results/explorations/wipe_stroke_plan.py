"""Exploration, not a factory command: re-solve a preset's wipe TO library with another stroke (amplitude, period,
count; ``opt2vla/trajopt/plans.py`` constants patched in this process) and score the privileged teacher and the
open-loop replay on every trajectory (seed 0, the evaluation's reset noise): task success, force MAE, the longest
stroke and its speed. Writes ``.runs/wipe_plan/<TAG>/library.parquet`` (for ``dagger_rounds.py LIBRARY=...``) and
``teacher.json``.

    TAG=slow HALF=0.06 PERIOD=2.0 STROKES=2 OMP_NUM_THREADS=1 .venv/bin/python results/explorations/wipe_stroke_plan.py

Environment: TAG (required), PRESET (local), HALF (stroke half-amplitude, m), PERIOD (s), STROKES."""

import json
import os
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from opt2vla.control.env import ForceTrackingEnv
from opt2vla.control.references import ReferenceLibrary
from opt2vla.control.rollout import replay_actor, run_first_episodes, teacher_actor
from opt2vla.evaluation.force_tracking import EVALUATION_RANDOMIZATION
from opt2vla.sim.batched import CONTROL_DT_S
from opt2vla.skills.success import CONTACT_THRESHOLD_N
from opt2vla.skills.wipe import wipe_strokes
from opt2vla.trajopt import plans
from opt2vla.trajopt.library import case_groups, solve_group, tables
from schemas.control import ControlEnvConfig, Variant
from schemas.presets import get_preset

tag, preset = os.environ["TAG"], get_preset(os.environ.get("PRESET", "local"))
plans.WIPE_STROKE_HALF_M = float(os.environ.get("HALF", plans.WIPE_STROKE_HALF_M))
plans.WIPE_STROKE_PERIOD_S = float(os.environ.get("PERIOD", plans.WIPE_STROKE_PERIOD_S))
plans.WIPE_STROKES = int(os.environ.get("STROKES", plans.WIPE_STROKES))
out = Path(f".runs/wipe_plan/{tag}")
out.mkdir(parents=True, exist_ok=True)
print(tag, plans.WIPE_STROKE_HALF_M, plans.WIPE_STROKE_PERIOD_S, plans.WIPE_STROKES, flush=True)

start = time.monotonic()
config = preset.to_generation["wipe"]
results = [r for group in case_groups(config) for r in solve_group(group, config.solver)]
knots, stats = tables(results)
pq.write_table(knots, out / "library.parquet")
library = ReferenceLibrary(knots)
print(f"solved {len(library)} trajectories in {time.monotonic() - start:.0f} s", flush=True)


def score(act) -> dict:
    index = np.arange(len(library))
    env = ForceTrackingEnv("wipe", library, Variant.FCT, len(index),
                           ControlEnvConfig(randomization=EVALUATION_RANDOMIZATION), seed=0, trajectories=index)
    try:
        outcomes = run_first_episodes(env, act)
    finally:
        env.close()
    longest, speeds = [], []
    for o in outcomes:
        force, xy = np.asarray(o.palm_force_n)[:, 1], np.asarray(o.ee_pos)[:, 1, :2]
        strokes = wipe_strokes(xy, force > CONTACT_THRESHOLD_N, np.array([1.0, 0.0]))
        longest.append(max([s.length_m for s in strokes], default=0.0))
        speeds.append(float(np.percentile(np.linalg.norm(np.diff(xy, axis=0), axis=1), 95)) / CONTROL_DT_S)
    return {"success": float(np.mean([o.success for o in outcomes])),
            "mae_n": float(np.mean([o.mae_n for o in outcomes if o.mae_n is not None])),
            "falls": float(np.mean([o.fell for o in outcomes])),
            "longest_stroke_cm": [round(x * 100, 1) for x in longest],
            "palm_speed_p95_m_s": float(np.mean(speeds)),
            "episode_s": float(library.n_knots.max() * library.knot_dt_s)}


report = {"half_m": plans.WIPE_STROKE_HALF_M, "period_s": plans.WIPE_STROKE_PERIOD_S, "strokes": plans.WIPE_STROKES,
          "teacher": score(teacher_actor), "replay": score(replay_actor)}
(out / "teacher.json").write_text(json.dumps(report, indent=1))
print(json.dumps({k: (v if not isinstance(v, dict) else {a: b for a, b in v.items() if a != "longest_stroke_cm"})
                  for k, v in report.items()}, indent=1))
