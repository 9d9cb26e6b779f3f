"""Exploration, not a factory command: where one DAgger round's wall time goes. Trains a preset's FCT student for
one round on a stored TO library with timers around the round's three phases (collection with the teacher's labels,
the regression, the selection score over every library trajectory) and prints them in seconds.

    OMP_NUM_THREADS=1 .venv/bin/python results/explorations/dagger_round_profile.py .factory/store wipe a5c5c629

Arguments: the store folder, the skill and a prefix of the TO library's digest; PRESET (local) in the environment."""

import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import pyarrow.parquet as pq

import opt2vla.control.training as training
from opt2vla.control.references import ReferenceLibrary
from schemas.control import Variant
from schemas.presets import get_preset

SECONDS: dict[str, float] = {}


def timed(name: str, function: Callable) -> Callable:
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        out = function(*args, **kwargs)
        SECONDS[name] = SECONDS.get(name, 0.0) + time.perf_counter() - start
        return out
    return wrapper


def main(store: str, skill: str, digest_prefix: str) -> None:
    (path,) = Path(store, "artifacts", "to_generation").glob(f"{digest_prefix}*/library.parquet")
    library = ReferenceLibrary(pq.read_table(path))
    preset = get_preset(os.environ.get("PRESET", "local"))
    settings = preset.fct_settings(skill).model_copy(update={"imitation_rounds": 1})
    training.collect_dagger_round = timed("collection", training.collect_dagger_round)
    training._regress = timed("regression", training._regress)
    training.selection_score = timed("selection", training.selection_score)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        training.train_controller(skill, Variant.FCT, library, settings, Path(folder))
    SECONDS["total"] = time.perf_counter() - start
    seconds = {name: round(value, 1) for name, value in SECONDS.items()}
    print(skill, len(library), "trajectories,", settings.num_envs, "envs, seconds:", seconds)


if __name__ == "__main__":
    main(*sys.argv[1:4])
