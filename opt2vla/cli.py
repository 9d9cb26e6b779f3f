"""The ``opt2vla`` command line: one CLI, ``--help`` on every command."""

from __future__ import annotations

import json
import os
import sys
import tempfile
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from schemas.errors import ConfigError
from storage.errors import StorageError
from storage.paths import check_writable

app = typer.Typer(
    help="Opt2VLA: a force-aware humanoid data factory for the Unitree G1.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
scene_app = typer.Typer(help="Build and look at the skill scenes.", no_args_is_help=True)
stage_app = typer.Typer(help="Run one factory stage alone (cached like every stage).", no_args_is_help=True)
artifacts_app = typer.Typer(help="Stored artifacts: list, show, verify.", no_args_is_help=True)
robot_app = typer.Typer(help="The G1 model: MuJoCo and Pinocchio.", no_args_is_help=True)
dataset_app = typer.Typer(help="Released datasets: list, info, pull, verify, diff.", no_args_is_help=True)
eval_app = typer.Typer(help="Evaluate trained controllers with the paper's protocol.", no_args_is_help=True)
bench_app = typer.Typer(help="Benchmarks; each prints one JSON object as its last line.", no_args_is_help=True)
app.add_typer(scene_app, name="scene")
app.add_typer(stage_app, name="stage")
app.add_typer(artifacts_app, name="artifacts")
app.add_typer(robot_app, name="robot")
app.add_typer(dataset_app, name="dataset")
app.add_typer(eval_app, name="eval")
app.add_typer(bench_app, name="bench")
console = Console(stderr=True, soft_wrap=True)
DEBUG_ENV = "OPT2VLA_DEBUG"
"""Set to 1 (or pass ``--debug``) to see the full traceback of an error instead of its one line."""


@app.callback()
def _global_options(
    debug: Annotated[bool, typer.Option("--debug", help=f"show the full traceback of an error (or {DEBUG_ENV}=1)")]
    = False,
) -> None:
    if debug:
        os.environ[DEBUG_ENV] = "1"  # read by main(), and inherited by the flows' worker processes


def _debugging() -> bool:
    return os.environ.get(DEBUG_ENV, "").strip().lower() in ("1", "true", "yes", "on")


class View(StrEnum):
    chest = "chest"
    overview = "overview"


def _print_result(result: dict, as_json: bool, title: str) -> None:
    if not as_json:
        table = Table(title=title)
        table.add_column("metric")
        table.add_column("value", justify="right")
        for key, value in result.items():
            table.add_row(key, f"{value:.6g}" if isinstance(value, float) else str(value))
        console.print(table)
    print(json.dumps(result))


def _write_png_atomically(image, out: Path) -> None:
    """Write ``image`` to ``out`` through a temporary file in the same folder: no half-written PNG is left."""
    from PIL import Image

    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            Image.fromarray(image).save(f, format="PNG")
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def render_scene(skill: str, out: Path, appearance: int | None, seed: int | None, view: View,
                 table_height_m: float | None = None, box_mass_kg: float | None = None) -> Path:
    import mujoco

    from opt2vla.robot.model import CHEST_CAMERA, default_qpos
    from opt2vla.sim.render import CameraRenderer
    from opt2vla.skills import get_skill
    from opt2vla.skills.sampling import sample_params
    from opt2vla.skills.scene import OVERVIEW_CAMERA
    from schemas.errors import validated

    sk = get_skill(skill)
    overrides = {"appearance": appearance, "table_height_m": table_height_m, "box_mass_kg": box_mass_kg}
    for name, value in overrides.items():
        if value is not None and name not in sk.params_type.model_fields:
            raise ConfigError(f"skill {skill!r} has no parameter {name!r} "
                              f"(its parameters: {', '.join(f for f in sk.params_type.model_fields if f != 'skill')})")
    if seed is None:
        params = validated(sk.params_type, {k: v for k, v in overrides.items() if v is not None})
    else:
        params = sample_params(skill, seed, **overrides)
    model = sk.make_model(params)
    data = mujoco.MjData(model)
    q = default_qpos()
    data.qpos[: q.size] = q
    mujoco.mj_forward(model, data)
    camera, resolution = (CHEST_CAMERA, (320, 240)) if view == View.chest else (OVERVIEW_CAMERA, (640, 480))
    with CameraRenderer(model, camera, resolution) as renderer:
        _write_png_atomically(renderer.render(data), out)
    return out


@scene_app.command("render")
def scene_render(
    skill: Annotated[str, typer.Argument(help="wipe, shelf_push or box_pickup")],
    out: Annotated[Path, typer.Option("--out", help="PNG file to write")],
    appearance: Annotated[int | None, typer.Option(help="appearance index 0-4 (default: 0, or sampled)")] = None,
    seed: Annotated[int | None, typer.Option(help="sample the scene parameters with this seed")] = None,
    view: Annotated[View, typer.Option(help="chest camera (320x240) or third-person overview")] = View.chest,
    table_height_m: Annotated[float | None, typer.Option(help="tabletop height (m), wipe and box_pickup")] = None,
    box_mass_kg: Annotated[float | None, typer.Option(help="box mass (kg), shelf_push and box_pickup")] = None,
) -> None:
    """Render a skill scene with the robot at its default standing pose."""
    check_writable(out, folder=False, what="the PNG")
    path = render_scene(skill, out, appearance, seed, view, table_height_m, box_mass_kg)
    console.print(f"wrote {path}")


@robot_app.command("check")
def robot_check(
    as_json: Annotated[bool, typer.Option("--json", help="print only the JSON result")] = False,
    n_configurations: Annotated[int, typer.Option(min=1, help="random configurations to compare")] = 10,
    seed: Annotated[int, typer.Option(help="seed of the random configurations")] = 0,
) -> None:
    """Compare MuJoCo and Pinocchio: mass matrix, gravity torques, end-effector positions."""
    from opt2vla.robot.consistency import compare

    _print_result(compare(n_configurations, seed), as_json, "MuJoCo vs Pinocchio")


@bench_app.command("sim")
def bench_sim(
    as_json: Annotated[bool, typer.Option("--json", help="print only the JSON result")] = False,
    num_envs: Annotated[int, typer.Option(min=2, help="simulations")] = 256,
    steps: Annotated[int, typer.Option(min=1, help="control steps per measurement")] = 100,
    repeats: Annotated[int, typer.Option(min=1, help="interleaved measurements (median reported)")] = 3,
) -> None:
    """Raw mj_step/s vs control steps/s with a policy-sized MLP in the loop, both on all cores."""
    from opt2vla.sim.benchmark import bench_sim as run

    _print_result(run(num_envs, steps, repeats), as_json, "simulator throughput")


@bench_app.command("render")
def bench_render(
    as_json: Annotated[bool, typer.Option("--json", help="print only the JSON result")] = False,
    frames: Annotated[int, typer.Option(min=1, help="frames per measurement")] = 100,
    repeats: Annotated[int, typer.Option(min=1, help="interleaved measurements (median reported)")] = 3,
) -> None:
    """Bare mujoco.Renderer fps vs the pipeline's chest-camera fps on the same scene."""
    from opt2vla.sim.benchmark import bench_render as run

    _print_result(run(frames, repeats), as_json, "chest-camera rendering")


StoreOption = Annotated[str, typer.Option("--store", help="object store: a path, file:///abs/path or s3://bucket/prefix")]
EndpointOption = Annotated[str | None, typer.Option("--s3-endpoint-url", help="S3 endpoint (else AWS_ENDPOINT_URL)")]
PresetOption = Annotated[str, typer.Option("--preset", help="smoke, local, bench or paper")]
StageArgument = Annotated[str, typer.Argument(help="stage name, e.g. to_generation")]
DigestArgument = Annotated[str, typer.Argument(help="digest or a unique prefix of it")]
DEFAULT_STORE = ".factory/store"
PREFECT_HOME = Path(".factory/prefect")


def _open_checked_store(url: str, endpoint: str | None, *, write: bool = False):
    """Open the store and check that it answers (and, with `write`, that it may be written: the stages write), so a
    bad URL, key or permission fails in one line before any work."""
    from storage import open_store
    from storage.store import validate_endpoint_url

    if endpoint is not None:
        os.environ["AWS_ENDPOINT_URL_S3"] = validate_endpoint_url(endpoint)  # inherited by the worker processes
    store = open_store(url, s3_endpoint_url=endpoint)
    store.check(write=write)
    return store


def traceback_free_formatter(**kwargs):
    """Prefect's console log formatter without tracebacks: a failed task or flow still logs its one-line message, and
    main() ends the run with one error line (``--debug`` keeps Prefect's own formatter)."""
    import logging

    from prefect.logging.formatters import PrefectFormatter

    class TracebackFree(PrefectFormatter):
        def format(self, record: logging.LogRecord) -> str:
            saved = record.exc_info, record.exc_text, record.stack_info
            record.exc_info, record.exc_text, record.stack_info = None, None, None
            try:
                return super().format(record)
            finally:  # the other handlers (the API's, for the UI) still get the traceback
                record.exc_info, record.exc_text, record.stack_info = saved

    return TracebackFree(**kwargs)


def _quiet_prefect_tracebacks() -> None:
    """Unless debugging (or the user has a logging config), give Prefect, before it is imported here and in the
    worker processes that inherit the environment, a copy of its logging config whose console formatter is
    `traceback_free_formatter`."""
    import importlib.util

    if _debugging() or "PREFECT_LOGGING_SETTINGS_PATH" in os.environ:
        return
    spec = importlib.util.find_spec("prefect")  # finds the package without importing it
    default = Path(next(iter(spec.submodule_search_locations or []))) / "logging" / "logging.yml"
    original = "(): prefect.logging.formatters.PrefectFormatter"
    text = default.read_text()
    if original not in text:
        return  # another Prefect layout: keep its logging as it is
    PREFECT_HOME.mkdir(parents=True, exist_ok=True)
    path = PREFECT_HOME / "logging.yml"
    path.write_text(text.replace(original, "(): opt2vla.cli.traceback_free_formatter"))
    os.environ["PREFECT_LOGGING_SETTINGS_PATH"] = str(path.absolute())


def _run_flow(call):
    """Run a flow against a Prefect server (the user's PREFECT_API_URL, or a local one started for the run)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _quiet_prefect_tracebacks()
    from flows.server import prefect_server

    with prefect_server(PREFECT_HOME):
        return call()


@app.command("factory")
def factory(
    preset: PresetOption = "local",
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
    vla: Annotated[bool, typer.Option(help="fine-tune the preset's VLA variants on the release (--no-vla: stop "
                                           "at the release)")] = True,
) -> None:
    """Run the factory on a preset: TO -> FCT controllers -> rollouts -> a dataset release -> VLA planners, each
    stage cached by its artifact digest (an unchanged rerun reuses everything and publishes nothing new)."""
    from schemas.presets import get_preset

    get_preset(preset)
    url = _open_checked_store(store, s3_endpoint_url, write=True).url

    def call():
        from flows.factory import FactoryParams, factory

        return factory(FactoryParams(preset=preset, store=url, vla=vla))

    _print_release(_run_flow(call), store)


def _print_release(record: dict, store: str) -> None:
    spec = f"{record['name']}@{record['version']}"
    console.print(f"release {spec} ({record['digest'][:12]}): {record['summary']}")
    console.print(f"download: opt2vla dataset pull {spec} --store {store} --to DIR\n"
                  f"load:     LeRobotDataset('opt2vla/{record['name']}', root='DIR/lerobot')")


SkillsOption = Annotated[list[str] | None, typer.Option("--skill", help="skill(s); default: all three")]


def _checked_stage_inputs(
    skill: list[str] | None, preset: str, store: str, endpoint: str | None
) -> tuple[list[str], str]:
    """Validate the skills and the preset and open the store, before any server starts: (skills, store URL)."""
    from opt2vla.skills import get_skill
    from schemas.presets import get_preset
    from schemas.skills import SKILLS

    skills = list(skill or SKILLS)
    for name in skills:
        get_skill(name)
    get_preset(preset)
    return skills, _open_checked_store(store, endpoint, write=True).url


def _print_refs(refs: dict) -> None:
    for name, ref in refs.items():
        console.print(f"{name}: {ref.digest[:12]} {ref.summary}")


@stage_app.command("to")
def stage_to(
    skill: SkillsOption = None,
    preset: PresetOption = "local",
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
) -> None:
    """Whole-body TO over the preset's force and scene grid: one reference library per skill."""
    skills, url = _checked_stage_inputs(skill, preset, store, s3_endpoint_url)

    def call():
        from flows.to_generation import ToGenerationParams, to_generation

        return to_generation(ToGenerationParams(preset=preset, skills=skills, store=url))

    _print_refs(_run_flow(call))


VariantsOption = Annotated[list[str] | None, typer.Option("--variant", help="MO, FC or FCT; default: all")]


def _checked_variants(variant: list[str] | None) -> list:
    from schemas.control import Variant

    allowed = [v.value for v in Variant]
    bad = [v for v in variant or [] if v not in allowed]
    if bad:
        raise ConfigError(f"unknown variant {bad[0]!r} (allowed: {', '.join(allowed)})")
    return [Variant(v) for v in (variant or allowed)]


@stage_app.command("fct")
def stage_fct(
    skill: SkillsOption = None,
    variant: VariantsOption = None,
    preset: PresetOption = "local",
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
) -> None:
    """Train force-conditioned controllers with PPO on the skills' TO libraries (generated first if missing)."""
    variants = _checked_variants(variant)
    skills, url = _checked_stage_inputs(skill, preset, store, s3_endpoint_url)

    def call():
        from flows.fct_training import FctTrainingParams, fct_training

        return fct_training(FctTrainingParams(preset=preset, skills=skills, variants=variants, store=url))

    _print_refs(_run_flow(call))


@stage_app.command("rollouts")
def stage_rollouts(
    skill: SkillsOption = None,
    preset: PresetOption = "local",
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
) -> None:
    """Record the preset's rollout shards with the FCT controllers (trained first if missing)."""
    skills, url = _checked_stage_inputs(skill, preset, store, s3_endpoint_url)

    def call():
        from flows.rollouts import RolloutParams, rollouts

        return rollouts(RolloutParams(preset=preset, skills=skills, store=url))

    for name, refs in _run_flow(call).items():
        _print_refs({f"{name}/{i}": ref for i, ref in enumerate(refs)})


@stage_app.command("release")
def stage_release(
    skill: SkillsOption = None,
    preset: PresetOption = "local",
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
    version: Annotated[str | None, typer.Option(help="version to publish; default: the next vN")] = None,
) -> None:
    """Publish the preset's rollouts as a versioned dataset release (rollouts recorded first if missing)."""
    from storage.releases import check_name

    if version is not None:
        check_name("version", version)
    skills, url = _checked_stage_inputs(skill, preset, store, s3_endpoint_url)

    def call():
        from flows.release import ReleaseParams, release

        return release(ReleaseParams(preset=preset, skills=skills, store=url, version=version))

    _print_release(_run_flow(call), store)


VlaVariantsOption = Annotated[list[str] | None, typer.Option("--variant", help=(
    "C0-C8 (the paper's Table II; C7 is its planner); default: the preset's (local: C0 and C7, bench: all nine)"))]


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
    (``vla_features``), then one policy per variant (``vla_training``: a LeRobot policy folder, curves, offline
    metrics on held-out episodes)."""
    from schemas.presets import get_preset
    from schemas.vla import variant_spec
    from storage.releases import resolve_release

    for name in variant or []:
        variant_spec(name)
    opened = _open_checked_store(store, s3_endpoint_url, write=True)
    resolve_release(opened, release or get_preset(preset).release.name)  # a missing release fails here, serverless

    def call():
        from flows.vla_training import VlaTrainingParams, vla_training

        return vla_training(VlaTrainingParams(preset=preset, release=release, variants=variant, store=opened.url))

    _print_refs(_run_flow(call))


ReleaseArgument = Annotated[str, typer.Argument(help="NAME (the latest version) or NAME@VERSION")]


@dataset_app.command("list")
def dataset_list(store: StoreOption = DEFAULT_STORE, s3_endpoint_url: EndpointOption = None,
                 as_json: Annotated[bool, typer.Option("--json", help="print the version records as JSON")] = False
                 ) -> None:
    """Every published release in the store, oldest first."""
    from storage.releases import list_releases

    records = list_releases(_open_checked_store(store, s3_endpoint_url))
    if as_json:
        print(json.dumps(records))
        return
    table = Table(title=f"releases in {store}")
    for column in ("release", "latest", "episodes", "frames", "size", "created", "digest"):
        table.add_column(column, overflow="fold")
    for r in records:
        summary = r["summary"]
        table.add_row(f"{r['name']}@{r['version']}", "yes" if r["latest"] else "", str(summary.get("episodes")),
                      str(summary.get("frames")), f"{summary.get('bytes', 0) / 1e6:.1f} MB", r["created"][:19],
                      r["digest"][:12])
    Console().print(table)


def _release_json(store, spec: str) -> tuple[dict, dict]:
    from storage.releases import release_manifest, resolve_release

    record = resolve_release(store, spec)
    return record, release_manifest(store, record)


@dataset_app.command("info")
def dataset_info(release: ReleaseArgument, store: StoreOption = DEFAULT_STORE,
                 s3_endpoint_url: EndpointOption = None,
                 as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False) -> None:
    """A release's summary, yield per skill and band (success-gated recording: released episodes / attempts),
    counts per skill and band, formats and sizes, and provenance."""
    from storage.artifacts import artifact_prefix
    from storage.releases import FORMATS, RELEASE_STAGE

    st = _open_checked_store(store, s3_endpoint_url)
    record, manifest = _release_json(st, release)
    sizes = {fmt: sum(e["size"] for n, e in manifest["files"].items() if n.startswith(p))
             for fmt, (p,) in FORMATS.items()}
    episodes = _release_episodes(st, record)
    counts: dict[str, dict[str, int]] = {}
    for e in episodes:
        counts.setdefault(e["skill"], {}).setdefault(e["band"], 0)
        counts[e["skill"]][e["band"]] += 1
    quality = json.loads(st.get_bytes(f"{artifact_prefix(RELEASE_STAGE, record['digest'])}/meta/quality.json"))
    info = {"release": f"{record['name']}@{record['version']}", "digest": record["digest"],
            "created": record["created"], **quality, "summary": record["summary"], "counts": counts,
            "format_bytes": sizes, "files": len(manifest["files"]), "upstream": manifest["upstream"],
            "stage": RELEASE_STAGE}
    _print_result(info, as_json, f"release {info['release']}")


def _release_episodes(store, record: dict) -> list[dict]:
    from storage.artifacts import artifact_prefix
    from storage.releases import RELEASE_STAGE

    raw = store.get_bytes(f"{artifact_prefix(RELEASE_STAGE, record['digest'])}/meta/episodes.jsonl")
    return [json.loads(line) for line in raw.decode().splitlines() if line]


class PullFormat(StrEnum):
    lerobot = "lerobot"
    gr00t = "gr00t"
    mcap = "mcap"
    all = "all"


@dataset_app.command("pull")
def dataset_pull(
    release: ReleaseArgument,
    to: Annotated[Path, typer.Option("--to", help="destination folder (new, empty, or this release's)")],
    format: Annotated[list[PullFormat] | None, typer.Option("--format", help="lerobot, gr00t, mcap or all")] = None,
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
) -> None:
    """Download a release (every file checked against its sha256; an interrupted pull resumes)."""
    from rich.progress import BarColumn, DownloadColumn, Progress, TextColumn

    from storage.releases import FORMATS, pull_release, release_manifest, resolve_release, selected_files

    chosen = [f.value for f in format or [PullFormat.all]]
    formats = list(FORMATS) if "all" in chosen else chosen
    check_writable(to, folder=True, what="to the destination folder")
    st = _open_checked_store(store, s3_endpoint_url)
    record = resolve_release(st, release)
    total = sum(e["size"] for e in selected_files(release_manifest(st, record), formats).values())
    with Progress(TextColumn("{task.description}"), BarColumn(), DownloadColumn(), console=console) as progress:
        bar = progress.add_task(f"{record['name']}@{record['version']}", total=total)
        counts = pull_release(st, record, to, formats, on_file=lambda name, size: progress.advance(bar, size))
    console.print(f"{record['name']}@{record['version']} in {to}: {counts['downloaded']} files downloaded, "
                  f"{counts['kept']} already there; load with LeRobotDataset('opt2vla/{record['name']}', "
                  f"root='{to / 'lerobot'}')")


@dataset_app.command("verify")
def dataset_verify(folder: Annotated[Path, typer.Argument(help="a pulled release folder")]) -> None:
    """Check every file of a pulled release against its manifest; exit 1 naming each problem."""
    from storage.releases import verify_release_dir

    problems = verify_release_dir(folder)
    for problem in problems:
        console.print(f"[red]{problem}[/red]")
    if problems:
        raise typer.Exit(1)
    console.print(f"{folder}: every file matches the manifest")


@dataset_app.command("diff")
def dataset_diff(
    a: Annotated[str, typer.Argument(help="NAME@VERSION")],
    b: Annotated[str, typer.Argument(help="NAME@VERSION")],
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
    as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False,
) -> None:
    """What changed between two releases: counts per skill and band, config and upstream digests, frame schema."""
    from storage.artifacts import artifact_prefix
    from storage.releases import RELEASE_STAGE

    st = _open_checked_store(store, s3_endpoint_url)
    sides = {}
    for spec in (a, b):
        record, manifest = _release_json(st, spec)
        info = json.loads(st.get_bytes(f"{artifact_prefix(RELEASE_STAGE, record['digest'])}/lerobot/meta/info.json"))
        counts: dict[str, int] = {}
        for e in _release_episodes(st, record):
            counts[f"{e['skill']}/{e['band']}"] = counts.get(f"{e['skill']}/{e['band']}", 0) + 1
        sides[spec] = {"counts": counts, "config": manifest["config"], "upstream": manifest["upstream"],
                       "features": info["features"]}

    def changed(key: str) -> dict:
        x, y = sides[a][key], sides[b][key]
        return {k: [x.get(k), y.get(k)] for k in sorted(set(x) | set(y)) if x.get(k) != y.get(k)}

    _print_result({key: changed(key) for key in ("counts", "config", "upstream", "features")}, as_json,
                  f"{a} vs {b} (changed entries: [{a}, {b}])")


@eval_app.command("forces")
def eval_forces(
    skill: SkillsOption = None,
    variant: VariantsOption = None,
    preset: PresetOption = "local",
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
    out: Annotated[Path | None, typer.Option(help="output folder; default results/eval-PRESET")] = None,
    seed: Annotated[int, typer.Option(help="evaluation seed (reset noise)")] = 0,
    students: Annotated[bool, typer.Option(help=(
        "evaluate the trained MO/FC/FCT students (they must exist); --no-students: only the open-loop replay and "
        "the teacher, which need no training"))] = True,
    training_randomization: Annotated[bool, typer.Option(help=(
        "evaluate under the training domain randomization (observation noise, action delay, gains, motor strength, "
        "gravity, table height) instead of the evaluation protocol's reset noise only"))] = False,
) -> None:
    """Force tracking and task success (the paper's Table I with a success column): every library trajectory once
    with the controller in the loop and only the reset noise, for the open-loop TO replay, the privileged teacher and
    the preset's trained students; prints the table and writes JSON, markdown and figures."""
    from tasks.force_evaluation import evaluate_preset

    variants = _checked_variants(variant) if students else []
    out_dir = check_writable(out or Path("results") / f"eval-{preset}", folder=True, what="the output folder")
    skills, url = _checked_stage_inputs(skill, preset, store, s3_endpoint_url)
    command = "opt2vla " + " ".join(sys.argv[1:])
    evaluate_preset(preset, url, skills, variants, out_dir, seed=seed, command=command,
                    training_randomization=training_randomization)
    print((out_dir / "force_tracking.md").read_text())
    console.print(f"written to {out_dir}/: force_tracking.json, force_tracking.md, figures, provenance.json")


TrainedOnOption = Annotated[str | None, typer.Option("--release", help=(
    "NAME or NAME@VERSION the variants trained on; default: the preset's release, latest version"))]


def _checked_vla_inputs(variant: list[str] | None, out: Path, store: str, endpoint: str | None) -> tuple[Path, str]:
    """Validate the variants and the output folder and open the store: (output folder, store URL)."""
    from schemas.vla import variant_spec

    for name in variant or []:
        variant_spec(name)
    return check_writable(out, folder=True, what="the output folder"), _open_checked_store(store, endpoint).url


@eval_app.command("vla-offline")
def eval_vla_offline(
    preset: PresetOption = "local",
    release: TrainedOnOption = None,
    variant: VlaVariantsOption = None,
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
    out: Annotated[Path, typer.Option(help="output folder")] = Path("results"),
) -> None:
    """The planner variants' offline pre-screen on their held-out episodes (end-effector target error, force
    reference MAE, prompt-band agreement of the first chunk step): writes vla_offline.json / .md / .png and
    vla_provenance.json. The variants must be trained (`opt2vla stage vla`)."""
    from tasks.vla import offline_results

    out_dir, url = _checked_vla_inputs(variant, out, store, s3_endpoint_url)
    offline_results(preset, url, release, variant, out_dir, "opt2vla " + " ".join(sys.argv[1:]))
    print((out_dir / "vla_offline.md").read_text())
    console.print(f"written to {out_dir}/: vla_offline.json, vla_offline.md, vla_offline.png, vla_provenance.json")


@eval_app.command("vla")
def eval_vla(
    preset: PresetOption = "local",
    release: TrainedOnOption = None,
    variant: VlaVariantsOption = None,
    scenes: Annotated[int, typer.Option(min=1, help="scenes per skill (the paper's 10)")] = 10,
    mcap: Annotated[bool, typer.Option(help="keep every episode's 200 Hz log as OUT/mcap/*.mcap (Foxglove)")] = True,
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
    out: Annotated[Path, typer.Option(help="output folder")] = Path("results/vla"),
) -> None:
    """Closed-loop evaluation with the paper's protocol: each variant plans at 5 Hz from the chest camera, the
    prompt and the state/torque history, the skill's FCT controller executes at 200 Hz; scenes x three prompts per
    skill (simulator seed 123, inference seed 0), scored by command windows, prompt band and mean force. Rows:
    `oracle` (the FCT controller on the reference commands), `oracle_teacher` (the privileged teacher on them) and
    the variants. Writes Tables II-IV (JSON, Markdown), per-episode scores, failure breakdown, heatmaps."""
    from tasks.vla_evaluation import evaluate_vla

    out_dir, url = _checked_vla_inputs(variant, out, store, s3_endpoint_url)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    evaluate_vla(preset, url, release, variant, out_dir, "opt2vla " + " ".join(sys.argv[1:]), scenes=scenes,
                 mcap=mcap)
    print((out_dir / "closed_loop.md").read_text())
    console.print(f"written to {out_dir}/: closed_loop.json, closed_loop_tracking.json, closed_loop.md, "
                  "closed_loop_episodes.json, closed_loop_failures.json/.png, closed_loop_heatmaps.png, "
                  "provenance.json, mcap/")


@app.command("score")
def score_command(
    files: Annotated[list[Path], typer.Argument(help="episode MCAP logs with the /palm_force topic (release or "
                                                     "evaluation)", exists=True, dir_okay=False)],
    as_json: Annotated[bool, typer.Option("--json", help="print only the JSON result")] = False,
    seed: Annotated[int, typer.Option(help="seed of the bootstrap resampling")] = 0,
    resamples: Annotated[int, typer.Option(min=100, help="bootstrap resamples")] = 2000,
) -> None:
    """The paper's hardware force metrics per skill (read from each file's metadata): force MAE with a 95 %
    bootstrap CI over episodes, R² and calibration slope of the episodes' mean measured vs reference force, over the
    sustained-contact phase (pickup: the final 2 s of holding). The JSON is the last line printed."""
    from opt2vla.evaluation.score import ScoreInputError, score_files

    try:
        result = score_files(files, seed=seed, resamples=resamples)
    except ScoreInputError as exc:
        console.print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False)
        raise typer.Exit(2) from None
    if not as_json:
        def cell(value: float | None) -> str:
            return "—" if value is None else f"{value:.3g}"

        table = Table(title=f"force tracking over the sustained contact ({len(files)} files)")
        for column in ("skill", "scored/episodes", "samples", "MAE (N)", "95 % CI (N)", "R²", "slope"):
            table.add_column(column, justify="left" if column == "skill" else "right")
        for skill, m in result["skills"].items():
            ci = m["mae_ci95_n"]
            table.add_row(skill, f"{m['scored_episodes']}/{m['episodes']}", str(m["samples"]), cell(m["mae_n"]),
                          "—" if ci is None else f"{cell(ci[0])}–{cell(ci[1])}", cell(m["r2"]),
                          cell(m["calibration_slope"]))
        console.print(table)
    print(json.dumps(result))


def _resolve(stage: str, digest: str, store: str, endpoint: str | None):
    """(store, manifest) of the one artifact of `stage` whose digest starts with `digest` (checked first)."""
    from storage.artifacts import check_digest_prefix, resolve_artifact

    check_digest_prefix(digest)
    opened = _open_checked_store(store, endpoint)
    return opened, resolve_artifact(opened, stage, digest)


@artifacts_app.command("list")
def artifacts_list(
    stage: Annotated[str | None, typer.Option(help="only this stage")] = None,
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
    as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False,
) -> None:
    """Complete artifacts in the store (incomplete writes are never listed)."""
    from storage import list_artifacts

    manifests = list_artifacts(_open_checked_store(store, s3_endpoint_url), stage)
    if as_json:
        print(json.dumps([{k: m[k] for k in ("stage", "digest", "created_at", "summary")} for m in manifests]))
        return
    table = Table(title=f"artifacts in {store}")
    for column in ("stage", "digest", "created", "files", "summary"):
        table.add_column(column)
    for m in manifests:
        summary = ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in m["summary"].items())
        table.add_row(m["stage"], m["digest"][:12], m["created_at"], str(len(m["files"])), summary)
    Console().print(table)


@artifacts_app.command("show")
def artifacts_show(
    stage: StageArgument,
    digest: DigestArgument,
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
) -> None:
    """Print an artifact's manifest (config, seed, code version, upstream digests, files, summary)."""
    print(json.dumps(_resolve(stage, digest, store, s3_endpoint_url)[1], indent=2))


@artifacts_app.command("fetch")
def artifacts_fetch(
    stage: StageArgument,
    digest: DigestArgument,
    to: Annotated[Path, typer.Option("--to", help="destination folder")],
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
) -> None:
    """Download an artifact's files and manifest into a folder, each file checked against its sha256 first."""
    from storage import fetch_artifact

    check_writable(to, folder=True, what="to the destination folder")
    opened, manifest = _resolve(stage, digest, store, s3_endpoint_url)
    fetch_artifact(opened, stage, manifest["digest"], to)
    console.print(f"{stage}/{manifest['digest'][:12]} in {to}: {len(manifest['files'])} files verified")


@artifacts_app.command("verify")
def artifacts_verify(
    stage: StageArgument,
    digest: DigestArgument,
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
) -> None:
    """Recompute every file's size and sha256 against the manifest; exit 1 naming each problem."""
    from storage import verify_artifact

    opened, manifest = _resolve(stage, digest, store, s3_endpoint_url)
    problems = verify_artifact(opened, stage, manifest["digest"])
    for problem in problems:
        console.print(f"[red]corrupt:[/] {problem}", highlight=False)
    if problems:
        raise typer.Exit(1)
    console.print(f"ok: {stage}/{manifest['digest'][:12]}, {len(manifest['files'])} files verified")


@app.command("serve")
def serve(
    host: Annotated[str, typer.Option(help="address of the Prefect server and UI")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="port of the Prefect server and UI")] = 4200,
    schedule: Annotated[str, typer.Option(help="cron schedule of the factory rebuild, or 'off'")] = "0 3 * * 1",
    preset: PresetOption = "local",
    store: StoreOption = DEFAULT_STORE,
) -> None:
    """Start the Prefect server (UI at http://HOST:PORT) and serve every stage as a deployment; the factory
    deployment rebuilds on SCHEDULE (default: Mondays 03:00)."""
    from flows.deployments import serve_all
    from flows.server import prefect_server

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    url = _open_checked_store(store, None, write=True).url
    with prefect_server(PREFECT_HOME, port=port, host=host) as api:
        console.print(f"Prefect UI: {api.removesuffix('/api')}   (Ctrl-C stops the server)")
        serve_all(None if schedule == "off" else schedule, preset, url)


@app.command("replay")
def replay_command(
    skill: Annotated[str, typer.Argument(help="wipe, shelf_push or box_pickup")],
    force_n: Annotated[float, typer.Option("--force-n", min=0.0, max=20.0, help="prescribed contact force (N)")] = 10.0,
    as_json: Annotated[bool, typer.Option("--json", help="print only the JSON result")] = False,
) -> None:
    """Solve the nominal scene's TO at FORCE_N and replay it open loop in MuJoCo (PD on the TO joints plus torque
    feedforward, no force feedback): measured vs prescribed palm force over the last 2 s, and the skill's success."""
    from opt2vla.trajopt.consistency import replay_summary

    _print_result(replay_summary(skill, force_n), as_json, f"TO replayed in MuJoCo: {skill} at {force_n} N")


@bench_app.command("to")
def bench_to(
    as_json: Annotated[bool, typer.Option("--json", help="print only the JSON result")] = False,
    preset: PresetOption = "local",
) -> None:
    """TO solve times over a preset's whole grid, one process on one core (warm starts within a scene)."""
    from opt2vla.trajopt.benchmark import bench_to as run

    _print_result(run(preset), as_json, f"TO solve times ({preset})")


@bench_app.command("ppo")
def bench_ppo(
    as_json: Annotated[bool, typer.Option("--json", help="print only the JSON result")] = False,
    skill: Annotated[str, typer.Option(help="skill whose smoke reference library drives the env")] = "box_pickup",
    num_envs: Annotated[int, typer.Option(min=2, help="environments")] = 128,
    iterations: Annotated[int, typer.Option(min=1, help="timed PPO iterations (after one warm-up)")] = 3,
) -> None:
    """PPO control steps/s including updates vs the raw physics ceiling (mj_step/s on the same cores / 5)."""
    from opt2vla.control.benchmark import bench_ppo as run

    _print_result(run(_smoke_library(skill), skill, num_envs, iterations), as_json, "PPO throughput")


def _smoke_library(skill: str):
    """The smoke preset's reference library of ``skill``, solved here (a few seconds)."""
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
    """VLA planner on 2 threads: latency of one 16-step chunk at batch 1 from a raw image (p50/p95 ms; target
    p95 <= 50 ms of the 200 ms at 5 Hz), and training samples/s with cached features vs decoding the video and
    running the encoders each step (target >= 5x). The release's features are computed first if not cached."""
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
    opened = _open_checked_store(store, s3_endpoint_url, write=True)
    record = resolve_release(opened, release)
    with tempfile.TemporaryDirectory(prefix="bench_vla_") as tmp:
        root = Path(tmp) / "release"
        pull_release(opened, record, root, ["lerobot"])
        ref = compute_release_features.fn(record, config.model, opened.url, 0)
        features = load_features(fetch_artifact(opened, FEATURES_STAGE, ref.digest, Path(tmp) / "features"))
        table = load_release_table(root)
        result = {"preset": preset, "release": f"{record['name']}@{record['version']}",
                  "latency": bench_latency(table, config, variant, repeats),
                  "training": bench_training(root / "lerobot", table, features, config, variant, steps)}
    result |= {"p95_ms": result["latency"]["p95_ms"],
               "cached_vs_decoded_ratio": result["training"]["cached_vs_decoded_ratio"]}
    _print_result(result, as_json, "VLA planner")


@bench_app.command("write")
def bench_write(
    as_json: Annotated[bool, typer.Option("--json", help="print only the JSON result")] = False,
    skill: Annotated[str, typer.Option(help="skill whose recorded episode is written")] = "box_pickup",
    episodes: Annotated[int, typer.Option(min=2, help="episodes written (copies of one recorded episode)")] = 8,
) -> None:
    """Dataset write frames/s: two shards with streaming encoding + LeRobot aggregation vs LeRobot's native
    add_frame/save_episode (PNG path) on the same frames."""
    from opt2vla.rollouts.benchmark import bench_write as run

    _print_result(run(_smoke_library(skill), skill, episodes), as_json, "dataset write")


@bench_app.command("shards")
def bench_shards(
    as_json: Annotated[bool, typer.Option("--json", help="print only the JSON result")] = False,
    skill: Annotated[str, typer.Option(help="skill recorded")] = "box_pickup",
    shards: Annotated[int, typer.Option(min=2, help="one-episode shards recorded")] = 4,
) -> None:
    """Rollout shards (simulation, rendering, MCAP, LeRobot writing) on one worker process vs two."""
    from opt2vla.rollouts.benchmark import bench_shards as run

    _print_result(run(_smoke_library(skill), skill, shards), as_json, "rollout shards")


@bench_app.command("factory")
def bench_factory(
    as_json: Annotated[bool, typer.Option("--json", help="print only the JSON result")] = False,
    preset: PresetOption = "smoke",
) -> None:
    """First factory run into an empty store vs an unchanged rerun, against the same Prefect server."""
    import time

    def call():
        from flows.factory import FactoryParams, factory

        with tempfile.TemporaryDirectory(prefix="bench_factory_") as tmp:
            params = FactoryParams(preset=preset, store=tmp)
            start = time.perf_counter()
            factory(params)
            first = time.perf_counter() - start
            start = time.perf_counter()
            factory(params)
            rerun = time.perf_counter() - start
        return {"preset": preset, "first_run_s": first, "rerun_s": rerun, "ratio": rerun / first}

    _print_result(_run_flow(call), as_json, "factory rerun")


def main() -> None:
    """Run the CLI; any error (bad input, a store that refuses, a failed stage) ends in one line naming it and a
    non-zero exit: 2 for bad input and storage or file problems, 1 for anything else. ``--debug`` /
    ``OPT2VLA_DEBUG=1`` show the traceback instead."""
    try:
        app()
    except Exception as exc:
        if _debugging():
            raise
        expected = isinstance(exc, ConfigError | StorageError | OSError)
        message = " ".join(str(exc).split()) or repr(exc)
        shown = message if expected else f"{type(exc).__name__}: {message}"
        console.print(f"[bold red]error:[/] {escape(shown)}", highlight=False)
        sys.exit(2 if expected else 1)


if __name__ == "__main__":
    main()
