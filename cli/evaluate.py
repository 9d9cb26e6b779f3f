"""`eval ...` and `score`: force tracking, the VLA pre-screen and closed loop, MCAP scoring."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from cli.common import (
    DEFAULT_STORE,
    RUNS,
    EndpointOption,
    PresetOption,
    SkillsOption,
    StoreOption,
    TrainedOnOption,
    VariantsOption,
    VlaVariantsOption,
    app,
    checked_stage_inputs,
    checked_variants,
    checked_vla_inputs,
    console,
    eval_app,
    print_error,
    run_flow,
)
from cli.progress import ConsoleProgress
from schemas.errors import ConfigError
from storage.paths import check_writable


@eval_app.command("forces")
def eval_forces(
    skill: SkillsOption = None,
    variant: VariantsOption = None,
    preset: PresetOption = "local",
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
    out: Annotated[Path | None, typer.Option(help=(
        "output folder; default .runs/eval-PRESET (ignored by git: name results/... to commit the table)"))] = None,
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

    variants = checked_variants(variant) if students else []
    out_dir = check_writable(out or RUNS / f"eval-{preset}", folder=True, what="the output folder")
    skills, url = checked_stage_inputs(skill, preset, store, s3_endpoint_url)
    command = "opt2vla " + " ".join(sys.argv[1:])
    with ConsoleProgress(console, show_steps=False):
        evaluate_preset(preset, url, skills, variants, out_dir, seed=seed, command=command,
                        training_randomization=training_randomization)
    print((out_dir / "force_tracking.md").read_text())
    console.print(f"written to {out_dir}/: force_tracking.json, force_tracking.md, figures, provenance.json")


@eval_app.command("vla-offline")
def eval_vla_offline(
    preset: PresetOption = "local",
    release: TrainedOnOption = None,
    variant: VlaVariantsOption = None,
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
    out: Annotated[Path | None, typer.Option(help=(
        "output folder; default .runs/vla-offline-PRESET (ignored by git: name results/... to commit)"))] = None,
) -> None:
    """The planner variants' offline pre-screen on their held-out episodes (end-effector target error, force
    reference MAE, prompt-band agreement of the first chunk step): writes vla_offline.json / .md / .png and
    vla_provenance.json. The variants must be trained (`opt2vla stage vla`)."""
    from tasks.vla import offline_results

    out_dir, url = checked_vla_inputs(variant, out or RUNS / f"vla-offline-{preset}", store, s3_endpoint_url)
    offline_results(preset, url, release, variant, out_dir, "opt2vla " + " ".join(sys.argv[1:]))
    print((out_dir / "vla_offline.md").read_text())
    console.print(f"written to {out_dir}/: vla_offline.json, vla_offline.md, vla_offline.png, vla_provenance.json")


@eval_app.command("compare")
def eval_compare(
    files: Annotated[list[Path], typer.Argument(help=(
        "closed_loop_episodes.json files of `eval vla` runs on one release (a row in two files: the first's)"),
        exists=True, dir_okay=False)],
    as_json: Annotated[bool, typer.Option("--json", help="print the rates and tests as JSON")] = False,
    out: Annotated[Path | None, typer.Option(help=(
        "also write closed_loop.json, closed_loop_orderings.json and closed_loop.md (Tables II-IV with the "
        "intervals and tests) into this folder"))] = None,
) -> None:
    """Joint success with its 95 % interval per row, and the exact McNemar test of each ordering the paper claims
    (C7 > C6, C6 > C4, C7 > C8, C4 > C2, C7 > C0), paired over the episodes both rows ran.

    Example: opt2vla eval compare results/vla/closed_loop_episodes.json"""
    from opt2vla.evaluation.closed_loop_report import closed_loop_table, load_scores, markdown, tracking_table
    from opt2vla.evaluation.uncertainty import as_json as tests_json
    from opt2vla.evaluation.uncertainty import ordering_tests

    out_dir = check_writable(out, folder=True, what="the output folder") if out is not None else None
    scores = load_scores(files)
    table, tests = closed_loop_table(scores), ordering_tests(scores)
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "closed_loop.json").write_text(json.dumps(table, indent=1))
        (out_dir / "closed_loop_orderings.json").write_text(json.dumps(tests_json(tests), indent=1))
        (out_dir / "closed_loop.md").write_text(markdown(table, tracking_table(scores), tests))
    rates = {row: {k: by_skill["overall"][k] for k in ("joint", "joint_ci95", "episodes")}
             for row, by_skill in table.items()}
    if as_json:
        print(json.dumps({"rows": rates, "orderings": tests_json(tests)}))
        return
    for row, r in rates.items():
        low, high = r["joint_ci95"]
        print(f"{row:<15} joint {100 * r['joint']:5.1f} %  [{100 * low:.1f}, {100 * high:.1f}]  n={r['episodes']}")
    for test in tests:
        print(test.sentence())
    if not tests:
        print("no ordering the paper claims has both of its rows in these files")


@eval_app.command("vla")
def eval_vla(
    preset: PresetOption = "local",
    release: TrainedOnOption = None,
    variant: VlaVariantsOption = None,
    scenes: Annotated[int, typer.Option(min=1, help="scenes per skill (the paper's 10)")] = 10,
    mcap: Annotated[bool, typer.Option(help="keep every episode's 200 Hz log as OUT/mcap/*.mcap (Foxglove)")] = True,
    oracles_only: Annotated[bool, typer.Option(help=(
        "only the rows without a planner (`oracle`, `oracle_teacher`): the hierarchy's upper bound, measured "
        "before a release or a VLA exists"))] = False,
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
    out: Annotated[Path | None, typer.Option(help=(
        "output folder; default .runs/vla-PRESET (ignored by git: name results/... to commit)"))] = None,
) -> None:
    """Closed-loop evaluation with the paper's protocol: each variant plans at 5 Hz from the chest camera, the
    prompt and the state/torque history, the skill's FCT controller executes at 200 Hz; scenes x three prompts per
    skill (simulator seed 123, inference seed 0), scored by command windows, prompt band and mean force. Rows:
    `oracle` (the FCT controller on the reference commands), `oracle_teacher` (the privileged teacher on them), the
    variants and, with C7, `C7_teacher` (C7's commands executed by the teacher: the planner's failures apart from the
    controller's). Writes Tables II-IV (JSON, Markdown), per-episode scores, failure breakdown, heatmaps."""
    from tasks.vla_evaluation import evaluate_vla

    if oracles_only and (variant or release):
        raise ConfigError("--oracles-only evaluates no planner: leave out --variant and --release")
    out_dir, url = checked_vla_inputs(variant, out or RUNS / f"vla-{preset}", store, s3_endpoint_url)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    with ConsoleProgress(console, show_steps=False):
        evaluate_vla(preset, url, release, variant, out_dir, "opt2vla " + " ".join(sys.argv[1:]), scenes=scenes,
                     mcap=mcap, oracles_only=oracles_only)
    print((out_dir / "closed_loop.md").read_text())
    console.print(f"written to {out_dir}/: closed_loop.json, closed_loop_tracking.json, closed_loop.md, "
                  "closed_loop_episodes.json, closed_loop_failures.json/.png, closed_loop_heatmaps.png, "
                  "provenance.json, mcap/")


@eval_app.command("paper")
def eval_paper(
    preset: PresetOption = "bench",
    release: TrainedOnOption = None,
    scenes: Annotated[int, typer.Option(min=1, help="scenes per skill (the paper's 10)")] = 10,
    store: StoreOption = DEFAULT_STORE,
    s3_endpoint_url: EndpointOption = None,
    out: Annotated[Path | None, typer.Option(help=(
        "output folder; default .runs/paper-PRESET (ignored by git: name results/paper to commit)"))] = None,
) -> None:
    """The paper's comparison in one folder: every planner the preset lists (bench: C0-C8, C4 / C6 / C7 at three
    training seeds) trained where missing (cached; 12-18 min each on 2 cores), then every row scored in closed loop
    on the same release with the same students (`oracle`, `oracle_teacher`, C0-C8 with their seeds pooled,
    `C7_teacher`): Tables II-IV with Wilson intervals, the mean and spread over seeds, and the paper's orderings
    paired over the same episodes. A rerun resumes from what is trained and scored.

    Example: opt2vla eval paper --preset bench --out results/paper"""
    out_dir, url = checked_vla_inputs(None, out or RUNS / f"paper-{preset}", store, s3_endpoint_url)
    os.environ.setdefault("OMP_NUM_THREADS", "1")

    def call():
        from flows.vla_evaluation import paper_comparison

        return paper_comparison(preset=preset, store=url, release=release, scenes=scenes, out=str(out_dir))

    run_flow(call)
    print((out_dir / "closed_loop.md").read_text())
    console.print(f"written to {out_dir}/: closed_loop.json (seeds pooled), closed_loop_orderings.json, "
                  "closed_loop.md, closed_loop_episodes.json (per seed), figures, provenance.json, mcap/")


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
        print_error(str(exc))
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
