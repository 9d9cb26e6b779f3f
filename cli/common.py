"""The CLI's apps, shared options and helpers: store checks, running a flow, one-line errors."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table
from rich.text import Text

from schemas.errors import ConfigError
from storage.paths import check_writable

app = typer.Typer(
    help="Opt2VLA: a force-aware humanoid data factory for the Unitree G1.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)


scene_app = typer.Typer(help="Build and look at the skill scenes.", no_args_is_help=True)


stage_app = typer.Typer(help="Run one factory stage alone (cached like every stage).", no_args_is_help=True)


artifacts_app = typer.Typer(help="Stored artifacts: list, show, verify, fetch (to a folder), put (a fetched folder "
                                 "back into a store).", no_args_is_help=True)


robot_app = typer.Typer(help="The G1 model: MuJoCo and Pinocchio.", no_args_is_help=True)


dataset_app = typer.Typer(help="Released datasets: list, info, pull, verify, diff.", no_args_is_help=True)


eval_app = typer.Typer(help="Evaluate the controllers and the VLA planners with the paper's protocols.",
                       no_args_is_help=True)


bench_app = typer.Typer(help="Benchmarks; each prints one JSON object as its last line.", no_args_is_help=True)


app.add_typer(scene_app, name="scene")


app.add_typer(stage_app, name="stage")


app.add_typer(artifacts_app, name="artifacts")


app.add_typer(robot_app, name="robot")


app.add_typer(dataset_app, name="dataset")


app.add_typer(eval_app, name="eval")


app.add_typer(bench_app, name="bench")


console = Console(stderr=True, soft_wrap=True, markup=False, highlight=False)
"""Messages, progress and tables for a person. Markup is off: paths, names, store keys and record fields are
untrusted text (a folder named ``p_br[/b]`` must print as itself), so colour is given as a style, never as markup."""
stdout = Console(soft_wrap=True, markup=False, highlight=False)
"""Tables a command answers with (``dataset list``, ``artifacts list``): the data a user pipes goes to stdout."""


def print_error(message: str) -> None:
    """The one ``error: ...`` line a failed command ends with."""
    console.print(Text.assemble(("error:", "bold red"), " ", message))


DEBUG_ENV = "OPT2VLA_DEBUG"
"""Set to 1 (or pass ``--debug``) to see the full traceback of an error instead of its one line."""
VERBOSE_ENV = "OPT2VLA_VERBOSE"
"""Set to 1 (or pass ``--verbose``) to see every Prefect log line of a flow run on the console."""


@app.callback()
def _global_options(
    debug: Annotated[bool, typer.Option("--debug", help=f"show the full traceback of an error (or {DEBUG_ENV}=1)")]
    = False,
    verbose: Annotated[bool, typer.Option("--verbose", help=(
        f"print every log line of a flow run on the console (or {VERBOSE_ENV}=1); by default the console shows "
        "progress bars and one line per finished step, and the full logs are in the Prefect UI"))] = False,
) -> None:
    if debug:
        os.environ[DEBUG_ENV] = "1"  # read by main(), and inherited by the flows' worker processes
    if verbose:
        os.environ[VERBOSE_ENV] = "1"


def _flag(name: str) -> bool:
    return os.environ.get(name, "").strip().lower() in ("1", "true", "yes", "on")


def debugging() -> bool:
    return _flag(DEBUG_ENV)


def verbose() -> bool:
    return _flag(VERBOSE_ENV) or debugging()


def print_result(result: dict, as_json: bool, title: str) -> None:
    if not as_json:
        table = Table(title=title)
        table.add_column("metric")
        table.add_column("value", justify="right")
        for key, value in result.items():
            table.add_row(key, f"{value:.6g}" if isinstance(value, float) else str(value))
        console.print(table)
    print(json.dumps(result))


StoreOption = Annotated[str, typer.Option("--store", metavar="URL", help="object store: a path, file:///abs/path or s3://bucket/prefix")]


EndpointOption = Annotated[str | None, typer.Option("--s3-endpoint-url", metavar="URL", help=(
    "S3 endpoint, e.g. http://127.0.0.1:8333 (else AWS_ENDPOINT_URL_S3 or AWS_ENDPOINT_URL from the environment)"))]


PresetOption = Annotated[str, typer.Option("--preset", metavar="[smoke|local|bench|paper]", help=(
    "smoke (minutes, for tests), local (the factory on 2 cores), bench (hours) or paper (a cluster)"))]


StageArgument = Annotated[str, typer.Argument(help="stage name, e.g. to_generation")]


DigestArgument = Annotated[str, typer.Argument(help="digest or a unique prefix of it")]


DEFAULT_STORE = ".factory/store"


PREFECT_HOME = Path(".factory/prefect")


def open_checked_store(url: str, endpoint: str | None, *, write: bool = False):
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


def _quiet_prefect_console() -> None:
    """Unless debugging (or the user has a logging config), give Prefect, before it is imported here and in the
    worker processes that inherit the environment, a copy of its logging config whose console formatter is
    `traceback_free_formatter` and, unless verbose, whose console handler shows warnings and errors only (the run
    logs still get everything: the API handler is separate). Unless verbose, the tqdm bars of the libraries
    (LeRobot's aggregation, ``datasets``) are off as well: the console has its own bars."""
    import importlib.util

    if not verbose():
        os.environ.setdefault("TQDM_DISABLE", "1")  # read when tqdm is imported, here and in the worker processes
    if debugging() or "PREFECT_LOGGING_SETTINGS_PATH" in os.environ:
        return
    spec = importlib.util.find_spec("prefect")  # finds the package without importing it
    default = Path(next(iter(spec.submodule_search_locations or []))) / "logging" / "logging.yml"
    original = "(): prefect.logging.formatters.PrefectFormatter"
    text = default.read_text()
    if original not in text:
        return  # another Prefect layout: keep its logging as it is
    PREFECT_HOME.mkdir(parents=True, exist_ok=True)
    path = PREFECT_HOME / "logging.yml"
    text = text.replace(original, "(): cli.common.traceback_free_formatter")
    console_level = "  console:\n    level: 0\n"
    if not verbose() and console_level in text:
        text = text.replace(console_level, "  console:\n    level: WARNING\n")
    if not verbose():  # their "Still processing items: N remaining" at exit only says that the queues drain
        text = text.replace("\nloggers:\n", "\nloggers:\n" + "".join(
            f"  {worker}:\n    level: ERROR\n" for worker in ("EventsWorker", "APILogWorker")), 1)
    path.write_text(text)
    os.environ["PREFECT_LOGGING_SETTINGS_PATH"] = str(path.absolute())


def run_flow(call):
    """Run a flow against a Prefect server (the user's PREFECT_API_URL, or a local one started for the run)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _quiet_prefect_console()
    from contextlib import nullcontext

    from cli.progress import ConsoleProgress
    from flows.server import prefect_server, running_served

    if not os.environ.get("PREFECT_API_URL") and (served := running_served(PREFECT_HOME)):
        os.environ["PREFECT_API_URL"] = served
        console.print(f"using the Prefect server of the running `opt2vla serve`: {served.removesuffix('/api')}")
    with prefect_server(PREFECT_HOME), nullcontext() if verbose() else ConsoleProgress(console):
        return call()


SkillsOption = Annotated[list[str] | None, typer.Option("--skill", help="skill(s); default: all three")]


ClusterOption = Annotated[str | None, typer.Option("--cluster", help=(
    "tcp://HOST:PORT of a Dask scheduler: run trajectory groups and rollout shards on its workers (workers on "
    "other hosts need an s3:// store); default: a local pool of 2 processes"))]


def checked_cluster(cluster: str | None, store_url: str) -> None:
    if cluster is not None:
        from flows.params import check_cluster

        check_cluster(cluster, store_url)


def checked_stage_inputs(
    skill: list[str] | None, preset: str, store: str, endpoint: str | None, cluster: str | None = None
) -> tuple[list[str], str]:
    """Validate the skills, the preset and the cluster address and open the store, before any server starts:
    (skills, store URL)."""
    from opt2vla.skills import get_skill
    from schemas.presets import get_preset
    from schemas.skills import SKILLS

    skills = list(skill or SKILLS)
    for name in skills:
        get_skill(name)
    get_preset(preset)
    url = open_checked_store(store, endpoint, write=True).url
    checked_cluster(cluster, url)
    return skills, url


def print_refs(refs: dict) -> None:
    """Each artifact a stage returned, one line on stdout: name, digest, its summary in words."""
    from opt2vla.progress import summary_text

    for name, ref in refs.items():
        console.print(f"{name}: {ref.digest[:12]}: {summary_text(ref.summary)}")


VariantsOption = Annotated[list[str] | None, typer.Option("--variant", help="MO, FC or FCT; default: all")]


FactoryVariantsOption = Annotated[list[str] | None, typer.Option("--variant", help=(
    "MO, FC or FCT (repeat for several); default: FCT, the factory's controller. MO and FC are Table I's "
    "baselines, trained from scratch: hours each at bench"))]


RUNS = Path(".runs")
"""The ignored run folder: where evaluations write unless ``--out`` names a folder to commit (e.g. results/)."""


def checked_variants(variant: list[str] | None, default: tuple[str, ...] | None = None) -> list:
    """The named controller variants, or ``default`` (every variant when None) when none is named."""
    from schemas.control import Variant

    allowed = [v.value for v in Variant]
    bad = [v for v in variant or [] if v not in allowed]
    if bad:
        raise ConfigError(f"unknown variant {bad[0]!r} (allowed: {', '.join(allowed)})")
    return [Variant(v) for v in (variant or default or allowed)]


VlaVariantsOption = Annotated[list[str] | None, typer.Option("--variant", help=(
    "C0-C8 (the paper's Table II; C7 is its planner); default: the preset's (local: C0 and C7, bench: all nine)"))]


ReleaseArgument = Annotated[str, typer.Argument(help="NAME (the latest version) or NAME@VERSION")]


TrainedOnOption = Annotated[str | None, typer.Option("--release", help=(
    "NAME or NAME@VERSION the variants trained on; default: the preset's release, latest version"))]


def checked_vla_inputs(variant: list[str] | None, out: Path, store: str, endpoint: str | None) -> tuple[Path, str]:
    """Validate the variants and the output folder and open the store: (output folder, store URL)."""
    from schemas.vla import variant_spec

    for name in variant or []:
        variant_spec(name)
    return check_writable(out, folder=True, what="the output folder"), open_checked_store(store, endpoint).url
