"""The factory's progress in the Prefect UI: every bar the library reports (``opt2vla.progress``) inside a flow or
task run becomes a Prefect progress artifact, and ``wait_with_progress`` counts mapped tasks as they finish."""

from __future__ import annotations

import re

from prefect import get_run_logger
from prefect.artifacts import create_progress_artifact, update_progress_artifact
from prefect.context import get_run_context
from prefect.exceptions import MissingContextError
from prefect.futures import as_completed

from opt2vla import progress


class PrefectProgressArtifacts(progress.Listener):
    """A progress artifact per bar, created with the bar and updated at each whole percent it gains (a VLA's
    thousand steps are a hundred updates, not a thousand); only inside a run: outside one there is no run page to
    show it on."""

    def __init__(self) -> None:
        self._artifacts: dict[progress.Bar, tuple[object, int]] = {}

    def update(self, bar: progress.Bar) -> None:
        try:
            get_run_context()
        except MissingContextError:
            return
        percent = 100.0 * bar.done / bar.total if bar.total else 100.0
        if bar not in self._artifacts:
            artifact = create_progress_artifact(percent, key=artifact_key(bar.key), description=bar.description)
            self._artifacts[bar] = artifact, int(percent)
        elif int(percent) > self._artifacts[bar][1]:
            artifact = self._artifacts[bar][0]
            update_progress_artifact(artifact, percent)
            self._artifacts[bar] = artifact, int(percent)
        if bar.done == bar.total:
            self._artifacts.pop(bar)


def artifact_key(name: str) -> str:
    """A Prefect artifact key (lowercase letters, digits and dashes) for any name."""
    return re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")


progress.register(PrefectProgressArtifacts())


def wait_with_progress(futures: list, key: str, what: str) -> None:
    """Wait for mapped tasks, one bar tick (and one log line) per finished task."""
    if not futures:
        return
    counter = progress.bar(key, what, len(futures))
    logger = get_run_logger()
    for done, future in enumerate(as_completed(futures), start=1):
        future.wait()
        counter.advance()
        logger.info("%d/%d %s", done, len(futures), what)
