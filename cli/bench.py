"""`bench ...`: benchmarks, each printing one JSON object as its last line."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Annotated

import typer

from cli.common import (
    DEFAULT_STORE,
    EndpointOption,
    PresetOption,
    StoreOption,
    bench_app,
    open_checked_store,
    print_result,
    run_flow,
)
from schemas.errors import ConfigError


@bench_app.command("sim")
def bench_sim(
    as_json: Annotated[bool, typer.Option("--json", help="print only the JSON result")] = False,
    num_envs: Annotated[int, typer.Option(min=2, help="simulations")] = 256,
    steps: Annotated[int, typer.Option(min=1, help="control steps per measurement")] = 100,
    repeats: Annotated[int, typer.Option(min=1, help="interleaved measurements (median reported)")] = 3,
) -> None:
    """Raw mj_step/s vs control steps/s with a policy-sized MLP in the loop, both on all cores."""
    from opt2vla.sim.benchmark import bench_sim as run

    print_result(run(num_envs, steps, repeats), as_json, "simulator throughput")


@bench_app.command("render")
def bench_render(
    as_json: Annotated[bool, typer.Option("--json", help="print only the JSON result")] = False,
    frames: Annotated[int, typer.Option(min=1, help="frames per measurement")] = 100,
    repeats: Annotated[int, typer.Option(min=1, help="interleaved measurements (median reported)")] = 3,
) -> None:
    """Bare mujoco.Renderer fps vs the pipeline's chest-camera fps on the same scene."""
    from opt2vla.sim.benchmark import bench_render as run

    print_result(run(frames, repeats), as_json, "chest-camera rendering")


@bench_app.command("to")
def bench_to(
    as_json: Annotated[bool, typer.Option("--json", help="print only the JSON result")] = False,
    preset: PresetOption = "local",
) -> None:
    """TO solve times over a preset's whole grid, one process on one core (warm starts within a scene)."""
    from opt2vla.trajopt.benchmark import bench_to as run

    print_result(run(preset), as_json, f"TO solve times ({preset})")


@bench_app.command("ppo")
def bench_ppo(
    as_json: Annotated[bool, typer.Option("--json", help="print only the JSON result")] = False,
    skill: Annotated[str, typer.Option(help="skill whose smoke reference library drives the env")] = "box_pickup",
    num_envs: Annotated[int, typer.Option(min=2, help="environments")] = 128,
    iterations: Annotated[int, typer.Option(min=1, help="timed PPO iterations (after one warm-up)")] = 3,
) -> None:
    """PPO control steps/s including updates vs the raw physics ceiling (mj_step/s on the same cores / 5)."""
    from opt2vla.control.benchmark import bench_ppo as run

    print_result(run(_smoke_library(skill), skill, num_envs, iterations), as_json, "PPO throughput")


def _smoke_library(skill: str):
    """The smoke preset's reference library of SKILL, solved here (a few seconds)."""
    from opt2vla.control.references import ReferenceLibrary
    from opt2vla.skills import get_skill
    from opt2vla.trajopt.library import case_groups, solve_group, tables
    from schemas.presets import get_preset

    get_skill(skill)
    config = get_preset("smoke").to_generation[skill]
    knots, _ = tables([r for group in case_groups(config) for r in solve_group(group, config.solver)])
    return ReferenceLibrary(knots)


@bench_app.command("vla")
def bench_vla(
    as_json: Annotated[bool, typer.Option("--json", help="print only the JSON result")] = False,
    preset: Annotated[str, typer.Option("--preset", help="whose VLA sizes are timed")] = "bench",
    release: Annotated[str, typer.Option(help="NAME or NAME@VERSION whose frames train")] = "g1-force-local",
    variant: Annotated[str, typer.Option(help="C0-C8")] = "C7",
    steps: Annotated[int, typer.Option(min=1, help="timed training steps per path")] = 10,
    repeats: Annotated[int, typer.Option(min=5, help="timed chunk inferences")] = 50,
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
) -> None:
    """VLA planner on the preset's torch threads (2): latency of one 16-step chunk at batch 1 from a raw image
    (p50/p95 ms; target p95 <= 50 ms of the 200 ms at 5 Hz), and training samples/s with cached features vs decoding
    the video and running the encoders each step (target >= 5x), and vs the cached path on one thread
    ('threads_ratio'). The release's features are computed first if not cached."""
    from opt2vla.vla.benchmark import bench_latency, bench_training
    from opt2vla.vla.features import load_features
    from opt2vla.vla.samples import load_release_table
    from schemas.presets import get_preset
    from schemas.vla import variant_spec
    from storage import fetch_artifact
    from storage.releases import pull_release, resolve_release
    from tasks.vla import FEATURES_STAGE, compute_release_features

    variant_spec(variant)
    config = get_preset(preset).vla
    opened = open_checked_store(store, s3_endpoint_url, write=True)
    record = resolve_release(opened, release)
    with tempfile.TemporaryDirectory(prefix="bench_vla_") as tmp:
        root = Path(tmp) / "release"
        pull_release(opened, record, root, ["lerobot"])
        ref = compute_release_features.fn(record, config.model, opened.url, 0, config.torch_threads)
        features = load_features(fetch_artifact(opened, FEATURES_STAGE, ref.digest, Path(tmp) / "features"))
        table = load_release_table(root)
        result = {"preset": preset, "release": f"{record['name']}@{record['version']}",
                  "latency": bench_latency(table, config, variant, repeats, config.torch_threads),
                  "training": bench_training(root / "lerobot", table, features, config, variant, steps)}
    result |= {"p95_ms": result["latency"]["p95_ms"],
               "cached_vs_decoded_ratio": result["training"]["cached_vs_decoded_ratio"],
               "threads_ratio": result["training"]["threads_ratio"]}
    print_result(result, as_json, "VLA planner")


@bench_app.command("write")
def bench_write(
    as_json: Annotated[bool, typer.Option("--json", help="print only the JSON result")] = False,
    skill: Annotated[str, typer.Option(help="skill whose recorded episode is written")] = "box_pickup",
    episodes: Annotated[int, typer.Option(min=2, help="episodes written (copies of one recorded episode)")] = 8,
) -> None:
    """Dataset write frames/s: two shards with streaming encoding + LeRobot aggregation vs LeRobot's native
    add_frame/save_episode (PNG path) on the same frames."""
    from opt2vla.rollouts.benchmark import bench_write as run

    print_result(run(_smoke_library(skill), skill, episodes), as_json, "dataset write")


@bench_app.command("shards")
def bench_shards(
    as_json: Annotated[bool, typer.Option("--json", help="print only the JSON result")] = False,
    skill: Annotated[str, typer.Option(help="skill recorded")] = "box_pickup",
    shards: Annotated[int, typer.Option(min=2, help="one-episode shards recorded")] = 4,
    cluster: Annotated[str, typer.Option(help=(
        "local: a process pool of one worker vs two; dask: a Dask cluster on loopback (deploy/dask's scripts) of "
        "one worker vs two, the shards written to a real SeaweedFS store and compared with the local pool's"))]
    = "local",
) -> None:
    """Rollout shards (simulation, rendering, MCAP, LeRobot writing) on one worker vs two."""
    if cluster not in ("local", "dask"):
        raise ConfigError(f"--cluster {cluster!r}: give local or dask")
    if cluster == "dask":
        def call():
            from flows.benchmark import bench_dask_shards  # imports Prefect: after run_flow configured its logging

            return bench_dask_shards(skill, shards)

        print_result(run_flow(call), as_json, "rollout shards on Dask")
        return
    from opt2vla.rollouts.benchmark import bench_shards as run

    print_result(run(_smoke_library(skill), skill, shards), as_json, "rollout shards")


@bench_app.command("factory")
def bench_factory(
    as_json: Annotated[bool, typer.Option("--json", help="print only the JSON result")] = False,
    preset: PresetOption = "smoke",
) -> None:
    """First factory run into an empty store vs an unchanged rerun, against the same Prefect server."""
    import time

    def call():
        from flows.factory import factory

        with tempfile.TemporaryDirectory(prefix="bench_factory_") as tmp:
            start = time.perf_counter()
            factory(preset=preset, store=tmp)
            first = time.perf_counter() - start
            start = time.perf_counter()
            factory(preset=preset, store=tmp)
            rerun = time.perf_counter() - start
        return {"preset": preset, "first_run_s": first, "rerun_s": rerun, "ratio": rerun / first}

    print_result(run_flow(call), as_json, "factory rerun")
