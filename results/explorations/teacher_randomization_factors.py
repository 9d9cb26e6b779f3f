"""Exploration, not a factory command: which factor of the training randomization makes the privileged teacher fail.
Runs the teacher on one skill's trajectories at the given force levels with the evaluation's randomization (reset
noise only) plus one group of the training randomization's factors at a time, then all of them, and prints task
success and falls per row. Answers why bench shelf under `--training-randomization` succeeds 82 % (64 % at 1-10 N).

    OMP_NUM_THREADS=1 .venv/bin/python results/explorations/teacher_randomization_factors.py .factory/store bench \
        shelf_push 1 10

Arguments: the store, the preset whose library is used (its TO stage must have run), the skill, the lowest and
highest force level (N) of the trajectories to run. Seed 0 (the evaluation's); the reset and randomization draws
depend on the batch, which holds exactly these trajectories, so they differ from `opt2vla eval forces`' draws."""

import sys

import numpy as np

from opt2vla.control.rollout import teacher_actor
from opt2vla.control.force_tracking import EVALUATION_RANDOMIZATION, evaluate_force_tracking
from schemas.control import Randomization, Variant
from schemas.presets import get_preset
from tasks.to_generation import existing_library, load_library

TRAINING = Randomization()
FACTOR_GROUPS: dict[str, tuple[str, ...]] = {
    "command offsets": ("ref_ee_pos_std_m", "ref_contact_force_std_n"),
    "observation noise": ("joint_pos_std_rad", "joint_vel_std_rad_s", "base_lin_vel_std_m_s",
                          "base_ang_vel_std_rad_s", "gravity_proj_std"),
    "action delay": ("action_delay_s",),
    "motor strength and PD gains": ("motor_strength", "pd_gain_factor"),
    "gravity": ("gravity_factor",),
    "table height": ("table_height_offset_m",),
}


def main(store: str, preset: str, skill: str, low_n: float, high_n: float) -> None:
    library = load_library(existing_library(get_preset(preset).to_generation[skill], store))
    levels = tuple(float(f) for f in np.unique(library.target_force_n) if low_n <= f <= high_n)
    rows = {"none (reset noise only)": EVALUATION_RANDOMIZATION}
    rows |= {name: EVALUATION_RANDOMIZATION.model_copy(update={f: getattr(TRAINING, f) for f in fields})
             for name, fields in FACTOR_GROUPS.items()}
    rows["all (training randomization)"] = TRAINING
    for name, randomization in rows.items():
        result = evaluate_force_tracking(skill, Variant.FCT, library, teacher_actor, controller="teacher",
                                         targets=levels, randomization=randomization)
        mae = "none sustained" if result["mae_n"] is None else f"{result['mae_n']:.1f} N"
        print(f"{name}: success {result['success_rate']:.0%}, falls {result['fall_rate']:.0%}, force MAE {mae} "
              f"({result['episodes']} episodes at {low_n:g}-{high_n:g} N)", flush=True)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4]), float(sys.argv[5]))
