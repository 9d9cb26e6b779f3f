"""The closed-loop evaluation's scene set, as the appendix defines it: ten reference-defined scenes per skill, each of
the skill's five appearances assigned to two of them, and the three prompts of a scene run from the same reset.

A scene is one placement of the skill's reference library (its TO scene: pose, mass, table height, and for wiping
the stroke direction, so ten wipe scenes are ten distinct height and direction pairs where the grid has them); the
reference
trajectory of each prompt is that placement's trajectory whose force is nearest the middle of the prompt's nominal
band (it gives the 1.8 s initialization's commands and the oracle's). Only placements with a reference in every
prompt's nominal band are scenes, when the library has any: a 2 kg pickup box needs 10 N per hand, above the gentle
band, so its gentle episode would run a firm reference and fail the band gate whatever the controller. With fewer
than ten placements in a library (the local preset has 3-5), placements repeat with other appearances. The scenes
are not held out from the release by placement (the release samples the same library); they differ from its
episodes in appearance assignment and in the reset noise (simulator seed 123), as the paper's scenes come from
"observed training-appearance families".
"""

from __future__ import annotations

import json

import numpy as np

from opt2vla.control.references import ReferenceLibrary
from opt2vla.evaluation.closed_loop import ClosedLoopEpisode
from opt2vla.skills import get_skill
from schemas.dataset import FORCE_BANDS, band_of
from schemas.skills import N_APPEARANCES

SCENES_PER_SKILL = 10
SIMULATOR_SEED = 123
INFERENCE_SEED = 0
BANDS = tuple(FORCE_BANDS)


def _band_force(band: str) -> float:
    low, high = FORCE_BANDS[band]
    return (low + high) / 2


def scene_set(skill: str, library: ReferenceLibrary,
              scenes: int = SCENES_PER_SKILL) -> dict[str, list[ClosedLoopEpisode]]:
    """Per prompt band, the ``scenes`` episodes in scene order (scene k of every band shares placement,
    appearance and, run with the same seed, its reset)."""
    keys = [json.dumps([{k: v for k, v in s.items() if k != "appearance"}, float(angle)], sort_keys=True)
            for s, angle in zip(library.scenes, library.stroke_angles_deg, strict=True)]
    bands = [band_of(float(force)) for force in library.target_force_n]
    placements = list(dict.fromkeys(keys))
    every_prompt = [p for p in placements if {b for k, b in zip(keys, bands, strict=True) if k == p} == set(BANDS)]
    placements = every_prompt or placements
    out: dict[str, list[ClosedLoopEpisode]] = {}
    for band in BANDS:
        episodes = []
        for k in range(scenes):
            candidates = np.flatnonzero(np.array(keys) == placements[k % len(placements)])
            forces = library.target_force_n[candidates]
            trajectory = int(candidates[np.argmin(np.abs(forces - _band_force(band)))])
            episodes.append(ClosedLoopEpisode(trajectory=trajectory, appearance=(k // 2) % N_APPEARANCES,
                                              prompt=get_skill(skill).prompt(_band_force(band)), band=band))
        out[band] = episodes
    return out


