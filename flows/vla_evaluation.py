"""Flow ``vla_evaluation``: the trained VLA variants in closed loop with the paper's protocol, plus the oracles."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

from prefect import flow
from pydantic import Field

from flows.params import DEFAULT_STORE, Preset, Store
from flows.vla_training import ReleaseSpec, VlaVariants
from opt2vla.evaluation.scenes import SCENES_PER_SKILL
from tasks.vla_evaluation import evaluate_vla

os.environ.setdefault("OMP_NUM_THREADS", "1")


@flow(name="vla_evaluation", log_prints=True)
def vla_evaluation(
    preset: Preset = "local", store: Store = DEFAULT_STORE, release: ReleaseSpec = None, variants: VlaVariants = None,
    scenes: Annotated[int, Field(ge=1, description="scenes per skill (the paper's 10)")] = SCENES_PER_SKILL,
    out: Annotated[str, Field(description=(
        "folder for the tables, figures and per-episode scores (ignored by git; name results/... to commit)"))
    ] = ".runs/vla",
) -> dict:
    """Tables II-IV of the preset's trained variants (``opt2vla eval vla``); resumes from the scored batches kept in
    the output folder."""
    arguments = {"preset": preset, "store": store, "release": release, "variants": variants, "scenes": scenes,
                 "out": out}
    return evaluate_vla(preset, store, release, variants, Path(out), command=f"flow vla_evaluation {arguments}",
                        scenes=scenes)
