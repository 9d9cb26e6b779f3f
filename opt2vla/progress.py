"""Progress of long work and the lines of finished steps, told to whoever listens.

The library reports (``Bar.advance``, ``step``) without knowing who shows it: the flows turn bars into Prefect
progress artifacts (the UI, ``flows/progress.py``), and the command line, when it runs a flow in its own process,
draws rich bars and prints the step lines on its console (``cli/progress.py``). With no listener a bar is a
counter and a step is a ``print`` (which a flow's ``log_prints`` sends to its run log).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sized
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TypeVar

T = TypeVar("T")


@dataclass(eq=False)  # hashed by identity: listeners key their displays on the bar
class Bar:
    """``done`` of ``total`` units of one piece of work; ``key`` names it (one bar per key and run)."""

    key: str
    description: str
    total: int
    done: int = 0

    def advance(self, n: int = 1) -> None:
        self.done = min(self.done + n, self.total)
        for listener in list(_LISTENERS):
            listener.update(self)


class Listener:
    """Shows bars and step lines; subclasses override what they show."""

    def update(self, bar: Bar) -> None:
        """``bar`` was created (``done == 0``) or advanced."""

    def step(self, line: str) -> None:
        """A finished step."""


_LISTENERS: list[Listener] = []


def register(listener: Listener) -> None:
    """``listener`` gets every bar and step reported in this process from now on."""
    if listener not in _LISTENERS:
        _LISTENERS.append(listener)


@contextmanager
def listening(listener: Listener) -> Iterator[Listener]:
    """``listener`` gets every bar and step reported in this process while the block runs (pool worker processes
    report nothing: the flows count their finished tasks)."""
    _LISTENERS.append(listener)
    try:
        yield listener
    finally:
        _LISTENERS.remove(listener)


def bar(key: str, description: str, total: int) -> Bar:
    """A new bar at 0 of ``total``, announced to the listeners (``key``: any name; the UI makes it an artifact key)."""
    new = Bar(key, description, total)
    for listener in list(_LISTENERS):
        listener.update(new)
    return new


def track(items: Iterable[T], description: str, total: int | None = None) -> Iterator[T]:
    """Yield ``items`` with a bar that ticks once per item (rich's ``track``, told to the listeners)."""
    if total is None and not isinstance(items, Sized):
        items = list(items)
    counter = bar(description, description, len(items) if total is None else total)
    for item in items:
        yield item
        counter.advance()


UNITS = {"_n": " N", "_s": " s", "_cm": " cm", "_mb": " MB", "_nm": " N m"}
PERCENT_WORDS = ("fraction", "rate", "agreement", "yield")


def summary_items(summary: dict) -> list[tuple[str, str]]:
    """An artifact's summary as (words, value) pairs: ``("max hand force error", "0.00100 N")``: keys without their
    unit suffix, the unit after the value, fractions as percent, floats to three significant digits."""
    items = []
    for key, value in summary.items():
        suffix = next((s for s in UNITS if key.endswith(s)), "")
        name, unit = key.removesuffix(suffix).replace("_", " "), UNITS.get(suffix, "")
        if isinstance(value, float) and any(word in key for word in PERCENT_WORDS) and 0 <= value <= 1:
            shown = f"{value:.0%}"
        elif isinstance(value, float):
            shown = f"{value:.0f}{unit}" if abs(value) >= 100 else f"{value:#.3g}{unit}"
        elif isinstance(value, dict):
            shown = f"({summary_text(value)})"
        elif isinstance(value, list | tuple):
            shown = " ".join(map(str, value))
        else:
            shown = f"{value}{unit}"
        items.append((name, shown))
    return items


def summary_text(summary: dict) -> str:
    """:func:`summary_items` on one line: ``max hand force error 0.00100 N, valid 32``."""
    return ", ".join(f"{name} {shown}" for name, shown in summary_items(summary))


def step(line: str) -> None:
    """One line for a finished step: printed (a flow's ``log_prints`` puts it in the run log, for the UI) and told to
    the listeners (the command line shows it on a console where Prefect's own log lines are off)."""
    print(line, flush=True)
    for listener in list(_LISTENERS):
        listener.step(line)
