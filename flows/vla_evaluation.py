"""Flow ``vla_evaluation``: the trained VLA variants in closed loop with the paper's protocol, plus the oracles."""

from __future__ import annotations

import os
from pathlib import Path

from prefect import flow
from pydantic import Field

from flows.params import StageParams
from opt2vla.evaluation.scenes import SCENES_PER_SKILL
from tasks.vla_evaluation import evaluate_vla

os.environ.setdefault("OMP_NUM_THREADS", "1")


class VlaEvaluationParams(StageParams):
    release: str | None = Field(None, description="NAME or NAME@VERSION the variants trained on; default: latest")
    variants: list[str] | None = Field(None, description="C0-C8; default: the preset's")
    scenes: int = Field(SCENES_PER_SKILL, ge=1, description="scenes per skill (the paper's 10)")
    out: str = Field(".runs/vla", description=(
        "folder for the tables, figures and per-episode scores (ignored by git; name results/... to commit)"))


DEFAULT_VLA_EVALUATION_PARAMS = VlaEvaluationParams()


@flow(name="vla_evaluation", log_prints=True)
def vla_evaluation(params: VlaEvaluationParams = DEFAULT_VLA_EVALUATION_PARAMS) -> dict:
    """Tables II-IV of the preset's trained variants (``opt2vla eval vla``); resumes from the scored batches kept in
    the output folder."""
    return evaluate_vla(params.preset, params.store, params.release, params.variants, Path(params.out),
                        command=f"flow vla_evaluation {params.model_dump_json()}", scenes=params.scenes)
