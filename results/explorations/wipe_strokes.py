"""Exploration, not a factory command: how far a closed-loop row's wipe strokes go and whether they keep contact,
after the 1.8 s initialization; from the closed-loop evaluation's episode MCAPs.

    .venv/bin/python results/explorations/wipe_strokes.py .runs/bench_v3eval/mcap C7 oracle

Per row, over its wipe episodes: the right-palm target's and the measured right palm's largest horizontal distance
from where VLA control starts, the mean horizontal palm-target gap, and the contact: the share of samples at zero
measured force between the first and the last contact, and the episodes with such a break."""

import sys
from pathlib import Path

import numpy as np
from preroll_palm_force import INITIALIZATION_STEPS, palm_forces
from vla_target_gap import palms

CONTACT_N = 0.5
ZERO_N = 0.05


def horizontal_travel(xyz: np.ndarray) -> float:
    return float(np.linalg.norm(xyz[:, :2] - xyz[0, :2], axis=1).max())


def main(mcap_dir: str, *rows: str) -> None:
    for row in rows:
        target, palm, gap, zero_share, breaks = [], [], [], [], []
        for path in sorted(Path(mcap_dir).glob(f"{row}_wipe_*.mcap")):
            run, force = palms(path), palm_forces(path)[INITIALIZATION_STEPS:, 2]  # the measured right palm
            target.append(horizontal_travel(run["target_right_palm"]))
            palm.append(horizontal_travel(run["measured_right_palm"]))
            gap.append(np.linalg.norm(run["measured_right_palm"][:, :2] - run["target_right_palm"][:, :2],
                                      axis=1).mean())
            touching = np.flatnonzero(force > CONTACT_N)
            between = force[touching[0]:touching[-1] + 1] if touching.size else np.zeros(1)
            zero_share.append(float(np.mean(between <= ZERO_N)))
            breaks.append(touching.size == 0 or bool(np.any(between <= ZERO_N)))
        print(f"{row}: target travel {100 * np.mean(target):.1f} cm, palm travel {100 * np.mean(palm):.1f} cm, "
              f"palm-target gap {100 * np.mean(gap):.1f} cm; zero-force share in contact {np.mean(zero_share):.3f}, "
              f"episodes with a break {sum(breaks)} of {len(breaks)}")


if __name__ == "__main__":
    main(*sys.argv[1:])
