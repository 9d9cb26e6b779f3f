"""The episode plan of a skill's rollouts: which TO trajectory (scene and force level) and appearance each episode
gets, balanced over the force bands, the retries of a failed slot, and how the plan is cut into shards. Pure
functions of the library and a seed, so a rerun of a shard records exactly the episodes it would have."""

from __future__ import annotations

import numpy as np

from opt2vla.control.references import ReferenceLibrary
from opt2vla.rollouts.recorder import EpisodeSpec
from schemas.dataset import FORCE_BANDS, band_of
from schemas.skills import N_APPEARANCES


def plan_episodes(library: ReferenceLibrary, n_episodes: int, seed: int) -> list[EpisodeSpec]:
    """Episode k takes the k-th band in turn (bands without trajectories are skipped), a trajectory drawn uniformly
    among that band's, and an appearance drawn uniformly."""
    rng = np.random.default_rng(seed)
    bands = [band_of(float(f)) for f in library.target_force_n]
    by_band = {b: np.flatnonzero(np.array(bands) == b) for b in FORCE_BANDS}
    present = [b for b in FORCE_BANDS if by_band[b].size]
    return [EpisodeSpec(index=k, trajectory=int(rng.choice(by_band[present[k % len(present)]])),
                        appearance=int(rng.integers(N_APPEARANCES)))
            for k in range(n_episodes)]


def retry(library: ReferenceLibrary, spec: EpisodeSpec, attempt: int, seed: int) -> EpisodeSpec:
    """Attempt ``attempt`` (>= 1) at a slot whose earlier attempts failed: another trajectory of the same force band
    (a function of the seed, the slot and the attempt), the same appearance."""
    band = band_of(float(library.target_force_n[spec.trajectory]))
    same_band = np.flatnonzero([band_of(float(f)) == band for f in library.target_force_n])
    rng = np.random.default_rng((seed, spec.index, attempt))
    return EpisodeSpec(index=spec.index, trajectory=int(rng.choice(same_band)), appearance=spec.appearance,
                       attempt=attempt)


def shards_of(episodes: list[EpisodeSpec], episodes_per_shard: int) -> list[list[EpisodeSpec]]:
    return [episodes[i: i + episodes_per_shard] for i in range(0, len(episodes), episodes_per_shard)]
