"""Exploration, not a factory command: why a shelf FCT student's force error is large while its task succeeds. The
student drives the evaluation's episodes (reset noise only, seed 0, every ``STRIDE``-th trajectory at 5/10/15/20 N);
the privileged teacher labels every state as in a DAgger round (it follows the executed actions). Per episode: when
the box first touches the wall, and over the sustained-contact window the right palm's mean force and the share of
steps in contact (> 0.5 N); then, over all episodes, the teacher's correction (label - executed action, right arm,
action units) in that window and elsewhere.

    OMP_NUM_THREADS=1 .venv/bin/python results/explorations/shelf_hold_diagnosis.py .factory/store 8069f4b2 60e59d0b 2

Arguments: the store folder, prefixes of the shelf TO library's and the FCT controller's digests, the stride."""

import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch

from opt2vla.control.env import ForceTrackingEnv
from opt2vla.control.references import ReferenceLibrary
from opt2vla.control.rollout import policy_actor, run_first_episodes, sustained_window
from opt2vla.control.teacher import ARM_JOINTS
from opt2vla.control.force_tracking import EVALUATION_RANDOMIZATION, evaluation_trajectories
from opt2vla.sim.batched import CONTROL_DT_S
from opt2vla.skills.shelf_push import WALL_CONTACT_GAP_M, wall_gap_m
from schemas.control import ControlEnvConfig, Variant

PUSHING_HAND = 1  # the right hand pushes the box against the right wall


def shelf_student_episodes(store: str, library_prefix: str, controller_prefix: str, stride: int):
    """The stored shelf library, every ``stride``-th evaluation trajectory of it, an evaluation env replaying them
    and the stored FCT student as an actor."""
    torch.set_num_threads(1)
    (library_path,) = Path(store, "artifacts", "to_generation").glob(f"{library_prefix}*/library.parquet")
    (policy_path,) = Path(store, "artifacts", "fct_training").glob(f"{controller_prefix}*/policy.pt")
    library = ReferenceLibrary(pq.read_table(library_path))
    index = evaluation_trajectories(library)[::stride]
    env = ForceTrackingEnv("shelf_push", library, Variant.FCT, len(index),
                           ControlEnvConfig(randomization=EVALUATION_RANDOMIZATION), seed=0, trajectories=index)
    return library, index, env, policy_actor(torch.jit.load(str(policy_path)))


def main(store: str, library_prefix: str, controller_prefix: str, stride: int) -> None:
    library, index, env, student = shelf_student_episodes(store, library_prefix, controller_prefix, stride)
    arm = ARM_JOINTS["right"]
    log: dict[str, list[np.ndarray]] = {"force": [], "gap": [], "window": [], "correction": []}

    def act(env: ForceTrackingEnv, obs) -> np.ndarray:
        label = env.teacher_action()
        action = student(env, obs).numpy()
        env.teacher_follows(action, np.arange(env.num_envs))
        log["correction"].append((label - action)[:, arm])
        return action

    def after_step(step: int, s, ref, alive: np.ndarray) -> None:
        objects = env.last_object_qpos
        log["force"].append(s.palm_force[:, PUSHING_HAND].copy())
        log["gap"].append(wall_gap_m(objects[:, 0:3], objects[:, 3:7]))
        log["window"].append(sustained_window("shelf_push", ref, library.target_force_n[index],
                                              library.duration_s(index), step * CONTROL_DT_S) & alive)

    outcomes = run_first_episodes(env, act, after_step)
    env.close()
    force, gap, window = (np.array(log[k]) for k in ("force", "gap", "window"))
    correction = np.array(log["correction"])[: len(window)]
    hovering = 0
    for e, i in enumerate(index):
        w = window[:, e]
        touch = np.flatnonzero(gap[:, e] <= WALL_CONTACT_GAP_M)
        held = force[w, e].mean() if w.any() else float("nan")
        hovering += bool(held < 0.25 * library.target_force_n[i])
        print(f"trajectory {i:3d} {library.target_force_n[i]:4.1f} N success {outcomes[e].success:d} "
              f"wall touched at {touch[0] * CONTROL_DT_S if touch.size else float('nan'):5.2f} s, "
              f"window from {np.flatnonzero(w)[0] * CONTROL_DT_S if w.any() else float('nan'):5.2f} s: "
              f"palm force {held:5.1f} N, in contact {np.mean(force[w, e] > 0.5) if w.any() else float('nan'):.2f}")
    print(f"{hovering} of {len(index)} episodes hold under a quarter of the target in the window")
    print("teacher correction |label - action|, right arm joints")
    print("  in the window:", np.abs(correction[window]).mean(0).round(3))
    print("  elsewhere:    ", np.abs(correction[~window]).mean(0).round(3))
    print("  signed mean in the window:", correction[window].mean(0).round(3))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]) if len(sys.argv) > 4 else 1)
