"""A release folder assembled from rollout shards: the merged LeRobot v3.0 dataset, its GR00T v2.1 export
(validated against it), one MCAP per episode named by its release index, the per-episode metadata, the yield per
skill and band, the force plot, the provenance and the dataset card.

The shards are folders as ``opt2vla.rollouts.shard.record_shard`` writes them (``lerobot/``, ``mcap/``,
``episodes.json``, ``attempts.json``); reading them from the store and publishing the folder is the release task's."""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

from opt2vla import progress
from opt2vla.dataset.card import FORCE_PLOT, dataset_card, plot_force_by_band
from opt2vla.dataset.cross_check import cross_check_release
from opt2vla.dataset.gr00t_export import export_v21, validate_v21_export
from opt2vla.dataset.lerobot_writer import G1_LAYOUT, aggregate
from opt2vla.dataset.mcap_log import relabel_episode_mcap, shard_log_name
from opt2vla.dataset.mcap_metadata import release_metadata
from opt2vla.dataset.quality import release_quality


@dataclass(frozen=True)
class Shard:
    """One rollout shard of a skill, on disk, and its artifact digest (kept in each episode's metadata)."""

    skill: str
    digest: str
    folder: Path


def assemble_release(shards: list[Shard], out: Path, name: str, provenance: dict, provenance_files: dict[str, Path],
                     licence: str, scratch: Path) -> dict:
    """Write the release ``name`` into the empty folder ``out`` and return its summary (episodes, frames, skills,
    success and fall rates, yield per skill, bytes). ``provenance`` is written as ``provenance/provenance.json``
    with the GR00T validation added; ``provenance_files`` (name -> file: the TO libraries, the controllers) are
    copied beside it. ``scratch`` holds the validation's temporary dataset. Raises ``ValueError`` when no shard
    holds a successful episode, or when the formats disagree on an episode (``cross_check_release``): such a
    folder is never published."""
    repo_id = f"opt2vla/{name}"
    steps = progress.bar(f"release {name} progress", f"release {name}: shards gathered, merged, exported, "
                         "validated, cross-checked", len(shards) + 4)
    roots, episodes, attempts = [], [], {}
    for shard in shards:
        steps.advance()
        attempts.setdefault(shard.skill, []).extend(json.loads((shard.folder / "attempts.json").read_text()))
        released = json.loads((shard.folder / "episodes.json").read_text())
        if released:  # a shard whose every slot ran out of attempts holds an empty dataset
            roots.append(shard.folder / "lerobot")
        for ep in released:
            row = {"episode_index": len(episodes), **ep, "shard": shard.digest}
            (out / "mcap").mkdir(parents=True, exist_ok=True)
            relabel_episode_mcap(shard.folder / "mcap" / shard_log_name(shard.skill, ep["episode"]),
                                 out / "mcap" / f"episode_{row['episode_index']:06d}.mcap", release_metadata(row))
            episodes.append(row)
    quality = release_quality(attempts)
    if not episodes:
        raise ValueError(f"no successful episode to release: every planned episode ran out of attempts "
                         f"(yield per skill: {quality['skills']})")
    aggregate(roots, [f"opt2vla/shard-{k}" for k in range(len(roots))], out / "lerobot", repo_id)
    steps.advance()
    export_v21(out / "lerobot", out / "gr00t", G1_LAYOUT.modality(), repo_id)
    steps.advance()
    validation = validate_v21_export(out / "gr00t", out / "lerobot", repo_id, scratch)
    steps.advance()
    (out / "meta").mkdir()
    (out / "meta" / "episodes.jsonl").write_text("".join(json.dumps(e) + "\n" for e in episodes))
    problems = cross_check_release(out)
    if problems:
        raise ValueError(f"release {name}: the formats disagree ({len(problems)} problems), first: {problems[0]}")
    steps.advance()
    (out / "meta" / "quality.json").write_text(json.dumps(quality, indent=1))
    provenance = {**provenance, "gr00t_validation": validation}
    (out / "provenance").mkdir()
    (out / "provenance" / "provenance.json").write_text(json.dumps(provenance, indent=1))
    for file_name, path in provenance_files.items():
        shutil.copyfile(path, out / "provenance" / file_name)
    plot_force_by_band(episodes, out / FORCE_PLOT)
    (out / "README.md").write_text(dataset_card(name, repo_id, episodes, G1_LAYOUT.features(), provenance,
                                                validation, licence, quality))
    return {"episodes": len(episodes), "frames": sum(e["frames"] for e in episodes),
            "skills": sorted({s.skill for s in shards}),
            "success_rate": sum(e["success"] for e in episodes) / len(episodes),
            "yield": {skill: q["yield"] for skill, q in quality["skills"].items()},
            "fall_rate": sum(e["fell"] for e in episodes) / len(episodes),
            "bytes": sum(p.stat().st_size for p in out.rglob("*") if p.is_file())}
