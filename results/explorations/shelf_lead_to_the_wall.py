"""Exploration, not a factory command: does a guarded push whose lead ends at the wall keep the pushes and lose the
shelf student's over-press?

The committed teacher keeps a touching push's target ``push_lead_m`` (2 cm) ahead of the palm until the box is
within 2 mm of the wall, and its palm position integral winds up on that lead to its 3 cm limit; there the label
switches to the force loop, which the student does not observe, and it keeps pressing (+2.2 N over the command on
bench, +7.3 N at 1 N; ``results/README.md``). Leading only after the plan's push ended
(``shelf_lead_after_reference_push.py``) lost the bias and the pushes. Here the teacher uses what it knows, the
box's gap to the wall: the lead is the gap plus ``--margin-mm`` (at most ``push_lead_m``), so it ends at the wall;
the palm integral does not wind up along the push while the lead acts (neither from the lead nor from an executed
student push, :meth:`PrivilegedTeacher.follow`); and the force loop takes over at ``--engage-gap-mm`` (the committed
2 mm, or 0: at the contact). The label just before the contact is a small press, just after it the force loop's.

The teacher is patched in this process only (the factory's code and digests are untouched). Measured on the code
before commit 42a4729; since then the factory's teacher also gates its lead on the plan's push, which this patch
does not undo, so a rerun measures both together. ``--teacher-only``
scores the patched teacher on the full sweep (1-20 N, 200 trajectories), under the evaluation's reset noise and
under the training randomization (whose command offsets leave pushes short); otherwise the bench shelf FCT student
is trained exactly as the stage trains it (seed 0) and scored like ``opt2vla eval forces`` (seed 0, reset noise
only, 5-20 N). Both write ``OUT/force_tracking_episodes.json``, which ``force_bias_by_scene.py`` reads.

    OMP_NUM_THREADS=1 .venv/bin/python results/explorations/shelf_lead_to_the_wall.py .factory/store OUT --teacher-only
    OMP_NUM_THREADS=1 .venv/bin/python results/explorations/shelf_lead_to_the_wall.py .factory/store OUT
    .venv/bin/python results/explorations/force_bias_by_scene.py OUT/force_tracking_episodes.json shelf_push FCT
"""

import argparse
import json
from pathlib import Path

import numpy as np
import torch

import opt2vla.control.teacher as teacher_module
from opt2vla.control.rollout import policy_actor, teacher_actor
from opt2vla.control.training import train_controller
from opt2vla.control.force_tracking import evaluate_force_tracking
from opt2vla.skills.shelf_push import wall_gap_m
from schemas.control import Randomization, Variant
from schemas.presets import get_preset
from tasks.fct_training import kept_imitation_round
from tasks.to_generation import existing_library, load_library

Teacher = teacher_module.PrivilegedTeacher
_committed_action, _committed_integral, _committed_follow = Teacher.action, Teacher._integral, Teacher.follow
_committed_phases = teacher_module.contact_phases


class _Leads:
    """The teacher's gains, except that ``push_lead_m`` is read once per leading hand, in the order the committed
    :meth:`PrivilegedTeacher.action` reads it (environments, then hands)."""

    def __init__(self, gains: teacher_module.TeacherGains, leads: list[float]):
        self._gains, self._leads = gains, iter(leads)

    def __getattr__(self, name: str) -> object:
        return next(self._leads) if name == "push_lead_m" else getattr(self._gains, name)


def _along_push_removed(self, vector: np.ndarray, h: int) -> np.ndarray:
    normal = np.asarray(self.faces[h].normal)
    return vector - (vector @ normal) * normal


def patch_teacher(margin_m: float, engage_gap_m: float) -> None:
    def phases(skill, hand_in_contact, object_qpos):
        in_contact = np.logical_or(*_committed_phases(skill, hand_in_contact, object_qpos))
        engaged = (wall_gap_m(object_qpos[:, 0:3], object_qpos[:, 3:7]) <= engage_gap_m)[:, None]
        return in_contact & engaged, in_contact & ~engaged

    def action(self, robot_qpos, palm_force, ref, object_qpos):
        _, before_engagement = teacher_module.contact_phases(self.skill, ref.hand_in_contact, object_qpos)
        touched = ref.hand_in_contact & (self._touched | (palm_force > self.gains.touch_force_n))
        self._leading = before_engagement & touched
        gap = wall_gap_m(object_qpos[:, 0:3], object_qpos[:, 3:7])
        leads = [min(max(float(gap[e]), 0.0) + margin_m, self.gains.push_lead_m) for e, _ in np.argwhere(self._leading)]
        gains, self.gains = self.gains, _Leads(self.gains, leads)
        try:
            return _committed_action(self, robot_qpos, palm_force, ref, object_qpos)
        finally:
            self.gains = gains

    def integral(self, e, h, error, regulated):
        if getattr(self, "_leading", None) is not None and self._leading[e, h]:
            error = _along_push_removed(self, error, h)
        return _committed_integral(self, e, h, error, regulated)

    def follow(self, executed, ids):
        before = self._position_integral.copy()
        _committed_follow(self, executed, ids)
        for e, h in np.argwhere(getattr(self, "_leading", np.zeros((self.num_envs, 2), dtype=bool))):
            if e in ids:
                after = self._position_integral[e, h]
                self._position_integral[e, h] = before[e, h] + _along_push_removed(self, after - before[e, h], h)

    Teacher.action, Teacher._integral, Teacher.follow = action, integral, follow
    teacher_module.contact_phases = phases


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("store")
    parser.add_argument("out", type=Path)
    parser.add_argument("--margin-mm", type=float, default=5.0, help="the lead beyond the wall gap")
    parser.add_argument("--engage-gap-mm", type=float, default=0.0,
                        help="the wall gap at which the force loop takes over (the committed teacher's: 2 mm)")
    parser.add_argument("--teacher-only", action="store_true", help="score the patched teacher, train nothing")
    args = parser.parse_args()
    patch_teacher(args.margin_mm / 1000, args.engage_gap_mm / 1000)
    preset = get_preset("bench")
    library = load_library(existing_library(preset.to_generation["shelf_push"], args.store))
    args.out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, object] = {"margin_mm": args.margin_mm, "engage_gap_mm": args.engage_gap_mm}
    if args.teacher_only:
        rows = {name: evaluate_force_tracking("shelf_push", Variant.FCT, library, teacher_actor, controller=name,
                                              targets=None, **({"randomization": Randomization()} if dr else {}))
                for name, dr in (("teacher", False), ("teacher_training_randomization", True))}
    else:
        result = train_controller("shelf_push", Variant.FCT, library, preset.fct_settings("shelf_push"), args.out,
                                  seed=0)
        rows = {"FCT": evaluate_force_tracking("shelf_push", Variant.FCT, library,
                                               policy_actor(torch.jit.load(result.policy_jit)))}
        summary["kept_round"] = kept_imitation_round(result.curves)
    (args.out / "force_tracking_episodes.json").write_text(json.dumps({"shelf_push": rows}))
    summary |= {name: {k: v for k, v in row.items() if k != "records"} for name, row in rows.items()}
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
