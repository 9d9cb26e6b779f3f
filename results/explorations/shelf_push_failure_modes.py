"""Exploration, not a factory command: how the bench shelf teacher fails at 1-10 N under the training randomization.
Per failed episode: the right palm's command offset (base frame, cm), the force command offset (N), the box's
closest wall gap (mm), and for a terminated one when, why (fell / lost reference) and where the base was; then the
success rate where the push command was offset away from the wall (short) and toward it (long).

    OMP_NUM_THREADS=1 .venv/bin/python results/explorations/shelf_push_failure_modes.py .factory/store SEED

Reads the env's per-episode draws (private attributes): an exploration, not an interface."""

import sys

import numpy as np

from opt2vla.control.env import ForceTrackingEnv
from opt2vla.control.rollout import run_first_episodes, teacher_actor
from opt2vla.control.force_tracking import evaluation_trajectories
from opt2vla.skills.shelf_push import wall_gap_m
from schemas.control import ControlEnvConfig, Randomization, Variant
from schemas.presets import get_preset
from tasks.to_generation import existing_library, load_library


def main(store: str, seed: int) -> None:
    library = load_library(existing_library(get_preset("bench").to_generation["shelf_push"], store))
    index = evaluation_trajectories(library, tuple(float(f) for f in range(1, 11)))
    env = ForceTrackingEnv("shelf_push", library, Variant.FCT, len(index),
                           ControlEnvConfig(randomization=Randomization()), seed=seed, trajectories=index)
    palm_offset_cm, force_offset_n = env._ee_command_offset[:, 3:6] * 100, env._force_command_offset[:, 1].copy()
    ended: dict[int, str] = {}

    def why(step: int, s, ref, alive: np.ndarray) -> None:
        fell = (s.base_pos[:, 2] < env.cfg.min_base_height_m) | (-s.projected_gravity[:, 2] < env.cfg.max_tilt_cos)
        lost = np.linalg.norm(s.ee_pos[:, :2] - ref.ee_pos[:, :2], axis=-1).max(axis=1) > env.cfg.max_ee_error_m
        for e in np.flatnonzero(alive & (fell | lost)):
            ended.setdefault(int(e), f"{'fell' if fell[e] else 'lost'} at {step * 0.005:.2f} s, base at "
                                     f"{np.round(s.base_pos[e], 2).tolist()}")

    try:
        outcomes = run_first_episodes(env, teacher_actor, why)
    finally:
        env.close()
    success = np.array([o.success for o in outcomes])
    for e in np.flatnonzero(~success):
        pose = np.asarray(outcomes[e].object_pose)
        gap_mm = wall_gap_m(pose[:, :3], pose[:, 3:]).min() * 1000
        print(f"{library.target_force_n[index[e]]:4.0f} N {library.scenes[index[e]]}: palm offset "
              f"{np.round(palm_offset_cm[e], 1).tolist()} cm, force offset {force_offset_n[e]:+.1f} N, closest gap "
              f"{gap_mm:.1f} mm{', ' + ended[e] if e in ended else ''}")
    short = palm_offset_cm[:, 1] > 0  # base y: away from the right wall
    print(f"success {success.mean():.0%}, falls {np.mean([o.fell for o in outcomes]):.0%} ({len(index)} episodes); "
          f"push command short: {success[short].mean():.0%} of {short.sum()}, long: {success[~short].mean():.0%} "
          f"of {(~short).sum()}")


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]))
