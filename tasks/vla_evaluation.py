"""Closed-loop evaluation of a preset's trained VLA variants with the paper's protocol, plus the oracles."""

from __future__ import annotations

import json
import tempfile
from collections.abc import Callable
from dataclasses import asdict
from functools import partial
from pathlib import Path

import torch

from opt2vla import progress
from opt2vla.control.rollout import policy_actor, teacher_actor
from opt2vla.dataset.mcap_log import write_episode_mcap
from opt2vla.evaluation.closed_loop import INITIALIZATION_S, run_closed_loop
from opt2vla.evaluation.closed_loop_report import (
    Scores,
    closed_loop_table,
    failure_breakdown,
    markdown,
    plot_failure_flow,
    plot_heatmaps,
    plot_palm_errors,
    plot_tracking_diagnostics,
    tracking_table,
)
from opt2vla.evaluation.commanded_teacher import commanded_teacher_actor
from opt2vla.evaluation.protocol import EpisodeScore, score_episode
from opt2vla.evaluation.scenes import INFERENCE_SEED, SCENES_PER_SKILL, SIMULATOR_SEED, scene_set
from opt2vla.evaluation.uncertainty import as_json, ordering_tests, pool_seeds
from opt2vla.provenance import stage_version
from schemas.control import Variant
from schemas.errors import ConfigError
from schemas.presets import get_preset
from schemas.skills import SKILLS
from storage import artifact_digest, fetch_artifact, open_store
from storage.atomic import write_chunks
from storage.releases import resolve_release
from tasks.fct_training import existing_controller
from tasks.to_generation import existing_library, load_library
from tasks.vla import TRAINING_STAGE, trained_variant


def _planners(preset_name: str, store_url: str, release: dict, variants: list[str], tmp: Path) -> tuple[dict, dict]:
    """The trained policies of ``variants`` (loaded with LeRobot's ``from_pretrained``) and their digests."""
    from opt2vla.vla.modeling_opt2vla import Opt2VlaPolicy

    planners, digests = {}, {}
    for variant in variants:
        _, ref = trained_variant(preset_name, store_url, release, variant)
        folder = fetch_artifact(open_store(store_url), TRAINING_STAGE, ref.digest, tmp / variant)
        planners[variant] = Opt2VlaPolicy.from_pretrained(folder / "policy")
        digests[variant] = ref.digest
    return planners, digests


CACHE_DIR = "closed_loop_cache"
DIAGNOSED_ROW = "C7"
"""The row whose force tracking over time is plotted (the paper's planner), else the first variant."""
TEACHER_ROW = f"{DIAGNOSED_ROW}_teacher"
"""That planner's commands executed by the privileged teacher (``commanded_teacher``): the planner's score with a
controller that tracks its commands, which tells the planner's failures from the student's."""
MCAP_DIR = "mcap"
"""Every episode's 200 Hz log (the release's topics; ``/command`` holds the issued commands), for Foxglove."""
"""Per (row, skill, prompt) batch, its scored episodes, keyed by everything they depend on: a rerun resumes."""


def batch_version(planner: bool) -> str:
    """The version a cached batch is keyed by: the closed loop's, and for a planner's row the planner stage's too
    (its inference runs in the loop), so a planner change reruns the planner rows and keeps the oracle rows."""
    closed_loop = stage_version("closed_loop")
    return f"{closed_loop}/{stage_version('vla_training')}" if planner else closed_loop


def _score_from(record: dict) -> EpisodeScore:
    tuples = {k: tuple(tuple(w) for w in v) if k == "windows" else tuple(v) if isinstance(v, list) else v
              for k, v in record.items() if k != "joint"}
    return EpisodeScore(**tuples)


def _cached_batch(cache: Path, key: dict, run: Callable[[], list[EpisodeScore]]) -> list[EpisodeScore]:
    code = batch_version(planner=bool(key.get("planner")))
    path = cache / f"{artifact_digest('closed_loop', code, key, {})[:24]}.json"
    if path.is_file():
        return [_score_from(r) for r in json.loads(path.read_text())]
    scores = run()
    cache.mkdir(parents=True, exist_ok=True)
    write_chunks(path, [json.dumps([asdict(s) for s in scores]).encode()])
    return scores


def _score_batch(skill: str, library, controller, planner, episodes: list, mcap: Path | None,
                 name: str) -> list[EpisodeScore]:
    """Run and score one batch; with ``mcap``, write each episode's log there as ``NAME_<scene>.mcap``."""
    torch.manual_seed(INFERENCE_SEED)
    runs = run_closed_loop(skill, library, controller, planner, episodes, seed=SIMULATOR_SEED, log=mcap is not None)
    scores = [score_episode(r.trace) for r in runs]
    for k, (run, episode, score) in enumerate(zip(runs, episodes, scores, strict=True)):
        if mcap is not None:
            write_episode_mcap(mcap / f"{name}_{k:02d}.mcap", run.log, run.camera,
                               {"episode": asdict(episode) | {"skill": skill, "scene": run.trace.scene,
                                                              "target_force_n": float(library.target_force_n[
                                                                  episode.trajectory])},
                                "score": asdict(score) | {"joint": score.joint}})
    return scores


def diagnosis_logs(mcap_dir: Path, row: str, scores: Scores) -> tuple[dict[str, dict[str, Path]], list[str]]:
    """The logs the tracking plots of ``row`` draw (scene 0 of each skill and prompt), and the names of those not
    in ``mcap_dir``: a cached batch writes no log, so a cache copied into a new folder comes without them."""
    files = {skill: {band: mcap_dir / f"{row}_{skill}_{band}_00.mcap" for band in scores[row][skill]}
             for skill in scores[row]}
    return files, [path.name for bands in files.values() for path in bands.values() if not path.is_file()]


def evaluate_vla(preset_name: str, store_url: str, release_spec: str | None, variants: list[str] | None,
                 out_dir: Path, command: str, scenes: int = SCENES_PER_SKILL, mcap: bool = True,
                 oracles_only: bool = False) -> dict:
    """Every row (``oracle``, ``oracle_teacher``, the variants; with ``oracles_only`` the two oracles alone, which
    need no release and no trained planner) on every skill's scene set and prompt; writes
    ``closed_loop.json`` (Tables II/III), ``closed_loop_tracking.json`` (Table IV), ``closed_loop.md``,
    ``closed_loop_episodes.json``, ``closed_loop_failures.json`` / ``.png``, ``closed_loop_heatmaps.png`` and
    ``provenance.json`` into ``out_dir``, and (``mcap``) every episode's log into ``out_dir/mcap``; the scored
    batches are kept in ``out_dir/closed_loop_cache`` so a rerun
    resumes where it stopped."""
    preset = get_preset(preset_name)
    store = open_store(store_url)
    release = None if oracles_only else resolve_release(store, release_spec or preset.release.name)
    variants = [] if oracles_only else preset.vla.runs(variants)  # each variant at each of its training seeds
    scores: Scores = {}
    mcap_dir = out_dir / MCAP_DIR if mcap else None
    if mcap_dir is not None:
        mcap_dir.mkdir(parents=True, exist_ok=True)
    digests: dict = {"release": release and release["digest"], "controllers": {}, "libraries": {}}
    with tempfile.TemporaryDirectory(prefix="eval_vla_") as tmp:
        planners, digests["vla_training"] = _planners(preset_name, store_url, release, variants, Path(tmp))
        for skill in SKILLS:
            library_ref = existing_library(preset.to_generation[skill], store_url)
            controller_ref = None if library_ref is None else existing_controller(
                skill, Variant.FCT, preset.fct_settings(skill), library_ref, store_url)
            if controller_ref is None:
                raise ConfigError(f"no {skill} FCT controller for preset {preset_name!r}: run `opt2vla stage fct "
                                  f"--skill {skill} --variant FCT --preset {preset_name}` first")
            library = load_library(library_ref)
            store.get_file(f"{controller_ref.key_prefix}policy.pt", Path(tmp) / f"{skill}.pt")
            student = policy_actor(torch.jit.load(str(Path(tmp) / f"{skill}.pt")))
            digests["libraries"][skill], digests["controllers"][skill] = library_ref.digest, controller_ref.digest
            rows = {"oracle": (student, None), "oracle_teacher": (teacher_actor, None)} | {
                v: (student, planners[v].predict_action_chunk) for v in variants}
            if DIAGNOSED_ROW in variants:
                rows[TEACHER_ROW] = (commanded_teacher_actor, planners[DIAGNOSED_ROW].predict_action_chunk)
            batches = [(row, band, eps) for row in rows for band, eps in scene_set(skill, library, scenes).items()]
            for row, band, episodes in progress.track(batches, description=f"closed loop {skill}"):
                run = partial(_score_batch, skill, library, *rows[row], episodes, mcap_dir, f"{row}_{skill}_{band}")
                planner = DIAGNOSED_ROW if row == TEACHER_ROW else row
                key = {"row": row, "planner": digests["vla_training"].get(planner), "skill": skill, "band": band,
                       "controller": controller_ref.digest, "library": library_ref.digest,
                       "episodes": [asdict(e) for e in episodes], "seeds": [SIMULATOR_SEED, INFERENCE_SEED]}
                scores.setdefault(row, {}).setdefault(skill, {})[band] = _cached_batch(out_dir / CACHE_DIR, key, run)
    table, tracking, tests = closed_loop_table(scores), tracking_table(scores), ordering_tests(scores)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "closed_loop.json").write_text(json.dumps(table, indent=1))
    (out_dir / "closed_loop_tracking.json").write_text(json.dumps(tracking, indent=1))
    (out_dir / "closed_loop_orderings.json").write_text(json.dumps(as_json(tests), indent=1))
    (out_dir / "closed_loop.md").write_text(markdown(table, tracking, tests))
    (out_dir / "closed_loop_episodes.json").write_text(json.dumps(
        {row: {skill: {band: [asdict(s) | {"joint": s.joint} for s in b] for band, b in by_band.items()}
               for skill, by_band in by_skill.items()} for row, by_skill in scores.items()}))
    (out_dir / "closed_loop_failures.json").write_text(json.dumps(
        {row: failure_breakdown(scores, row) for row in scores}, indent=1))  # per planner and seed
    pooled = pool_seeds(scores)[0]
    plot_heatmaps(pooled, out_dir / "closed_loop_heatmaps.png")
    plot_failure_flow(pooled, out_dir / "closed_loop_failures.png")
    diagnosed = DIAGNOSED_ROW if DIAGNOSED_ROW in scores else next(iter(variants), None)
    if mcap_dir is not None and diagnosed is not None:
        files, missing = diagnosis_logs(mcap_dir, diagnosed, scores)
        if missing:
            progress.step(f"{diagnosed} tracking plots skipped: {len(missing)} logs such as {missing[0]} are not in "
                          f"{mcap_dir} (their batches were read from a cache that came without its logs)")
        else:
            plot_tracking_diagnostics(files, diagnosed, INITIALIZATION_S,
                                      out_dir / f"closed_loop_{diagnosed}_tracking.png")
            plot_palm_errors(files, diagnosed, INITIALIZATION_S, out_dir / f"closed_loop_{diagnosed}_palm_error.png")
    (out_dir / "provenance.json").write_text(json.dumps(
        {"command": command, "preset": preset_name,
         "release": release and f"{release['name']}@{release['version']}",
         "simulator_seed": SIMULATOR_SEED, "inference_seed": INFERENCE_SEED, "scenes_per_skill": scenes,
         "digests": digests}, indent=1))
    return table
