"""Exploration, not a factory command: the closed loop's ``oracle`` row on the bench shelf push for any shelf FCT
policy file (one an exploration trained, which the store does not hold), scored by ``opt2vla eval vla``'s own batch
scoring (the reference commands, 10 scenes x three prompts, simulator seed 123, inference seed 0); with
``--planner DIR`` (a trained planner's ``policy`` folder, e.g. ``results/vla-policies/bench/C7/policy``) the row of
that planner's commands instead. Writes ``OUT/closed_loop_episodes.json`` in the evaluation's layout (row ``oracle``
or ``--row``), which ``closed_loop_forces.py`` reads, and prints the joint success per prompt. Run on the committed
controller's ``policy.pt`` it reproduces the committed oracle's shelf row.

    OMP_NUM_THREADS=1 .venv/bin/python results/explorations/shelf_oracle_of_policy.py .factory/store POLICY.pt OUT
    .venv/bin/python results/explorations/closed_loop_forces.py OUT/closed_loop_episodes.json oracle
"""

import argparse
import json
from dataclasses import asdict
from pathlib import Path

import torch

from opt2vla.control.rollout import policy_actor
from opt2vla.evaluation.scenes import SCENES_PER_SKILL, scene_set
from opt2vla.vla.modeling_opt2vla import Opt2VlaPolicy
from schemas.presets import get_preset
from tasks.to_generation import existing_library, load_library
from tasks.vla_evaluation import _score_batch  # the evaluation's own batch scoring, so the rows are scored alike

SKILL = "shelf_push"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("store")
    parser.add_argument("policy", type=Path, help="a shelf FCT TorchScript policy (policy.pt)")
    parser.add_argument("out", type=Path)
    parser.add_argument("--planner", type=Path, help="a trained planner's policy folder (default: the reference)")
    parser.add_argument("--row", default="oracle", help="the row's name in the output")
    args = parser.parse_args()
    planner = None if args.planner is None else Opt2VlaPolicy.from_pretrained(args.planner).predict_action_chunk
    library = load_library(existing_library(get_preset("bench").to_generation[SKILL], args.store))
    student = policy_actor(torch.jit.load(str(args.policy)))
    scores = {}
    for band, episodes in scene_set(SKILL, library, SCENES_PER_SKILL).items():
        scores[band] = _score_batch(SKILL, library, student, planner, episodes, None, f"{args.row}_{band}")
        print(f"{band}: joint success {sum(s.joint for s in scores[band])} of {len(scores[band])}")
    joint = [s.joint for band in scores.values() for s in band]
    print(f"shelf {args.row} joint success {sum(joint) / len(joint):.1%}")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "closed_loop_episodes.json").write_text(json.dumps(
        {args.row: {SKILL: {band: [asdict(s) | {"joint": s.joint} for s in b] for band, b in scores.items()}}}))


if __name__ == "__main__":
    main()
