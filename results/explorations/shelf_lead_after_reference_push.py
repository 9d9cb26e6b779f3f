"""Exploration, not a factory command: does the shelf student's force bias come from the teacher's guarded push?

Adopted since (commit 42a4729): the teacher's lead is gated this way in ``opt2vla/control/teacher.py``
(``push_still_m_s``), and the factory's bench shelf student scores in the closed loop exactly as this script's
committed student did. On the current code the patch below applies the same gating a second time (not rerun); the
script stays as the record of how the change was found.

The committed teacher keeps a touching push's target ``push_lead_m`` ahead of the palm from the first touch until the
box reaches the wall, so its labels during every push lead the plan; the student, blind to the wall contact, keeps
pressing after it (+2.2 N over the command on bench, `results/README.md`). Here the lead acts only once the
reference push has ended (the reference palm moves less than ``--still-mm-s`` along the push), i.e. only for a push
whose plan stopped short. The teacher is patched in this process only (the factory's code and digests are
untouched); the bench shelf FCT student is trained exactly as the stage trains it (seed 0), then scored like
``opt2vla eval forces`` (seed 0, reset noise only, 5-20 N) into ``OUT/force_tracking_episodes.json``, which
``force_bias_by_scene.py`` reads (the mean signed force error per level and per placement).

    OMP_NUM_THREADS=1 .venv/bin/python results/explorations/shelf_lead_after_reference_push.py .factory/store OUT
    .venv/bin/python results/explorations/force_bias_by_scene.py OUT/force_tracking_episodes.json shelf_push FCT
"""

import argparse
import json
import threading
from pathlib import Path

import numpy as np
import torch

import opt2vla.control.teacher as teacher_module
from opt2vla.control.rollout import policy_actor
from opt2vla.control.training import train_controller
from opt2vla.control.force_tracking import evaluate_force_tracking
from opt2vla.sim.batched import CONTROL_DT_S
from schemas.control import Variant
from schemas.presets import get_preset
from tasks.fct_training import kept_imitation_round
from tasks.to_generation import existing_library, load_library

_committed_phases = teacher_module.contact_phases
_committed_action = teacher_module.PrivilegedTeacher.action
_pushing = threading.local()  # the reference push still moving, per env and hand, of this thread's teacher call


def _phases(skill: str, hand_in_contact: np.ndarray, object_qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    regulated, before_engagement = _committed_phases(skill, hand_in_contact, object_qpos)
    return regulated, before_engagement & ~_pushing.mask


def patch_teacher(still_m_s: float) -> None:
    def action(self, robot_qpos, palm_force, ref, object_qpos):
        palm = ref.ee_pos[:, :2].copy()
        previous = getattr(self, "_previous_reference_palm", palm)
        mask = np.zeros((self.num_envs, 2), dtype=bool)
        for h, face in self.faces.items():
            mask[:, h] = (palm[:, h] - previous[:, h]) @ -np.asarray(face.normal) > still_m_s * CONTROL_DT_S
        self._previous_reference_palm = palm
        _pushing.mask = mask
        return _committed_action(self, robot_qpos, palm_force, ref, object_qpos)

    teacher_module.PrivilegedTeacher.action = action
    teacher_module.contact_phases = _phases


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("store")
    parser.add_argument("out", type=Path)
    parser.add_argument("--still-mm-s", type=float, default=5.0)
    args = parser.parse_args()
    patch_teacher(args.still_mm_s / 1000)
    preset = get_preset("bench")
    library = load_library(existing_library(preset.to_generation["shelf_push"], args.store))
    result = train_controller("shelf_push", Variant.FCT, library, preset.fct_settings("shelf_push"), args.out, seed=0)
    row = evaluate_force_tracking("shelf_push", Variant.FCT, library, policy_actor(torch.jit.load(result.policy_jit)))
    (args.out / "force_tracking_episodes.json").write_text(json.dumps({"shelf_push": {"FCT": row}}))
    summary = {"still_mm_s": args.still_mm_s, "kept_round": kept_imitation_round(result.curves),
               **{k: v for k, v in row.items() if k != "records"}}
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
