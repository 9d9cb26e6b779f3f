"""Exploration, not a factory command: the palm forces a closed-loop row measures in the 1.8 s initialization, where
the controller follows the reference commands (issued force 0 N before the squeeze or contact), from the closed-loop
evaluation's episode MCAPs.

    .venv/bin/python results/explorations/preroll_palm_force.py .runs/bench_v3eval/mcap box_pickup oracle oracle_teacher

Per row: the mean measured left and right palm force over the initialization, the largest issued force there, and
the share of its samples with the right palm above 5 N."""

import json
import sys
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from opt2vla.evaluation.closed_loop import INITIALIZATION_S
from opt2vla.sim.batched import CONTROL_DT_S

INITIALIZATION_STEPS = round(INITIALIZATION_S / CONTROL_DT_S)


def palm_forces(path: Path) -> np.ndarray:
    """(T, 4) measured left, issued left, measured right, issued right palm force (N) over the whole episode."""
    rows = []
    with open(path, "rb") as stream:
        for _, _, message in make_reader(stream).iter_messages(topics=["/palm_force"]):
            sample = json.loads(message.data)
            rows.append([sample[f"{hand}_palm"][key]
                         for hand in ("left", "right") for key in ("measured", "reference")])
    return np.asarray(rows)


def main(mcap_dir: str, skill: str, *rows: str) -> None:
    for row in rows:
        paths = sorted(Path(mcap_dir).glob(f"{row}_{skill}_*.mcap"))
        runs = [palm_forces(path)[:INITIALIZATION_STEPS] for path in paths]
        left, right = (np.mean([run[:, column].mean() for run in runs]) for column in (0, 2))
        issued = max(run[:, [1, 3]].max() for run in runs)
        pressing = np.mean([(run[:, 2] > 5.0).mean() for run in runs])
        print(f"{row} {skill}: initialization palm force measured left {left:.1f} N, right {right:.1f} N; largest "
              f"issued {issued:.1f} N; right palm above 5 N in {100 * pressing:.0f} % of the samples ({len(runs)} "
              f"episodes)")


if __name__ == "__main__":
    main(*sys.argv[1:])
