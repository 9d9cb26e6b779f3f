"""The progress reports reach the listeners of this process while they listen, and only then."""

from opt2vla import progress


class Recorder(progress.Listener):
    def __init__(self) -> None:
        self.seen: list[tuple] = []

    def update(self, bar: progress.Bar) -> None:
        self.seen.append((bar.key, bar.done, bar.total))

    def step(self, line: str) -> None:
        self.seen.append(("step", line))


def test_a_listener_sees_each_tick_and_step_while_it_listens(capsys):
    recorder = Recorder()
    with progress.listening(recorder):
        assert list(progress.track(iter("abc"), "letters")) == ["a", "b", "c"]
        progress.step("letters: done")
    progress.step("after")
    assert recorder.seen == [("letters", 0, 3), ("letters", 1, 3), ("letters", 2, 3), ("letters", 3, 3),
                             ("step", "letters: done")]
    assert capsys.readouterr().out == "letters: done\nafter\n"  # a step is printed for the run log either way


def test_a_bar_never_passes_its_total():
    bar = progress.bar("b", "b", 2)
    bar.advance(5)
    assert bar.done == 2


def test_the_console_of_work_outside_a_flow_shows_each_step_once(capsys):
    from io import StringIO

    from rich.console import Console

    from cli.progress import ConsoleProgress

    screen = StringIO()
    with ConsoleProgress(Console(file=screen, width=80), show_steps=False):
        progress.step("row: done")
    with ConsoleProgress(Console(file=screen, width=80)):  # in a flow, the print goes to the run log instead
        progress.step("flow step")
    printed = capsys.readouterr().out + screen.getvalue()
    assert printed.count("row: done") == 1 and printed.count("flow step") == 2


def test_a_console_that_is_not_a_terminal_prints_long_bars_as_plain_lines():
    from io import StringIO

    from rich.console import Console

    from cli.progress import ConsoleProgress

    log = StringIO()
    with ConsoleProgress(Console(file=log, width=80), plain_every_s=0.0):  # a log file: rich draws no bars there
        shards = progress.bar("shards", "rollout shards recorded", 3)
        for _ in range(3):
            shards.advance()
    assert [line.split(" (")[0] for line in log.getvalue().splitlines() if line.strip()] == [
        "rollout shards recorded: 0/3", "rollout shards recorded: 1/3", "rollout shards recorded: 2/3",
        "rollout shards recorded: 3/3"]

    quiet, terminal = StringIO(), StringIO()
    with ConsoleProgress(Console(file=quiet, width=80)):  # short work: no line before two minutes have passed
        progress.bar("quick", "quick work", 2).advance(2)
    with ConsoleProgress(Console(file=terminal, width=80, force_terminal=True), plain_every_s=0.0):
        progress.bar("drawn", "drawn work", 2).advance(2)
    assert quiet.getvalue().strip() == "" and "drawn work: " not in terminal.getvalue()


def test_a_summary_reads_as_words_with_units_and_short_numbers():
    from opt2vla.progress import summary_text

    text = summary_text({"valid_fraction": 0.9090909, "max_hand_force_error_n": 0.0011877879, "median_solve_s": 1.99263,
                         "p95_solve_s": 123.456, "skill": "wipe", "valid": 40, "episodes": [3, 7],
                         "offline": {"ee_error_cm": 1.7612}})
    assert text == ("valid fraction 91%, max hand force error 0.00119 N, median solve 1.99 s, p95 solve 123 s, "
                    "skill wipe, valid 40, episodes 3 7, offline (ee error 1.76 cm)")
    assert "{" not in text and "'" not in text
