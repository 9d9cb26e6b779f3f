"""Prefect tasks of the VLA stages: a release's frozen features (``vla_features``) and one planner variant trained
on them (``vla_training``), each a content-addressed artifact. Torch and the planner's code are imported inside
the tasks, after the store has been asked: a cache hit, and a module that only reads the artifacts' configs (the
report), do not pay for them."""

from __future__ import annotations

import json
from pathlib import Path

from prefect import task

from opt2vla import progress
from schemas.artifacts import ArtifactRef
from schemas.vla import VlaModelConfig, VlaTrainingConfig, variant_spec
from storage import fetch_artifact, open_store
from storage.atomic import scratch_folder
from storage.releases import pull_release
from tasks.stage import StageArtifact

FEATURES_STAGE = "vla_features"
TRAINING_STAGE = "vla_training"
FEATURE_FIELDS = {"image_size", "vision_tokens", "text_tokens"}
"""The model settings the frozen features depend on (the trainable sizes do not change them)."""


def _features_config(model: VlaModelConfig) -> dict:
    return model.model_dump(mode="json", include=FEATURE_FIELDS)


def features_artifact(release: dict, model: VlaModelConfig) -> StageArtifact:
    return StageArtifact(FEATURES_STAGE, _features_config(model), {"release": release["digest"]})


def training_artifact(run: str, config: VlaTrainingConfig, release: dict, features: ArtifactRef) -> StageArtifact:
    """The artifact of one planner: ``run`` is a variant, or a variant and its training seed (``C7@1``,
    ``VlaTrainingConfig.runs``)."""
    variant, seeded = config.run(run)
    return StageArtifact(TRAINING_STAGE, seeded.artifact_config(variant),
                         {"release": release["digest"], FEATURES_STAGE: features.digest})


def _pull(release: dict, store_url: str, dest: Path) -> Path:
    pull_release(open_store(store_url), release, dest, ["lerobot"])
    return dest


@task(name="vla-features", task_run_name="features {release[name]}@{release[version]}")
def compute_release_features(release: dict, model: VlaModelConfig, store_url: str, seed: int,
                             threads: int) -> ArtifactRef:
    """Every frame's vision tokens and every prompt's text tokens of a release (computed once, with ``threads``
    torch threads; a cache hit when the release and the feature settings are unchanged)."""
    from opt2vla.vla.features import compute_features
    from opt2vla.vla.threads import torch_threads

    artifact = features_artifact(release, model)
    found = artifact.existing(store_url, announce=f"{release['name']}@{release['version']}")
    if found is not None:
        return found
    with scratch_folder() as tmp:
        root = _pull(release, store_url, Path(tmp) / "release")
        with torch_threads(threads):
            out = compute_features(root / "lerobot", Path(tmp) / "features", model)
        with artifact.writer(store_url, seed) as writer:
            for path in sorted(out.iterdir()):
                writer.add_file(path.name, path)
            writer.summary.update({"release": f"{release['name']}@{release['version']}",
                                   **{k: v for k, v in json.loads((out / "features.json").read_text()).items()
                                      if k == "frames"}})
    return artifact.ref(writer.manifest, store_url)


@task(name="vla-training", task_run_name="train VLA {run}")
def train_vla(run: str, config: VlaTrainingConfig, release: dict, features: ArtifactRef,
              store_url: str) -> ArtifactRef:
    """One planner (a variant at one training seed) on the release's cached features; the artifact holds
    ``policy/`` (LeRobot's ``save_pretrained``), the curves (JSON, PNG) and the offline metrics of the held-out
    episodes. The store is asked before the training code is imported (torch, LeRobot, transformers: seconds), so a
    cache hit answers at once."""
    artifact = training_artifact(run, config, release, features)
    found = artifact.existing(store_url, announce=run)
    if found is not None:
        return found
    from opt2vla.vla.features import decode_frames, load_features
    from opt2vla.vla.samples import load_release_table
    from opt2vla.vla.threads import torch_threads
    from opt2vla.vla.training import save_trained, train_variant

    variant, config = config.run(run)
    progress.step(f"{TRAINING_STAGE}: training {run} ({config.steps} steps, batch {config.batch_size}) on "
                  f"{release['name']}@{release['version']}")
    store = open_store(store_url)
    with scratch_folder() as tmp:
        root = _pull(release, store_url, Path(tmp) / "release")
        cached = load_features(fetch_artifact(store, FEATURES_STAGE, features.digest, Path(tmp) / "features"))
        with torch_threads(config.torch_threads):
            frames = decode_frames(root / "lerobot", config.model.image_size) \
                if variant_spec(variant).train_backbone else None
            trained = train_variant(load_release_table(root), cached, variant, config, frames)
        out = save_trained(trained, variant, Path(tmp) / "out")
        with artifact.writer(store_url, config.seed) as writer:
            for path in sorted(p for p in out.rglob("*") if p.is_file()):
                writer.add_file(path.relative_to(out).as_posix(), path)
            writer.summary.update({"variant": variant, "seed": config.seed, "steps": config.steps,
                                   "final_flow_loss": trained.curves["flow_loss"][-1], **trained.offline})
    return artifact.ref(writer.manifest, store_url)


def trained_variant(preset_name: str, store_url: str, release: dict, run: str) -> tuple[ArtifactRef, ArtifactRef]:
    """The stored features and trained planner ``run`` (a variant, or ``C7@1``) of the preset on ``release``; a
    ConfigError naming the command that trains it when either is missing."""
    from schemas.errors import ConfigError
    from schemas.presets import get_preset

    config = get_preset(preset_name).vla
    features = features_artifact(release, config.model).existing(store_url)
    ref = None if features is None else training_artifact(run, config, release, features).existing(store_url)
    if ref is None:
        spec = f"{release['name']}@{release['version']}"
        raise ConfigError(f"no trained VLA {run} on {spec} for preset {preset_name!r} in {store_url}: run "
                          f"`opt2vla stage vla --preset {preset_name} --release {spec} --variant "
                          f"{run.partition('@')[0]}` first")
    return features, ref


def offline_results(preset_name: str, store_url: str, release_spec: str | None, variants: list[str] | None,
                    out_dir: Path, command: str) -> dict:
    """Collect the trained variants' offline metrics into ``vla_offline.json`` / ``.md`` / ``.png`` and
    ``vla_provenance.json`` in ``out_dir``. Every variant must be trained already."""
    from opt2vla.vla.report import offline_markdown, plot_offline
    from schemas.presets import get_preset
    from storage.releases import resolve_release

    preset = get_preset(preset_name)
    release = resolve_release(open_store(store_url), release_spec or preset.release.name)
    spec = f"{release['name']}@{release['version']}"
    table, digests = {}, {}
    for variant in preset.vla.runs(variants):
        features, ref = trained_variant(preset_name, store_url, release, variant)
        keys = ("ee_error_cm", "force_mae_n", "band_agreement", "validation_episodes")
        table[variant] = {k: ref.summary[k] for k in keys} | {"train_steps": ref.summary["steps"]}
        digests[variant] = ref.digest
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "vla_offline.json").write_text(json.dumps(table, indent=2))
    (out_dir / "vla_offline.md").write_text(offline_markdown(table))
    plot_offline(table, out_dir / "vla_offline.png")
    (out_dir / "vla_provenance.json").write_text(json.dumps(
        {"command": command, "preset": preset_name, "release": spec, "release_digest": release["digest"],
         "seed": preset.vla.seed, "vla_features": features.digest, "vla_training": digests,
         "config": preset.vla.model_dump(mode="json")}, indent=2))
    return table
