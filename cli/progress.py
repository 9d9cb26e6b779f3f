"""The console of a flow run from the command line: rich bars for the work the factory reports
(``opt2vla.progress``) and one line per finished step; Prefect's own log lines stay in the run logs (the UI), unless
``--verbose``. Where the console is not a terminal (a log file, ``nohup``) rich draws no bars, so long work prints a
plain ``description: done/total`` line instead, at most every two minutes per bar (short work stays silent)."""

from __future__ import annotations

import time

from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskID, TextColumn, TimeElapsedColumn

from opt2vla import progress


class ConsoleProgress(progress.Listener):
    """One rich bar per reported bar (removed when it completes, its step line says the rest). ``show_steps=False``
    for work run outside a flow: there a step's own ``print`` reaches the console already (above the bars)."""

    def __init__(self, console: Console, show_steps: bool = True, plain_every_s: float = 120.0) -> None:
        self.show_steps = show_steps
        self.plain_every_s = plain_every_s
        self.bars = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                             TimeElapsedColumn(), console=console, transient=True)
        self._tasks: dict[progress.Bar, TaskID] = {}
        self._started: dict[progress.Bar, float] = {}
        self._last_plain: dict[progress.Bar, float | None] = {}

    def update(self, bar: progress.Bar) -> None:
        if bar not in self._tasks:
            self._tasks[bar] = self.bars.add_task(escape(bar.description), total=bar.total)
            self._started[bar] = time.monotonic()
            self._last_plain[bar] = None
        self.bars.update(self._tasks[bar], completed=bar.done)
        if not self.bars.console.is_terminal:
            self._print_plain(bar)
        if bar.done >= bar.total:
            self.bars.remove_task(self._tasks.pop(bar))
            del self._started[bar], self._last_plain[bar]

    def _print_plain(self, bar: progress.Bar) -> None:
        """A line once ``plain_every_s`` passed since the bar's start or its last line, and a last one at its end."""
        now, last = time.monotonic(), self._last_plain[bar]
        finished_after_a_line = bar.done >= bar.total and last is not None
        if now - (self._started[bar] if last is None else last) >= self.plain_every_s or finished_after_a_line:
            self._last_plain[bar] = now
            minutes = (now - self._started[bar]) / 60
            self.bars.console.print(f"{bar.description}: {bar.done}/{bar.total} ({minutes:.1f} min)",
                                    markup=False, highlight=False)

    def step(self, line: str) -> None:
        if self.show_steps:
            self.bars.console.print(line, markup=False, highlight=False)

    def __enter__(self) -> ConsoleProgress:
        self._listening = progress.listening(self)
        self._listening.__enter__()
        self.bars.start()
        return self

    def __exit__(self, *exc) -> None:
        self.bars.stop()
        self._listening.__exit__(*exc)
