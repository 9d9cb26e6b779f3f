"""Exploration, not a factory command: can the pushing palm's contact force be read from what the actor observes?
The student drives the evaluation's episodes (reset noise only, seed 0, every ``STRIDE``-th trajectory); each step
the right palm's normal force is estimated from the arm's measured joint torques and joint positions alone (a
quasi-static estimate: the torques minus the arm's gravity torques, projected on the palm Jacobian along the
contact normal) and compared with the true sensor force, in the sustained window and during contact overall.
Also printed: the teacher's correction (label - executed action) expressed in newtons along its force direction.

    OMP_NUM_THREADS=1 .venv/bin/python results/explorations/contact_force_estimate.py .factory/store a9d5bbd6 e031dca2 2

Arguments: the store folder, prefixes of the shelf TO library's and the FCT controller's digests, the stride."""

import sys

import mujoco
import numpy as np
from shelf_hold_diagnosis import shelf_student_episodes

from opt2vla.control.env import ForceTrackingEnv
from opt2vla.control.rollout import run_first_episodes, sustained_window
from opt2vla.control.teacher import ARM_JOINTS
from opt2vla.robot import g1_constants as g1
from opt2vla.sim.batched import CONTROL_DT_S, N_ROBOT_QPOS
from opt2vla.skills import get_skill

HAND = 1  # the right hand pushes the box against the right wall


def main(store: str, library_prefix: str, controller_prefix: str, stride: int) -> None:
    library, index, env, student = shelf_student_episodes(store, library_prefix, controller_prefix, stride)
    model = env.sim.model
    data = mujoco.MjData(model)
    site = model.site("right_palm").id
    dofs = 6 + ARM_JOINTS["right"]
    arm_cols = [g1.ARM_JOINT_NAMES.index(j) for j in g1.ARM_JOINT_NAMES if j.startswith("right")]
    normal = np.asarray(get_skill("shelf_push").contact_faces[HAND].normal)
    log: dict[str, list[np.ndarray]] = {"force": [], "estimate": [], "window": [], "contact": [], "ref": [],
                                        "correction_n": []}

    def act(env: ForceTrackingEnv, obs) -> np.ndarray:
        label = env.teacher_action()
        action = student(env, obs).numpy()
        direction = env.teacher._force_direction[:, HAND] / env.teacher.gains.force_integral_per_s  # rad per N
        delta = (label - action)[:, ARM_JOINTS["right"]] * env.cfg.action_scale
        log["correction_n"].append(np.einsum("nj,nj->n", delta, direction)
                                   / np.maximum(np.einsum("nj,nj->n", direction, direction), 1e-12))
        env.teacher_follows(action, np.arange(env.num_envs))
        return action

    def after_step(step: int, s, ref, alive: np.ndarray) -> None:
        qpos = env.sim.qpos()[:, :N_ROBOT_QPOS]
        estimate = np.zeros(len(qpos))
        for e in range(len(qpos)):
            data.qpos[:N_ROBOT_QPOS] = qpos[e]
            data.qvel[:] = 0.0
            mujoco.mj_forward(model, data)
            gravity = data.qfrc_bias[dofs]
            jacp = np.zeros((3, model.nv))
            mujoco.mj_jacSite(model, data, jacp, None, site)
            column = jacp[:, dofs].T @ normal  # joint torques per newton of hand force along the normal
            estimate[e] = (s.arm_torque[e, arm_cols] - gravity) @ column / (column @ column)
        log["force"].append(s.palm_force[:, HAND].copy())
        log["estimate"].append(estimate)
        log["ref"].append(ref.contact_force_n[:, HAND].copy())
        log["contact"].append(ref.hand_in_contact[:, HAND] & alive)
        log["window"].append(sustained_window("shelf_push", ref, library.target_force_n[index],
                                              library.duration_s(index), step * CONTROL_DT_S) & alive)

    run_first_episodes(env, act, after_step)
    env.close()
    force, estimate, window, contact, ref = (np.array(log[k]) for k in ("force", "estimate", "window", "contact",
                                                                       "ref"))
    correction = np.array(log["correction_n"])[: len(window)]
    for name, mask in (("window", window), ("reference contact", contact)):
        f, g = force[mask], estimate[mask]
        sign = np.sign(np.corrcoef(f, g)[0, 1])
        slope, offset = np.polyfit(sign * g, f, 1)
        fit = slope * sign * g + offset
        print(f"{name}: {mask.sum()} steps, true force {f.mean():.1f} +- {f.std():.1f} N, estimate sign {sign:+.0f}, "
              f"r {abs(np.corrcoef(f, g)[0, 1]):.3f}, raw |error| {np.abs(sign * g - f).mean():.2f} N, "
              f"fit f = {slope:.2f} g + {offset:.2f}: |error| {np.abs(fit - f).mean():.2f} N")
    over = force[window] - ref[window]
    print(f"window: measured - reference {over.mean():+.2f} +- {over.std():.2f} N; teacher correction along the "
          f"force direction {correction[window].mean():+.2f} +- {correction[window].std():.2f} N-equivalent")
    for e, i in enumerate(index):
        w = window[:, e]
        if w.any():
            print(f"trajectory {i:3d} target {library.target_force_n[i]:4.1f} N: measured {force[w, e].mean():5.1f}, "
                  f"estimate {estimate[w, e].mean():6.1f}, correction {correction[w, e].mean():+5.1f} N")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]) if len(sys.argv) > 4 else 1)
