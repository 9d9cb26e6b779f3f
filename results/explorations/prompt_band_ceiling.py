"""Exploration, not a factory command: the closed-loop band gate a perfectly executed reference would get. For each
trajectory of a stored TO library, the reference's issued palm force at 200 Hz from the start of VLA control
(after the 1.8 s initialization) to the reference's end plus the skill's closed-loop slack, pooled over the
protocol's command windows per evaluated hand, and the scoring bands that pooled mean falls in. The oracle's
commands are exactly these, so a prompt whose scene references all miss its band cannot pass the joint gate for any
controller or planner.

    OMP_NUM_THREADS=1 .venv/bin/python results/explorations/prompt_band_ceiling.py .factory/store shelf_push 8069f4b2

Arguments: the store folder, the skill and a prefix of the TO library's digest."""

import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from opt2vla.control.references import ReferenceLibrary
from opt2vla.evaluation.closed_loop import INITIALIZATION_S, HorizonLibrary
from opt2vla.evaluation.protocol import command_windows, window_mask
from schemas.dataset import in_prompt_band
from opt2vla.evaluation.scenes import BANDS, scene_set
from opt2vla.sim.batched import CONTROL_DT_S
from opt2vla.skills import get_skill


def pooled_issued_means(library: ReferenceLibrary, skill: str, index: int) -> list[float]:
    """Per evaluated hand, the issued force pooled over the command windows of one reference."""
    horizon = HorizonLibrary(library, get_skill(skill).horizon_after_reference_s)
    t = np.arange(INITIALIZATION_S, float(horizon.duration_s(np.array([index]))[0]), CONTROL_DT_S)
    force = horizon.sample(np.full(t.size, index), t).contact_force_n  # (T, 2)
    hands = sorted(get_skill(skill).contact_faces)
    windows = command_windows(force[:, hands].max(axis=1))
    mask = window_mask(windows, t.size)
    return [float(force[mask, h].mean()) if mask.any() else 0.0 for h in hands]


def main(store: str, skill: str, digest_prefix: str) -> None:
    (path,) = Path(store, "artifacts", "to_generation").glob(f"{digest_prefix}*/library.parquet")
    report(ReferenceLibrary(pq.read_table(path)), skill, path.parent.name[:12])


def report(library: ReferenceLibrary, skill: str, name: str) -> None:
    """Print, per target force, the pooled issued mean and the bands it reaches; per prompt, the scene set's
    references inside its band."""
    by_force: dict[float, list[float]] = {}
    for index, target in enumerate(library.target_force_n):
        by_force.setdefault(float(target), []).extend(pooled_issued_means(library, skill, index))
    print(f"{skill} {name}: target force -> pooled issued mean over the windows (N), bands reached")
    for target, means in sorted(by_force.items()):
        mean = float(np.mean(means))
        print(f"  {target:5.1f} N -> {mean:5.2f} N (min {min(means):.2f}, max {max(means):.2f})  "
              f"{', '.join(b for b in BANDS if in_prompt_band(mean, b)) or 'none'}")
    for band, episodes in scene_set(skill, library).items():
        passing = [all(in_prompt_band(m, band) for m in pooled_issued_means(library, skill, e.trajectory))
                   for e in episodes]
        print(f"  scene set, {band}: {sum(passing)} of {len(passing)} references inside the {band} scoring band")


if __name__ == "__main__":
    main(*sys.argv[1:4])
