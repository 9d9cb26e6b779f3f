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
from rich.table import Table

from schemas.errors import ConfigError

app = typer.Typer(
    help="Opt2VLA: a force-aware humanoid data factory for the Unitree G1.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
scene_app = typer.Typer(help="Build and look at the skill scenes.", no_args_is_help=True)
robot_app = typer.Typer(help="The G1 model: MuJoCo and Pinocchio.", no_args_is_help=True)
bench_app = typer.Typer(help="Benchmarks; each prints one JSON object as its last line.", no_args_is_help=True)
app.add_typer(scene_app, name="scene")
app.add_typer(robot_app, name="robot")
app.add_typer(bench_app, name="bench")
console = Console(stderr=True, soft_wrap=True)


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


@app.command("factory")
def factory(
    out: Annotated[Path, typer.Option(help="factory folder")] = Path(".factory"),
) -> None:
    """Run the factory on the embedded defaults. For now: render every skill scene into OUT/scenes/."""
    from schemas.skills import SKILLS

    for skill in SKILLS:
        for view in View:
            path = render_scene(skill, out / "scenes" / f"{skill}_{view.value}.png", 0, None, view)
            console.print(f"wrote {path}")


def main() -> None:
    try:
        app()
    except (ConfigError, FileNotFoundError, PermissionError, IsADirectoryError) as exc:
        console.print(f"[bold red]error:[/] {exc}", highlight=False)
        sys.exit(2)


if __name__ == "__main__":
    main()
