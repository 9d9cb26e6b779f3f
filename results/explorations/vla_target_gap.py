"""Exploration, not a factory command: how far a VLA row's issued palm targets are from the reference's (the oracle
row's targets, the same scene, prompt and reset), per skill, after the 1.8 s initialization; from the closed-loop
evaluation's episode MCAPs.

    .venv/bin/python results/explorations/vla_target_gap.py .runs/bench_oracle/mcap C7

Per skill: the mean distance between the two right-palm targets (pickup: both palms), its 90th percentile, and the
measured right palm's travel (its largest distance from where VLA control starts), VLA row against oracle."""

import sys
from pathlib import Path

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from mcap.reader import make_reader

from opt2vla.evaluation.closed_loop import INITIALIZATION_S
from opt2vla.sim.batched import CONTROL_DT_S


def palms(path: Path) -> dict[str, np.ndarray]:
    """(T, 3) world positions of the target and measured palms."""
    series: dict[str, list] = {}
    with open(path, "rb") as stream:
        for _, _, message in make_reader(stream).iter_messages(topics=["/tf"]):
            for frame in FrameTransforms.FromString(message.data).transforms:
                if frame.child_frame_id.endswith("_palm"):
                    t = frame.translation
                    series.setdefault(frame.child_frame_id, []).append((t.x, t.y, t.z))
    return {name: np.asarray(xyz)[round(INITIALIZATION_S / CONTROL_DT_S):] for name, xyz in series.items()}


def main(mcap_dir: str, row: str) -> None:
    for skill in ("wipe", "shelf_push", "box_pickup"):
        hands = ("left", "right") if skill == "box_pickup" else ("right",)
        gaps, travel = [], {row: [], "oracle": []}
        for path in sorted(Path(mcap_dir).glob(f"{row}_{skill}_*.mcap")):
            vla, oracle = palms(path), palms(path.with_name(path.name.replace(f"{row}_", "oracle_", 1)))
            n = min(len(vla["target_right_palm"]), len(oracle["target_right_palm"]))
            for hand in hands:
                gaps.append(np.linalg.norm(vla[f"target_{hand}_palm"][:n] - oracle[f"target_{hand}_palm"][:n], axis=1))
            for name, run in ((row, vla), ("oracle", oracle)):
                palm = run["measured_right_palm"]
                travel[name].append(np.linalg.norm(palm - palm[0], axis=1).max())
        gap = np.concatenate(gaps)
        print(f"{skill}: {row} target vs reference {100 * gap.mean():.1f} cm mean, {100 * np.percentile(gap, 90):.1f} "
              f"cm p90; right palm travel {row} {100 * np.mean(travel[row]):.1f} cm, oracle "
              f"{100 * np.mean(travel['oracle']):.1f} cm ({len(travel[row])} episodes)")


if __name__ == "__main__":
    main(*sys.argv[1:3])
