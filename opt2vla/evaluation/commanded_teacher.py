"""The privileged teacher executing the commands in the controller's observation: a planner's row with a controller
that tracks what it is told.

In the closed loop a planner's commands replace the reference in the student's ``policy`` observation (end-effector
targets in the base frame, palm force references). :func:`commanded_teacher_actor` reads the same columns and hands
them to the teacher (``teacher.py``) in place of the reference's palm targets and forces; the rest of what the
teacher uses (the TO posture and torque feedforward, the contact phases) stays the reference's at that time. A
planner scored through it is scored as if its controller tracked its commands as well as the teacher tracks the
reference: the row separates the planner's failures from the student's.
"""

from __future__ import annotations

import numpy as np
from tensordict import TensorDict

from opt2vla.control.env import ForceTrackingEnv
from opt2vla.control.observations import actor_columns
from opt2vla.geometry import quat_to_matrix


def commanded_teacher_actor(env: ForceTrackingEnv, obs: TensorDict) -> np.ndarray:
    """The teacher's action (N, 29) towards the observed commands: palm targets (base frame, read at the current
    base pose) and palm forces from ``obs["policy"]``."""
    columns = actor_columns(env.variant)
    policy = obs["policy"].numpy().astype(float)
    qpos = env.sim.qpos()
    local = policy[:, columns["ref_ee_pos"]].reshape(env.num_envs, -1, 3)
    world = np.einsum("nij,nkj->nki", quat_to_matrix(qpos[:, 3:7]), local) + qpos[:, None, :3]
    return env.teacher_action(world, policy[:, columns["ref_contact_force"]])
