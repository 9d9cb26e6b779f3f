"""The console of a flow run from the command line: rich bars for the work the factory reports
(``opt2vla.progress``) and one line per finished step; Prefect's own log lines stay in the run logs (the UI), unless
``--verbose``."""

from __future__ import annotations

from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskID, TextColumn, TimeElapsedColumn

from opt2vla import progress


class ConsoleProgress(progress.Listener):
    """One rich bar per reported bar (removed when it completes, its step line says the rest). ``show_steps=False``
    for work run outside a flow: there a step's own ``print`` reaches the console already (above the bars)."""

    def __init__(self, console: Console, show_steps: bool = True) -> None:
        self.show_steps = show_steps
        self.bars = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                             TimeElapsedColumn(), console=console, transient=True)
        self._tasks: dict[progress.Bar, TaskID] = {}

    def update(self, bar: progress.Bar) -> None:
        if bar not in self._tasks:
            self._tasks[bar] = self.bars.add_task(escape(bar.description), total=bar.total)
        self.bars.update(self._tasks[bar], completed=bar.done)
        if bar.done >= bar.total:
            self.bars.remove_task(self._tasks.pop(bar))

    def step(self, line: str) -> None:
        if self.show_steps:
            self.bars.console.print(escape(line), highlight=False)

    def __enter__(self) -> ConsoleProgress:
        self._listening = progress.listening(self)
        self._listening.__enter__()
        self.bars.start()
        return self

    def __exit__(self, *exc) -> None:
        self.bars.stop()
        self._listening.__exit__(*exc)
