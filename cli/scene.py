"""Scene rendering, the robot check and the TO replay."""

from __future__ import annotations

import os
import tempfile
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from cli.common import app, console, print_result, robot_app, scene_app
from schemas.errors import ConfigError
from storage.paths import check_writable


class View(StrEnum):
    chest = "chest"
    overview = "overview"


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

    print_result(compare(n_configurations, seed), as_json, "MuJoCo vs Pinocchio")


@app.command("replay")
def replay_command(
    skill: Annotated[str, typer.Argument(help="wipe, shelf_push or box_pickup")],
    force_n: Annotated[float, typer.Option("--force-n", min=0.0, max=20.0, help="prescribed contact force (N)")] = 10.0,
    as_json: Annotated[bool, typer.Option("--json", help="print only the JSON result")] = False,
) -> None:
    """Solve the nominal scene's TO at FORCE_N and replay it open loop in MuJoCo (PD on the TO joints plus torque
    feedforward, no force feedback): measured vs prescribed palm force over the last 2 s, and the skill's success."""
    from opt2vla.trajopt.consistency import replay_summary

    print_result(replay_summary(skill, force_n), as_json, f"TO replayed in MuJoCo: {skill} at {force_n} N")
