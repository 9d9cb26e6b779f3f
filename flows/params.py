"""What every flow's parameters share: the preset, the store and where mapped work runs (the first fields of each
deployment's form), and the task runner that the last one picks. Each flow takes its parameters flat, typed with
these annotations (and its own), so the Prefect UI shows one field per parameter, with choices where the values are
fixed, and Prefect refuses a wrong value before a run starts. Prefect is imported only when a runner is made: the
command line imports this module before it configures Prefect's logging."""

from __future__ import annotations

import ipaddress
import socket
from typing import TYPE_CHECKING, Annotated
from urllib.parse import urlsplit

from pydantic import Field

from schemas.errors import ConfigError
from schemas.presets import PresetName
from schemas.skills import SKILLS, SkillName

if TYPE_CHECKING:
    from prefect.task_runners import TaskRunner

DEFAULT_SCHEDULE = "0 3 * * 1"
"""The factory deployment's rebuild schedule (cron: Mondays 03:00); ``deploy/prefect.yaml`` says the same."""
LOCAL_WORKERS = 2
DEFAULT_STORE = ".factory/store"
ALL_SKILLS: list[SkillName] = list(SKILLS)
"""The default of every ``skills`` parameter (never mutated)."""

Preset = Annotated[PresetName, Field(description="smoke, local, bench or paper")]
Store = Annotated[str, Field(description="object store URL: a path, file:///..., or s3://bucket/prefix")]
Cluster = Annotated[str | None, Field(description=(
    "tcp://HOST:PORT of a Dask scheduler: trajectory groups and rollout shards run on its workers (a remote "
    "cluster needs an s3:// store); default: a local pool of 2 processes"))]
Skills = Annotated[list[SkillName], Field(description="skills (default: all three)")]


def task_runner(cluster: str | None, store: str) -> TaskRunner:
    """Where a flow's mapped tasks run: the local process pool, or the Dask cluster at ``cluster``."""
    if cluster is None:
        from prefect.task_runners import ProcessPoolTaskRunner

        from flows.lifetime import die_with_parent

        return ProcessPoolTaskRunner(max_workers=LOCAL_WORKERS, initializer=die_with_parent)
    check_cluster(cluster, store)
    from prefect_dask import DaskTaskRunner

    return DaskTaskRunner(address=cluster)


def check_cluster(cluster: str, store: str) -> None:
    """Refuse an address that is not ``tcp://HOST:PORT``, and a local store with workers on another host (they
    would write artifacts into folders of their own machines)."""
    parts = urlsplit(cluster)
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme != "tcp" or not parts.hostname or port is None or parts.path not in ("", "/"):
        raise ConfigError(f"--cluster {cluster!r} is not a Dask scheduler address: give tcp://HOST:PORT, e.g. "
                          "tcp://10.0.0.5:8786")
    if not store.startswith("s3://") and not _is_loopback(parts.hostname):
        raise ConfigError(f"--cluster {cluster} runs tasks on other machines, which cannot see the local store "
                          f"{store}: give a shared store (--store s3://bucket/prefix)")


def _is_loopback(host: str) -> bool:
    try:
        return all(ipaddress.ip_address(info[4][0]).is_loopback for info in socket.getaddrinfo(host, None))
    except (socket.gaierror, ValueError):
        return False
