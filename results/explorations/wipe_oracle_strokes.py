"""Exploration, not a factory command: why the bench wipe ``oracle`` (the FCT student on the reference commands)
passes the closed loop's task gate in 12 of 30 episodes while the same student succeeds in 86 % of Table I's.
The closed loop's scene set runs with the oracle from t = 0 (the initialization's commands are the reference too,
so the physics is the same as in ``opt2vla eval vla``); per episode the longest wipe stroke (the appendix's test:
continuous contact, reversals split strokes) over the whole episode and over the scored part after the 1.8 s
initialization, for the student and the privileged teacher.

    OMP_NUM_THREADS=1 .venv/bin/python results/explorations/wipe_oracle_strokes.py .factory/store acc9466b f4575158

Arguments: the store folder, prefixes of the wipe TO library's and the FCT controller's digests."""

import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch

from opt2vla.control.references import ReferenceLibrary
from opt2vla.control.rollout import policy_actor, teacher_actor
from opt2vla.evaluation import closed_loop
from opt2vla.evaluation.scenes import SIMULATOR_SEED, scene_set
from opt2vla.sim.batched import CONTROL_DT_S
from opt2vla.skills.scene import CONTACT_THRESHOLD_N
from opt2vla.skills.wipe import MIN_STROKE_M, wipe_strokes

RIGHT = 1
SCORED_FROM_S = closed_loop.INITIALIZATION_S
SCORED_FROM = round(SCORED_FROM_S / CONTROL_DT_S)


def longest_stroke_m(ee_pos: np.ndarray, force: np.ndarray) -> float:
    strokes = wipe_strokes(ee_pos[:, RIGHT, :2], force[:, RIGHT] > CONTACT_THRESHOLD_N, np.array([1.0, 0.0]))
    return max((s.length_m for s in strokes), default=0.0)


def main(store: str, library_prefix: str, controller_prefix: str) -> None:
    torch.set_num_threads(1)
    (library_path,) = Path(store, "artifacts", "to_generation").glob(f"{library_prefix}*/library.parquet")
    (policy_path,) = Path(store, "artifacts", "fct_training").glob(f"{controller_prefix}*/policy.pt")
    library = ReferenceLibrary(pq.read_table(library_path))
    closed_loop.INITIALIZATION_S = 0.0  # the whole episode in the trace; the commands are the reference throughout
    student = policy_actor(torch.jit.load(str(policy_path)))
    planned = sorted({e.trajectory for episodes in scene_set("wipe", library).values() for e in episodes})
    for i in planned:
        t = np.arange(0.0, library.duration_s(np.array([i]))[0], CONTROL_DT_S)
        ref = library.sample(np.full(t.size, i), t)
        force = np.where(ref.hand_in_contact, 1.0 + ref.contact_force_n, 0.0)  # the reference's contact phases
        print(f"reference trajectory {i:3d}: longest stroke {longest_stroke_m(ref.ee_pos, force) * 100:4.1f} cm, palm "
              f"x {ref.ee_pos[:, RIGHT, 0][ref.hand_in_contact[:, RIGHT]].min():.3f}-"
              f"{ref.ee_pos[:, RIGHT, 0][ref.hand_in_contact[:, RIGHT]].max():.3f} m in contact")
    for name, controller in (("student", student), ("teacher", teacher_actor)):
        passed, lengths = {"whole": 0, "scored": 0}, {"whole": [], "scored": []}
        for band, episodes in scene_set("wipe", library).items():
            runs = closed_loop.run_closed_loop("wipe", library, controller, None, episodes, seed=SIMULATOR_SEED)
            for episode, run in zip(episodes, runs, strict=True):
                t = run.trace
                whole = longest_stroke_m(t.ee_pos, t.measured_force_n)
                scored = longest_stroke_m(t.ee_pos[SCORED_FROM:], t.measured_force_n[SCORED_FROM:])
                for part, length in (("whole", whole), ("scored", scored)):
                    passed[part] += length >= MIN_STROKE_M
                    lengths[part].append(length * 100)
                duration = library.duration_s(np.array([episode.trajectory]))[0]
                print(f"{name} {band:6s} trajectory {episode.trajectory:3d} "
                      f"({library.target_force_n[episode.trajectory]:4.1f} N, {duration:.1f} s): "
                      f"longest stroke {whole * 100:4.1f} cm whole, {scored * 100:4.1f} cm after "
                      f"{SCORED_FROM_S:.1f} s", flush=True)
        for part, where in (("whole", "over the whole episode"), ("scored", "in the scored part")):
            cm = np.array(lengths[part])
            print(f"{name}: >= 5 cm stroke in {passed[part]} of {cm.size} {where}; longest stroke mean "
                  f"{cm.mean():.1f} cm ({cm.min():.1f}-{cm.max():.1f})")


if __name__ == "__main__":
    main(*sys.argv[1:4])
