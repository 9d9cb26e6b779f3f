"""What a success-gated release holds and what it cost: per skill and force band, the attempts recorded, the
successful episodes released, the yield (successes / attempts), falls, force error, and the slots out of attempts."""

from __future__ import annotations

import numpy as np

from schemas.dataset import FORCE_BANDS


def _stats(attempts: list[dict]) -> dict:
    released = [a for a in attempts if a["success"]]
    errors = [a["force_mae_n"] for a in released if a["force_mae_n"] is not None]
    return {"yield": len(released) / len(attempts) if attempts else None, "attempts": len(attempts),
            "episodes": len(released),
            "fall_rate": float(np.mean([a["fell"] for a in attempts])) if attempts else None,
            "force_mae_n": float(np.mean(errors)) if errors else None}


def release_quality(attempts_by_skill: dict[str, list[dict]]) -> dict:
    """``{"episodes": N, "skills": {skill: {"yield", "attempts", "episodes", "fall_rate", "force_mae_n",
    "exhausted_slots", "bands": {band: {...}}}}}`` from every shard's attempt rows (``attempts.json``)."""
    skills = {}
    for skill, attempts in attempts_by_skill.items():
        slots = {a["episode"] for a in attempts}
        succeeded = {a["episode"] for a in attempts if a["success"]}
        skills[skill] = {**_stats(attempts), "exhausted_slots": len(slots - succeeded),
                         "bands": {band: _stats([a for a in attempts if a["band"] == band]) for band in FORCE_BANDS
                                   if any(a["band"] == band for a in attempts)}}
    return {"episodes": sum(s["episodes"] for s in skills.values()), "skills": skills}
