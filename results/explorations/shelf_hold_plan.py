"""Exploration, not a factory command: re-solve a preset's shelf TO library with a longer hold against the wall
(the last phase of ``opt2vla/trajopt/plans.py``'s ``shelf_plan``, patched in this process), then score the
privileged teacher and the open-loop replay on every trajectory (seed 0, the evaluation's reset noise: task success,
force MAE over the sustained window, falls) and print the closed loop's band ceiling on the new references
(``prompt_band_ceiling.py``). The shelf's strong prompt could not pass its band with the former 2 s hold: the 1.9 s
push at the box's friction force pulled the pooled command below 12 N (the hold now runs to the 15 s episode). Writes
``.runs/shelf_plan/<TAG>/library.parquet`` (for ``dagger_rounds.py SKILL=shelf_push LIBRARY=...``) and ``teacher.json``.

    TAG=hold5 HOLD=5.0 OMP_NUM_THREADS=1 .venv/bin/python results/explorations/shelf_hold_plan.py

Environment: TAG (required), PRESET (local), HOLD (the hold's duration, s; default the paper's, to a 15 s episode)."""

import json
import os
from pathlib import Path

from plan_library import run_every_trajectory, solve_library
from prompt_band_ceiling import report as band_ceiling

from opt2vla.control.rollout import replay_actor, teacher_actor
from opt2vla.trajopt import plans
from schemas.presets import get_preset
from schemas.to_generation import SHELF_DURATION_S

tag, preset = os.environ["TAG"], get_preset(os.environ.get("PRESET", "local"))
hold_s = float(os.environ.get("HOLD", SHELF_DURATION_S - plans.SHELF_BEFORE_HOLD_S))
grid = preset.to_generation["shelf_push"].grid.model_copy(update={"duration_s": plans.SHELF_BEFORE_HOLD_S + hold_s})
preset = preset.model_copy(update={"to_generation": {**preset.to_generation, "shelf_push": preset.to_generation[
    "shelf_push"].model_copy(update={"grid": grid})}})
out = Path(f".runs/shelf_plan/{tag}")
out.mkdir(parents=True, exist_ok=True)
library = solve_library(preset, "shelf_push", out)
print(f"hold {hold_s} s", flush=True)


def score(act) -> dict:
    return run_every_trajectory("shelf_push", library, act)[1]


summary = {"hold_s": hold_s, "teacher": score(teacher_actor), "replay": score(replay_actor)}
(out / "teacher.json").write_text(json.dumps(summary, indent=1))
print(json.dumps(summary, indent=1))
band_ceiling(library, "shelf_push", tag)
