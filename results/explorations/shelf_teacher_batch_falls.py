"""Exploration, not a factory command: do the bench shelf teacher's falls at 1-10 N under the training randomization
depend on the batch? Runs the teacher once on all of the library's trajectories (as `opt2vla eval forces
--no-students --training-randomization` does) or only on those at 1-10 N (as
`teacher_randomization_factors.py` does), and prints the falls and successes among the 1-10 N episodes.

    OMP_NUM_THREADS=1 .venv/bin/python results/explorations/shelf_teacher_batch_falls.py .factory/store SEED all|low

The draws depend on the batch's make-up, so the two batches see other draws of the same distribution."""

import json
import sys

import numpy as np

from opt2vla.control.rollout import teacher_actor
from opt2vla.control.force_tracking import evaluate_force_tracking
from schemas.control import Randomization, Variant
from schemas.presets import get_preset
from tasks.to_generation import existing_library, load_library


def main(store: str, seed: int, batch: str) -> None:
    library = load_library(existing_library(get_preset("bench").to_generation["shelf_push"], store))
    low = tuple(float(f) for f in np.unique(library.target_force_n) if f <= 10)
    result = evaluate_force_tracking("shelf_push", Variant.FCT, library, teacher_actor, controller="teacher",
                                     seed=seed, targets=None if batch == "all" else low,
                                     randomization=Randomization())
    episodes = [e for e in result["records"] if e["target_force_n"] <= 10]
    print(json.dumps({"seed": seed, "batch": batch, "episodes": len(episodes),
                      "falls": sum(e["fell"] for e in episodes), "successes": sum(e["success"] for e in episodes)}))


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3])
