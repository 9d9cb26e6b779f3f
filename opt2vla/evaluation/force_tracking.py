"""Force tracking of a controller (the paper's Table I): measured vs target palm force over the sustained contact.

Each evaluation episode replays one library trajectory with the controller in the loop and the paper's reset noise
only (no other randomization). The sustained-contact window is where the reference keeps the evaluated hands in
contact at the full target force (after the ramp); for pickup, the final 2 s of holding. Per episode the MAE is the
mean |measured - target| over that window; a skill's result is the mean and std over its episodes.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from opt2vla.control.env import ForceTrackingEnv
from opt2vla.control.references import ReferenceLibrary, ReferenceSample
from opt2vla.sim.batched import CONTROL_DT_S
from schemas.control import ControlEnvConfig, Randomization, Variant

EVALUATED_HANDS = {"wipe": [1], "shelf_push": [1], "box_pickup": [0, 1]}
TARGET_FORCES_N = (5.0, 10.0, 15.0, 20.0)
PICKUP_HOLD_WINDOW_S = 2.0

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


def evaluate_force_tracking(skill: str, variant: Variant, library: ReferenceLibrary,
                            policy: Callable[[torch.Tensor], torch.Tensor], seed: int = 0,
                            targets: tuple[float, ...] | None = TARGET_FORCES_N) -> dict:
    """Every library trajectory at one of ``targets`` (``None``: every level, the full sweep), one episode each."""
    index = evaluation_trajectories(library, targets)
    if index.size == 0:
        raise ValueError(f"the library has no trajectory at the target forces {targets}")
    config = ControlEnvConfig(randomization=EVALUATION_RANDOMIZATION)
    env = ForceTrackingEnv(skill, library, variant, len(index), config, seed=seed, trajectories=index)
    hands = EVALUATED_HANDS[skill]
    n_steps = int(np.ceil(library.duration_s(index).max() / CONTROL_DT_S))
    errors = [[] for _ in index]
    measured = [[] for _ in index]
    alive = np.ones(len(index), dtype=bool)
    fell = np.zeros(len(index), dtype=bool)
    try:
        obs = env.get_observations()
        for step in range(n_steps):
            t = (step + 1) * CONTROL_DT_S
            with torch.inference_mode():
                obs, _, done, extras = env.step(policy(obs["policy"]))
            sensing, ref = env.last_sensing, env.last_reference
            window = sustained_window(skill, ref, library, index, t, hands) & alive
            for e in np.flatnonzero(window):
                force = sensing.palm_force[e, hands]
                errors[e].extend(np.abs(force - library.target_force_n[index[e]]).tolist())
                measured[e].extend(force.tolist())
            ended = done.numpy()
            fell |= alive & ended & ~extras["time_outs"].numpy()  # falls and lost references, not time-outs
            alive &= ~ended  # the first episode of each environment only
    finally:
        env.close()
    episodes = [{"trajectory": int(i), "target_force_n": float(library.target_force_n[i]),
                 "scene": library.scenes[i], "mae_n": float(np.mean(e)) if e else None,
                 "mean_sq_error_n2": float(np.mean(np.square(e))) if e else None, "samples": len(e),
                 "measured_mean_n": float(np.mean(m)) if m else None, "fell": bool(f)}
                for i, e, m, f in zip(index, errors, measured, fell, strict=True)]
    return {"skill": skill, "variant": Variant(variant).value, "records": episodes, **summarize(episodes)}


def summarize(episodes: list[dict]) -> dict:
    """The paper's MAE +- std: of the absolute force error over every sample of the sustained-contact windows
    (pooled over the episodes that reached theirs); the fall rate is over all episodes."""
    scored = [e for e in episodes if e["samples"]]
    n = sum(e["samples"] for e in scored)
    mae = sum(e["mae_n"] * e["samples"] for e in scored) / n if n else None
    mean_sq = sum(e["mean_sq_error_n2"] * e["samples"] for e in scored) / n if n else None
    return {"mae_n": mae, "std_n": float(np.sqrt(max(mean_sq - mae**2, 0.0))) if n else None,
            "episodes": len(episodes), "scored_episodes": len(scored),
            "fall_rate": float(np.mean([e["fell"] for e in episodes])) if episodes else None}


def sustained_window(skill: str, ref: ReferenceSample, library: ReferenceLibrary, index: np.ndarray, t: float,
                     hands: list[int]) -> np.ndarray:
    """Which environments are in their sustained-contact window at time ``t``."""
    at_target = np.all(ref.hand_in_contact[:, hands], axis=1) & np.all(
        np.abs(ref.contact_force_n[:, hands] - library.target_force_n[index, None]) < 1e-6, axis=1)
    if skill == "box_pickup":
        at_target &= t >= library.duration_s(index) - PICKUP_HOLD_WINDOW_S
    return at_target
