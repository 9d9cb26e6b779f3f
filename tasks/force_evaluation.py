"""Force-tracking evaluation of a preset's stored controllers: the paper's Table I, its figures and the episodes."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import torch

from opt2vla import progress
from opt2vla.control.force_tracking import EVALUATION_RANDOMIZATION, evaluate_force_tracking
from opt2vla.control.rollout import policy_actor, replay_actor, teacher_actor
from opt2vla.evaluation.report import force_tracking_table, plot_force_distributions, plot_pickup_fits, table_markdown
from schemas.artifacts import ArtifactRef
from schemas.control import Randomization, Variant
from schemas.errors import ConfigError
from schemas.presets import get_preset
from storage import open_store
from tasks.fct_training import existing_controller
from tasks.to_generation import existing_library, load_library


def _stored_inputs(preset_name: str, store_url: str, skills: list[str], variants: list[Variant]
                   ) -> tuple[dict[str, ArtifactRef], dict[tuple[str, Variant], ArtifactRef]]:
    """Every skill's library reference and every (skill, variant) controller reference, or one ConfigError naming
    all that is missing with the command that makes it: checked before the first of the (minutes-long) rows."""
    preset = get_preset(preset_name)
    libraries: dict[str, ArtifactRef] = {}
    controllers: dict[tuple[str, Variant], ArtifactRef] = {}
    missing: list[str] = []
    for skill in skills:
        library_ref = existing_library(preset.to_generation[skill], store_url)
        if library_ref is None:
            missing.append(f"the {skill} reference library (`opt2vla stage to --skill {skill} --preset {preset_name}`)")
            continue
        libraries[skill] = library_ref
        for variant in variants:
            ref = existing_controller(skill, variant, preset.fct_settings(skill), library_ref, store_url)
            if ref is None:
                missing.append(f"the {skill} {variant.value} controller (`opt2vla stage fct --skill {skill} "
                               f"--variant {variant.value} --preset {preset_name}`)")
            controllers[skill, variant] = ref
    if missing:
        raise ConfigError(f"preset {preset_name!r} in {store_url} lacks " + "; ".join(missing)
                          + ": make them first, or leave those skills / variants out")
    return libraries, controllers


def _row_line(skill: str, result: dict) -> str:
    mae = "n/a" if result["mae_n"] is None else f"{result['mae_n']:.1f} ± {result['std_n']:.1f} N"
    return (f"{skill} {result['controller']}: force MAE {mae}, success {result['success_rate']:.0%}, falls "
            f"{result['fall_rate']:.0%} ({len(result['records'])} episodes, every force level)")


def evaluate_preset(preset_name: str, store_url: str, skills: list[str], variants: list[Variant], out_dir: Path,
                    seed: int = 0, command: str = "", training_randomization: bool = False) -> dict:
    """Evaluate, per skill, the open-loop TO replay, the privileged teacher and every (skill, variant) controller of
    the preset over its whole library (every force level): force tracking and task success; write
    ``force_tracking.json`` (Table I), ``force_tracking.md``, ``force_tracking_episodes.json``, the figures and
    ``provenance.json`` (command, preset, seed, digests) into ``out_dir``. Controllers must exist already: a missing
    one fails before anything is evaluated. Reports a bar over the rows and a line per finished row."""
    libraries, controllers = _stored_inputs(preset_name, store_url, skills, variants)
    randomization = Randomization() if training_randomization else EVALUATION_RANDOMIZATION
    store = open_store(store_url)
    results: dict[str, dict[str, dict]] = {}
    digests: dict[str, dict[str, str]] = {}
    rows = progress.bar("force_tracking", "force tracking rows", len(skills) * (2 + len(variants)))
    with tempfile.TemporaryDirectory(prefix="eval_") as tmp:
        for skill in skills:
            library = load_library(libraries[skill])
            digests[skill] = {"to_generation": libraries[skill].digest}
            actors = {"replay": (Variant.FCT, replay_actor), "teacher": (Variant.FCT, teacher_actor)}
            for variant in variants:
                ref = controllers[skill, variant]
                policy_path = Path(tmp) / f"{skill}_{variant.value}.pt"
                store.get_file(f"{ref.key_prefix}policy.pt", policy_path)
                actors[variant.value] = (variant, policy_actor(torch.jit.load(str(policy_path))))
                digests[skill][variant.value] = ref.digest
            for name, (variant, act) in actors.items():
                result = evaluate_force_tracking(skill, variant, library, act, controller=name, seed=seed,
                                                 targets=None, randomization=randomization)
                results.setdefault(skill, {})[name] = result
                progress.step(_row_line(skill, result))
                rows.advance()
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
