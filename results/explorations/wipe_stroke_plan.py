"""Exploration, not a factory command: re-solve a preset's wipe TO library with another stroke (amplitude, period,
count; ``opt2vla/trajopt/plans.py`` constants patched in this process) and score the privileged teacher and the
open-loop replay on every trajectory (seed 0, the evaluation's reset noise): task success, force MAE, the longest
stroke and its speed. Writes ``.runs/wipe_plan/<TAG>/library.parquet`` (for ``dagger_rounds.py LIBRARY=...``) and
``teacher.json``.

    TAG=slow HALF=0.06 PERIOD=2.0 STROKES=2 OMP_NUM_THREADS=1 .venv/bin/python results/explorations/wipe_stroke_plan.py

Environment: TAG (required), PRESET (local), HALF (stroke half-amplitude, m), PERIOD (s), STROKES."""

import json
import os
from pathlib import Path

import numpy as np
from plan_library import run_every_trajectory, solve_library

from opt2vla.control.rollout import replay_actor, teacher_actor
from opt2vla.sim.batched import CONTROL_DT_S
from opt2vla.skills.success import CONTACT_THRESHOLD_N
from opt2vla.skills.wipe import wipe_strokes
from opt2vla.trajopt import plans
from schemas.presets import get_preset

tag, preset = os.environ["TAG"], get_preset(os.environ.get("PRESET", "local"))
plans.WIPE_STROKE_HALF_M = float(os.environ.get("HALF", plans.WIPE_STROKE_HALF_M))
plans.WIPE_STROKE_PERIOD_S = float(os.environ.get("PERIOD", plans.WIPE_STROKE_PERIOD_S))
plans.WIPE_STROKES = int(os.environ.get("STROKES", plans.WIPE_STROKES))
out = Path(f".runs/wipe_plan/{tag}")
out.mkdir(parents=True, exist_ok=True)
print(tag, plans.WIPE_STROKE_HALF_M, plans.WIPE_STROKE_PERIOD_S, plans.WIPE_STROKES, flush=True)

library = solve_library(preset, "wipe", out)


def score(act) -> dict:
    outcomes, summary = run_every_trajectory("wipe", library, act)
    longest, speeds = [], []
    for o in outcomes:
        force, xy = np.asarray(o.palm_force_n)[:, 1], np.asarray(o.ee_pos)[:, 1, :2]
        strokes = wipe_strokes(xy, force > CONTACT_THRESHOLD_N, np.array([1.0, 0.0]))
        longest.append(max([s.length_m for s in strokes], default=0.0))
        speeds.append(float(np.percentile(np.linalg.norm(np.diff(xy, axis=0), axis=1), 95)) / CONTROL_DT_S)
    return summary | {"longest_stroke_cm": [round(x * 100, 1) for x in longest],
                      "palm_speed_p95_m_s": float(np.mean(speeds))}


report = {"half_m": plans.WIPE_STROKE_HALF_M, "period_s": plans.WIPE_STROKE_PERIOD_S, "strokes": plans.WIPE_STROKES,
          "teacher": score(teacher_actor), "replay": score(replay_actor)}
(out / "teacher.json").write_text(json.dumps(report, indent=1))
print(json.dumps({k: (v if not isinstance(v, dict) else {a: b for a, b in v.items() if a != "longest_stroke_cm"})
                  for k, v in report.items()}, indent=1))
