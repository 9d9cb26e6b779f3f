"""Exploration, not a factory command: the privileged teacher alone with other force-loop P gains (TeacherGains.force,
0.6 N/N by default), scored by the evaluation protocol (reset noise only, seed 0, the library's trajectories at
5/10/15/20 N). Shows whether a stiffer force loop, which would make DAgger's labels carry larger corrections, keeps
the teacher stable.

    OMP_NUM_THREADS=1 .venv/bin/python results/explorations/teacher_force_gain.py .factory/store 5309240a shelf_push \
        0.6,1.5,3.0

Arguments: the store folder, a prefix of the TO library's digest, the skill, comma-separated gains."""

import sys
from pathlib import Path

import pyarrow.parquet as pq

from opt2vla.control import teacher
from opt2vla.control.references import ReferenceLibrary
from opt2vla.control.rollout import teacher_actor
from opt2vla.control.force_tracking import evaluate_force_tracking
from schemas.control import Variant


def main(store: str, library_prefix: str, skill: str, gains: str) -> None:
    (path,) = Path(store, "artifacts", "to_generation").glob(f"{library_prefix}*/library.parquet")
    library = ReferenceLibrary(pq.read_table(path))
    defaults = list(teacher.PrivilegedTeacher.__init__.__defaults__)
    for gain in (float(g) for g in gains.split(",")):
        # the env builds its teacher with the default gains: replace that default
        defaults[-1] = teacher.TeacherGains(force=gain)
        teacher.PrivilegedTeacher.__init__.__defaults__ = tuple(defaults)
        scored = evaluate_force_tracking(skill, Variant.FCT, library, teacher_actor, controller="teacher", seed=0)
        print(f"force gain {gain}: success {scored['success_rate']:.0%}, force MAE {scored['mae_n']:.2f} "
              f"± {scored['std_n']:.2f} N, falls {scored['fall_rate']:.0%}", flush=True)


if __name__ == "__main__":
    main(*sys.argv[1:5])
