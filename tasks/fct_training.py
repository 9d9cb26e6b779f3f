"""Prefect task of the FCT-training stage: train one (skill, variant) controller on a reference library artifact."""

from __future__ import annotations

import json
from pathlib import Path

import onnx
from prefect import task
from prefect.cache_policies import NO_CACHE

from opt2vla.control.training import IMITATION_CURVES, selection_rank, train_controller
from schemas.artifacts import ArtifactRef
from schemas.control import PPOSettings, Variant
from storage.atomic import scratch_folder
from tasks.quiet import quiet_policy_export
from tasks.stage import StageArtifact
from tasks.to_generation import load_library

STAGE = "fct_training"


def controller_artifact(skill: str, variant: Variant, settings: PPOSettings, library: ArtifactRef) -> StageArtifact:
    config = {"skill": skill, "variant": Variant(variant).value, "ppo": settings.model_dump(mode="json")}
    return StageArtifact(STAGE, config, {"to_generation": library.digest})


def existing_controller(skill: str, variant: Variant, settings: PPOSettings, library: ArtifactRef,
                        store_url: str) -> ArtifactRef | None:
    return controller_artifact(skill, variant, settings, library).existing(store_url)


def kept_imitation_round(curves: dict[str, list[float]]) -> int | None:
    """The DAgger round (from 1) that ``train_controller`` kept: the best :func:`selection_rank`, a tie going to the
    later round as there; ``None`` without DAgger rounds."""
    ranks = [selection_rank(at_force, error) for at_force, error in zip(
        curves.get("imitation_success_at_force_rate", []), curves.get("imitation_force_error_n", []), strict=True)]
    return min(range(len(ranks)), key=lambda i: (ranks[i], -i)) + 1 if ranks else None


def training_summary(curves: dict[str, list[float]]) -> dict:
    """Each curve's last value (``final_*``) and, with DAgger, the kept round's imitation scores (``kept_*``): the
    last round is not the policy that ships when an earlier one ranked better."""
    kept = kept_imitation_round(curves)
    summary: dict = {f"final_{k}": v[-1] for k, v in curves.items() if v}
    if kept is not None:
        summary |= {"kept_imitation_round": kept} | {f"kept_{k}": curves[k][kept - 1] for k in IMITATION_CURVES}
    return summary


def embed_onnx_weights(path: Path) -> None:
    """torch's exporter writes the weights beside the graph (``policy.onnx.data``): ship one self-contained file."""
    onnx.save_model(onnx.load(str(path)), str(path), save_as_external_data=False)


@task(name="train-fct-controller", cache_policy=NO_CACHE, persist_result=False,
      task_run_name="train {skill} {variant}")
def train_fct_controller(skill: str, variant: Variant, settings: PPOSettings, library: ArtifactRef,
                         store_url: str, seed: int) -> ArtifactRef:
    """PPO on the skill's reference library; the artifact holds the checkpoint, the TorchScript and ONNX policies,
    the training curves (PNG and JSON) and, in its manifest, the config and the library's digest."""
    quiet_policy_export()
    artifact = controller_artifact(skill, variant, settings, library)
    with scratch_folder() as tmp:
        folder = Path(tmp)
        references = load_library(library)
        result = train_controller(skill, Variant(variant), references, settings, folder / "out", seed=seed)
        embed_onnx_weights(result.policy_onnx)
        (folder / "curves.json").write_text(json.dumps(result.curves))
        with artifact.writer(store_url, seed) as writer:
            for path in (result.checkpoint, result.policy_jit, result.policy_onnx, result.curves_png):
                writer.add_file(path.name, path)
            writer.add_file("curves.json", folder / "curves.json")
            writer.summary.update({"skill": skill, "variant": Variant(variant).value, "iterations": settings.iterations,
                                   **training_summary(result.curves)})
    return artifact.ref(writer.manifest, store_url)
