"""Prefect tasks of the TO-generation stage: solve a group of trajectories; publish a skill's reference library."""

from __future__ import annotations

import io
from pathlib import Path

import pyarrow.parquet as pq
from prefect import task
from prefect.artifacts import create_markdown_artifact
from prefect.cache_policies import NO_CACHE

from opt2vla.control.references import ReferenceLibrary
from opt2vla.trajopt.library import Case, case_groups, solve_group, summary_stats, tables
from opt2vla.trajopt.report import markdown_summary, plot_library
from opt2vla.trajopt.solve import Trajectory
from schemas.artifacts import ArtifactRef
from schemas.to_generation import ToGenerationConfig
from schemas.trajopt import TrajOptConfig
from storage import open_store
from storage.atomic import scratch_folder
from tasks.stage import StageArtifact

STAGE = "to_generation"


def library_artifact(config: ToGenerationConfig) -> StageArtifact:
    return StageArtifact(STAGE, config.model_dump(mode="json"))


def existing_library(config: ToGenerationConfig, store_url: str) -> ArtifactRef | None:
    return library_artifact(config).existing(store_url)


def load_library(ref: ArtifactRef) -> ReferenceLibrary:
    """A stored reference library, read straight from its artifact."""
    raw = open_store(ref.store_url).get_bytes(f"{ref.key_prefix}library.parquet")
    return ReferenceLibrary(pq.read_table(io.BytesIO(raw)))


def groups_of(config: ToGenerationConfig) -> list[list[Case]]:
    return case_groups(config)


@task(name="solve-trajectory-group", cache_policy=NO_CACHE, persist_result=False,
      task_run_name="solve {cases[0].skill} {cases[0].scene_json}")
def solve_trajectory_group(cases: list[Case], solver: TrajOptConfig) -> list[tuple[Case, Trajectory]]:
    return solve_group(cases, solver)


@task(name="publish-reference-library", cache_policy=NO_CACHE, persist_result=False,
      task_run_name="publish {config.skill}")
def publish_reference_library(config: ToGenerationConfig, groups: list[list[tuple[Case, Trajectory]]],
                              store_url: str, seed: int) -> ArtifactRef:
    """Write the library, stats, figure and summary as one artifact (atomic; the manifest is written last)."""
    results = [r for group in groups for r in group]
    knots, stats = tables(results)
    summary = summary_stats(stats)
    report = markdown_summary(config.skill, stats)
    artifact = library_artifact(config)
    with scratch_folder() as tmp:
        folder = Path(tmp)
        pq.write_table(knots, folder / "library.parquet", compression="zstd", use_dictionary=["skill", "phase"])
        pq.write_table(stats, folder / "stats.parquet", compression="zstd")
        plot_library(config.skill, knots, folder / "summary.png")
        with artifact.writer(store_url, seed) as writer:
            for name in ("library.parquet", "stats.parquet", "summary.png"):
                writer.add_file(name, folder / name)
            writer.add_bytes("summary.md", report.encode())
            writer.summary.update({"skill": config.skill, **summary})
    create_markdown_artifact(report, key=f"to-library-{config.skill.replace('_', '-')}",
                             description=f"TO reference library {config.skill} {artifact.digest[:12]}")
    return artifact.ref(writer.manifest, store_url)
