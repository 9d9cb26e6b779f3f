"""Force-tracking evaluation of a preset's stored controllers: the paper's Table I, its figures and the episodes."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import torch

from opt2vla.control.rollout import policy_actor, replay_actor, teacher_actor
from opt2vla.evaluation.force_tracking import EVALUATION_RANDOMIZATION, evaluate_force_tracking
from opt2vla.evaluation.report import force_tracking_table, plot_force_distributions, plot_pickup_fits, table_markdown
from schemas.control import Randomization, Variant
from schemas.errors import ConfigError
from schemas.presets import get_preset
from storage import open_store
from tasks.fct_training import existing_controller
from tasks.to_generation import existing_library, load_library


def evaluate_preset(preset_name: str, store_url: str, skills: list[str], variants: list[Variant], out_dir: Path,
                    seed: int = 0, command: str = "", training_randomization: bool = False) -> dict:
    """Evaluate, per skill, the open-loop TO replay, the privileged teacher and every (skill, variant) controller of
    the preset over its whole library (every force level): force tracking and task success; write
    ``force_tracking.json`` (Table I), ``force_tracking.md``, ``force_tracking_episodes.json``, the figures and
    ``provenance.json`` (command, preset, seed, digests) into ``out_dir``. Controllers must exist already."""
    preset = get_preset(preset_name)
    randomization = Randomization() if training_randomization else EVALUATION_RANDOMIZATION
    store = open_store(store_url)
    results: dict[str, dict[str, dict]] = {}
    digests: dict[str, dict[str, str]] = {}
    with tempfile.TemporaryDirectory(prefix="eval_") as tmp:
        for skill in skills:
            library_ref = existing_library(preset.to_generation[skill], store_url)
            if library_ref is None:
                raise ConfigError(f"no {skill} reference library for preset {preset_name!r} in {store_url}: "
                                  f"run `opt2vla stage to --skill {skill} --preset {preset_name}` first")
            library = load_library(library_ref)
            digests[skill] = {"to_generation": library_ref.digest}
            for name, act in (("replay", replay_actor), ("teacher", teacher_actor)):
                results.setdefault(skill, {})[name] = evaluate_force_tracking(
                    skill, Variant.FCT, library, act, controller=name, seed=seed, targets=None,
                    randomization=randomization)
            for variant in variants:
                ref = existing_controller(skill, variant, preset.fct_settings(skill), library_ref, store_url)
                if ref is None:
                    raise ConfigError(f"no {skill} {variant.value} controller for preset {preset_name!r} in "
                                      f"{store_url}: run `opt2vla stage fct --skill {skill} --variant "
                                      f"{variant.value} --preset {preset_name}` first")
                policy_path = Path(tmp) / f"{skill}_{variant.value}.pt"
                store.get_file(f"{ref.key_prefix}policy.pt", policy_path)
                policy = torch.jit.load(str(policy_path))
                results.setdefault(skill, {})[variant.value] = evaluate_force_tracking(
                    skill, variant, library, policy_actor(policy), seed=seed, targets=None,
                    randomization=randomization)
                digests[skill][variant.value] = ref.digest
    out_dir.mkdir(parents=True, exist_ok=True)
    table = force_tracking_table(results)
    (out_dir / "force_tracking.json").write_text(json.dumps(table, indent=1))
    (out_dir / "force_tracking.md").write_text(table_markdown(table))
    (out_dir / "force_tracking_episodes.json").write_text(json.dumps(results))
    (out_dir / "provenance.json").write_text(json.dumps(
        {"command": command, "preset": preset_name, "seed": seed, "digests": digests,
         "randomization": randomization.model_dump(mode="json")}, indent=1))
    plot_force_distributions(results, out_dir / "force_distributions.png")
    if "box_pickup" in results:
        plot_pickup_fits(results["box_pickup"], out_dir / "pickup_force_fits.png")
    return table
