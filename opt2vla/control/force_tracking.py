"""Force tracking of a controller (the paper's Table I): measured vs target palm force over the sustained contact.

Each evaluation episode replays one library trajectory with the controller in the loop and the paper's reset noise
only (no other randomization). The sustained-contact window is where the reference keeps the evaluated hands in
contact at the full target force (after the ramp); for pickup, the final 2 s of holding. Per episode the MAE is the
mean |measured - target| over that window; a skill's result is the mean and std over its episodes. Every episode is
also scored by the skill's success test (``opt2vla.skills.success``).
"""

from __future__ import annotations

import numpy as np

from opt2vla.control.env import ForceTrackingEnv
from opt2vla.control.references import ReferenceLibrary
from opt2vla.control.rollout import Actor, run_first_episodes
from schemas.control import ControlEnvConfig, Randomization, Variant

TARGET_FORCES_N = (5.0, 10.0, 15.0, 20.0)

EVALUATION_RANDOMIZATION = Randomization(
    ref_ee_pos_std_m=0.0, ref_contact_force_std_n=0.0, joint_pos_std_rad=0.0, joint_vel_std_rad_s=0.0,
    base_lin_vel_std_m_s=0.0, base_ang_vel_std_rad_s=0.0, gravity_proj_std=0.0, action_delay_s=(0.0, 0.0),
    motor_strength=(1.0, 1.0), pd_gain_factor=(1.0, 1.0), gravity_factor=(1.0, 1.0), table_height_offset_m=(0.0, 0.0),
)


def evaluation_trajectories(library: ReferenceLibrary, targets: tuple[float, ...] | None = TARGET_FORCES_N
                            ) -> np.ndarray:
    if targets is None:
        return np.arange(len(library))
    return np.flatnonzero(np.isin(library.target_force_n, targets))


def evaluate_force_tracking(skill: str, variant: Variant, library: ReferenceLibrary, act: Actor,
                            controller: str | None = None, seed: int = 0,
                            targets: tuple[float, ...] | None = TARGET_FORCES_N,
                            randomization: Randomization = EVALUATION_RANDOMIZATION) -> dict:
    """Every library trajectory at one of ``targets`` (``None``: every level, the full sweep), one episode each,
    with ``act`` in the loop (a student policy, the teacher or the open-loop replay; ``variant`` sets the
    observation groups and the teacher's loops). ``controller`` names the row (default: the variant)."""
    index = evaluation_trajectories(library, targets)
    if index.size == 0:
        raise ValueError(f"the library has no trajectory at the target forces {targets}")
    env = ForceTrackingEnv(skill, library, variant, len(index), ControlEnvConfig(randomization=randomization),
                           seed=seed, trajectories=index)
    try:
        outcomes = run_first_episodes(env, act)
    finally:
        env.close()
    episodes = [{"trajectory": int(i), "target_force_n": float(library.target_force_n[i]),
                 "scene": library.scenes[i], "mae_n": o.mae_n,
                 "mean_sq_error_n2": float(np.mean(np.square(o.force_errors_n))) if o.force_errors_n else None,
                 "samples": len(o.force_errors_n),
                 "measured_mean_n": float(np.mean(o.measured_n)) if o.measured_n else None,
                 "fell": o.fell, "success": o.success}
                for i, o in zip(index, outcomes, strict=True)]
    return {"skill": skill, "controller": controller or Variant(variant).value, "records": episodes,
            **summarize(episodes)}


def summarize(episodes: list[dict]) -> dict:
    """The paper's MAE +- std: of the absolute force error over every sample of the sustained-contact windows
    (pooled over the episodes that reached theirs); task success and falls are over all episodes."""
    scored = [e for e in episodes if e["samples"]]
    n = sum(e["samples"] for e in scored)
    mae = sum(e["mae_n"] * e["samples"] for e in scored) / n if n else None
    mean_sq = sum(e["mean_sq_error_n2"] * e["samples"] for e in scored) / n if n else None
    return {"mae_n": mae, "std_n": float(np.sqrt(max(mean_sq - mae**2, 0.0))) if n else None,
            "episodes": len(episodes), "scored_episodes": len(scored),
            "success_rate": float(np.mean([e["success"] for e in episodes])) if episodes else None,
            "fall_rate": float(np.mean([e["fell"] for e in episodes])) if episodes else None}
