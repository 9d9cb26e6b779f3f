"""The CLI as a user meets it: help everywhere, one clear line on bad input, PNGs and JSON out."""

import json
import subprocess
import sys

import pytest
from PIL import Image

CLI = [sys.executable, "-m", "opt2vla.cli"]


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=300)


HELP_COMMANDS = [[], ["scene"], ["scene", "render"], ["robot", "check"], ["bench", "sim"], ["bench", "render"],
                 ["factory"], ["stage", "to"], ["stage", "fct"], ["artifacts", "list"], ["serve"], ["replay"],
                 ["bench", "to"], ["bench", "factory"], ["bench", "ppo"]]


@pytest.mark.parametrize("command", HELP_COMMANDS)
def test_help_everywhere(command):
    done = run(*command, "--help")
    assert done.returncode == 0 and "Usage" in done.stdout


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["scene", "render", "sweep"], "unknown skill 'sweep'"),
        (["scene", "render", "wipe", "--appearance", "7"], "appearance = 7"),
        (["scene", "render", "box_pickup", "--box-mass-kg", "0"], "box_mass_kg = 0.0"),
        (["scene", "render", "shelf_push", "--box-mass-kg", "-2"], "box_mass_kg = -2.0"),
        (["scene", "render", "wipe", "--table-height-m", "1.5"], "table_height_m = 1.5"),
        (["scene", "render", "wipe", "--box-mass-kg", "1"], "has no parameter 'box_mass_kg'"),
    ],
)
def test_bad_input_gets_one_clear_line_and_no_traceback(tmp_path, args, expected):
    out = tmp_path / "scene.png"
    done = run(*args, "--out", str(out))
    assert done.returncode == 2
    assert expected in done.stderr and "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert not out.exists() and not list(tmp_path.iterdir())


@pytest.mark.parametrize(("view", "size"), [("chest", (320, 240)), ("overview", (640, 480))])
def test_scene_render_writes_a_png(tmp_path, view, size):
    out = tmp_path / "sub" / "pickup.png"
    done = run("scene", "render", "box_pickup", "--seed", "3", "--view", view, "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert Image.open(out).size == size


def test_robot_check_prints_json_last():
    done = run("robot", "check", "--json")
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["n_actuated"] == 29 and result["max_abs_ee_pos_err_m"] <= 1e-9


def test_unknown_variant_is_named_with_the_allowed_ones(tmp_path):
    done = run("stage", "fct", "--variant", "XYZ", "--store", str(tmp_path / "store"))
    assert done.returncode == 2 and "unknown variant 'XYZ' (allowed: MO, FC, FCT)" in done.stderr
