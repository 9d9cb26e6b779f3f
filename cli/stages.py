"""`factory`, `stage ...` and `serve`: the factory's flows from the command line."""

from __future__ import annotations

import os
from typing import Annotated

import typer

from cli.common import (
    DEFAULT_STORE,
    PREFECT_HOME,
    ClusterOption,
    EndpointOption,
    FactoryVariantsOption,
    PresetOption,
    SkillsOption,
    StoreOption,
    VlaVariantsOption,
    app,
    checked_cluster,
    checked_stage_inputs,
    checked_variants,
    console,
    open_checked_store,
    print_refs,
    run_flow,
    stage_app,
)
from flows.params import DEFAULT_SCHEDULE
from schemas.errors import ConfigError


@app.command("factory")
def factory(
    preset: PresetOption = "local",
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
    vla: Annotated[bool, typer.Option(help="fine-tune the preset's VLA variants on the release (--no-vla: stop "
                                           "at the release)")] = True,
    cluster: ClusterOption = None,
) -> None:
    """Run the factory on a preset: TO -> FCT controllers -> rollouts -> a dataset release -> VLA planners, each
    stage cached by its artifact digest (an unchanged rerun reuses everything and publishes nothing new)."""
    from schemas.presets import get_preset

    get_preset(preset)
    url = open_checked_store(store, s3_endpoint_url, write=True).url
    checked_cluster(cluster, url)

    def call():
        from flows.factory import factory

        return factory(preset=preset, store=url, cluster=cluster, vla=vla)

    _print_release(run_flow(call), store)


def _print_release(record: dict, store: str) -> None:
    from storage import open_store
    from storage.releases import download_and_load
    from tasks.release import release_headline, summary_line

    console.print(f"{release_headline(record)}, digest {record['digest'][:12]}: {summary_line(record['summary'])}")
    download, load = download_and_load(record, open_store(store))
    console.print(f"download: {download}\nload:     {load}")


@stage_app.command("to")
def stage_to(
    skill: SkillsOption = None,
    preset: PresetOption = "local",
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
    cluster: ClusterOption = None,
) -> None:
    """Whole-body TO over the preset's force and scene grid: one reference library per skill."""
    skills, url = checked_stage_inputs(skill, preset, store, s3_endpoint_url, cluster)

    def call():
        from flows.to_generation import to_generation

        return to_generation(preset=preset, store=url, cluster=cluster, skills=skills)

    print_refs(run_flow(call))


@stage_app.command("fct")
def stage_fct(
    skill: SkillsOption = None,
    variant: FactoryVariantsOption = None,
    preset: PresetOption = "local",
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
    cluster: ClusterOption = None,
) -> None:
    """Train the force-conditioned controllers (FCT by default; MO / FC with --variant) on the skills' TO libraries
    (generated first if missing): DAgger from the privileged feedback teacher, then PPO fine-tuning where the preset
    asks for iterations.

    Examples: 'opt2vla stage fct --preset smoke --skill wipe' (minutes);
    'opt2vla stage fct --preset local --variant MO --variant FC' (Table I's baselines)."""
    variants = checked_variants(variant, default=("FCT",))
    skills, url = checked_stage_inputs(skill, preset, store, s3_endpoint_url, cluster)

    def call():
        from flows.fct_training import fct_training

        return fct_training(preset=preset, store=url, cluster=cluster, skills=skills, variants=variants)

    print_refs(run_flow(call))


@stage_app.command("rollouts")
def stage_rollouts(
    skill: SkillsOption = None,
    preset: PresetOption = "local",
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
    cluster: ClusterOption = None,
) -> None:
    """Record the preset's rollout shards with the FCT controllers (trained first if missing)."""
    skills, url = checked_stage_inputs(skill, preset, store, s3_endpoint_url, cluster)

    def call():
        from flows.rollouts import rollouts

        return rollouts(preset=preset, store=url, cluster=cluster, skills=skills)

    for name, refs in run_flow(call).items():
        print_refs({f"{name}/{i}": ref for i, ref in enumerate(refs)})


@stage_app.command("release")
def stage_release(
    skill: SkillsOption = None,
    preset: PresetOption = "local",
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
    version: Annotated[str | None, typer.Option(help="version to publish; default: the next vN")] = None,
    cluster: ClusterOption = None,
) -> None:
    """Publish the preset's rollouts as a versioned dataset release (rollouts recorded first if missing)."""
    from storage.releases import check_publish_version

    if version is not None:
        check_publish_version(version)
    skills, url = checked_stage_inputs(skill, preset, store, s3_endpoint_url, cluster)

    def call():
        from flows.release import release

        return release(preset=preset, store=url, cluster=cluster, skills=skills, version=version)

    _print_release(run_flow(call), store)


@stage_app.command("vla")
def stage_vla(
    preset: PresetOption = "local",
    release: Annotated[str | None, typer.Option(help="NAME or NAME@VERSION; default: the preset's release, "
                                                     "latest version")] = None,
    variant: VlaVariantsOption = None,
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
) -> None:
    """Fine-tune the VLA planner on a published release: the frozen encoders' features once per release
    ('vla_features'), then one policy per variant ('vla_training': a LeRobot policy folder, curves, offline
    metrics on held-out episodes)."""
    from schemas.presets import get_preset
    from schemas.vla import variant_spec
    from storage.releases import resolve_release

    for name in variant or []:
        variant_spec(name)
    opened = open_checked_store(store, s3_endpoint_url, write=True)
    resolve_release(opened, release or get_preset(preset).release.name)  # a missing release fails here, serverless

    def call():
        from flows.vla_training import vla_training

        return vla_training(preset=preset, store=opened.url, release=release, variants=variant)

    print_refs(run_flow(call))


@app.command("serve")
def serve(
    host: Annotated[str, typer.Option(help="address of the Prefect server and UI")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="port of the Prefect server and UI")] = 4200,
    schedule: Annotated[str, typer.Option(help="cron schedule of the factory rebuild, or 'off'")] = DEFAULT_SCHEDULE,
    preset: PresetOption = "local",
    store: StoreOption = DEFAULT_STORE,
) -> None:
    """Start the Prefect server (UI at http://HOST:PORT) and serve every stage as a deployment; the factory
    deployment rebuilds on SCHEDULE (default: Mondays 03:00)."""
    from flows.deployments import serve_all
    from flows.server import prefect_server, recorded_as_served

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    cron = _checked_schedule(schedule)
    url = open_checked_store(store, None, write=True).url
    with prefect_server(PREFECT_HOME, port=port, host=host) as api, recorded_as_served(PREFECT_HOME, api):
        console.print(f"Prefect UI: {api.removesuffix('/api')}   (Ctrl-C stops the server; stage commands started "
                      "from this folder run on it)")
        serve_all(cron, preset, url)


def _checked_schedule(schedule: str) -> str | None:
    """The cron string (None for 'off'), refused in one line before the server starts if Prefect cannot read it."""
    if schedule == "off":
        return None
    from prefect.client.schemas.schedules import CronSchedule
    from pydantic import ValidationError

    try:
        CronSchedule(cron=schedule)
    except ValidationError:
        raise ConfigError(f"--schedule {schedule!r} is not a cron string (five fields: minute hour day-of-month "
                          "month day-of-week, e.g. '0 3 * * 1'), nor 'off'") from None
    return schedule
