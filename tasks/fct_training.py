"""Prefect task of the FCT-training stage: train one (skill, variant) controller on a reference library artifact."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import onnx
from prefect import task
from prefect.cache_policies import NO_CACHE

from opt2vla.control.training import train_controller
from opt2vla.provenance import FCT_TRAINING_PACKAGES, code_version
from schemas.artifacts import ArtifactRef
from schemas.control import PPOSettings, Variant
from storage import artifact_digest, find_artifact, open_store, write_artifact
from tasks.quiet import quiet_policy_export
from tasks.to_generation import load_library

STAGE = "fct_training"


def _config(skill: str, variant: Variant, settings: PPOSettings) -> dict:
    return {"skill": skill, "variant": Variant(variant).value, "ppo": settings.model_dump(mode="json")}


def controller_digest(skill: str, variant: Variant, settings: PPOSettings, library: ArtifactRef) -> str:
    return artifact_digest(STAGE, code_version(*FCT_TRAINING_PACKAGES), _config(skill, variant, settings),
                           {"to_generation": library.digest})


def existing_controller(skill: str, variant: Variant, settings: PPOSettings, library: ArtifactRef,
                        store_url: str) -> ArtifactRef | None:
    manifest = find_artifact(open_store(store_url), STAGE, controller_digest(skill, variant, settings, library))
    return None if manifest is None else ArtifactRef(stage=STAGE, digest=manifest["digest"], store_url=store_url,
                                                     summary=manifest["summary"])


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
    store = open_store(store_url)
    digest = controller_digest(skill, variant, settings, library)
    with tempfile.TemporaryDirectory(prefix="fct_") as tmp:
        folder = Path(tmp)
        references = load_library(library)
        result = train_controller(skill, Variant(variant), references, settings, folder / "out", seed=seed)
        embed_onnx_weights(result.policy_onnx)
        (folder / "curves.json").write_text(json.dumps(result.curves))
        with write_artifact(store, stage=STAGE, code_version=code_version(*FCT_TRAINING_PACKAGES),
                            config=_config(skill, variant, settings), seed=seed,
                            upstream={"to_generation": library.digest}, digest=digest) as writer:
            for path in (result.checkpoint, result.policy_jit, result.policy_onnx, result.curves_png):
                writer.add_file(path.name, path)
            writer.add_file("curves.json", folder / "curves.json")
            writer.summary.update({"skill": skill, "variant": Variant(variant).value, "iterations": settings.iterations,
                                   **{f"final_{k}": v[-1] for k, v in result.curves.items() if v}})
    return ArtifactRef(stage=STAGE, digest=digest, store_url=store_url, summary=writer.manifest["summary"])
