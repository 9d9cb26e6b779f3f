"""Flows ``vla_evaluation`` (the trained VLA variants in closed loop with the paper's protocol, plus the oracles)
and ``paper_comparison`` (every planner the preset lists trained where missing, then all of them scored on one
release: the paper's Tables II-IV in one folder)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

from prefect import flow
from pydantic import Field

from flows.params import DEFAULT_STORE, Preset, Store
from flows.vla_training import ReleaseSpec, VlaVariants, vla_training
from opt2vla import progress
from opt2vla.evaluation.scenes import SCENES_PER_SKILL
from schemas.presets import get_preset
from storage import open_store
from storage.releases import resolve_release
from tasks.vla_evaluation import evaluate_vla

os.environ.setdefault("OMP_NUM_THREADS", "1")


Scenes = Annotated[int, Field(ge=1, description="scenes per skill (the paper's 10)")]
Out = Annotated[str, Field(description=(
    "folder for the tables, figures and per-episode scores (ignored by git; name results/... to commit)"))]


@flow(name="vla_evaluation", log_prints=True)
def vla_evaluation(preset: Preset = "local", store: Store = DEFAULT_STORE, release: ReleaseSpec = None,
                   variants: VlaVariants = None, scenes: Scenes = SCENES_PER_SKILL, out: Out = ".runs/vla") -> dict:
    """Tables II-IV of the preset's trained variants (``opt2vla eval vla``); resumes from the scored batches kept in
    the output folder."""
    arguments = {"preset": preset, "store": store, "release": release, "variants": variants, "scenes": scenes,
                 "out": out}
    return evaluate_vla(preset, store, release, variants, Path(out), command=f"flow vla_evaluation {arguments}",
                        scenes=scenes)


@flow(name="paper_comparison", log_prints=True)
def paper_comparison(preset: Preset = "bench", store: Store = DEFAULT_STORE, release: ReleaseSpec = None,
                     scenes: Scenes = SCENES_PER_SKILL, out: Out = ".runs/paper") -> dict:
    """The paper's comparison on one release (the preset's latest unless named): every planner the preset lists,
    at each of its training seeds, trained where missing (cached), then every row (``oracle``, ``oracle_teacher``,
    C0-C8 with their seeds pooled, ``C7_teacher``) scored with the same students into ``out``; a rerun resumes from
    the trained planners and the scored batches."""
    settings = get_preset(preset)
    record = resolve_release(open_store(store), release or settings.release.name)
    spec = f"{record['name']}@{record['version']}"
    progress.step(f"paper comparison on {spec}: {len(settings.vla.runs())} planners "
                  f"({', '.join(settings.vla.runs())})")
    vla_training(preset=preset, store=store, release=spec)
    arguments = {"preset": preset, "store": store, "release": spec, "scenes": scenes, "out": out}
    return evaluate_vla(preset, store, spec, None, Path(out), command=f"flow paper_comparison {arguments}",
                        scenes=scenes)
