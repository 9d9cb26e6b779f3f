"""The CLI as a user meets it: help everywhere, one clear line on bad input, PNGs and JSON out."""

import json
import os
import re
import subprocess
import sys

import pytest
from PIL import Image

CLI = [sys.executable, "-m", "cli"]


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=300)


HELP_COMMANDS = [[], ["scene"], ["scene", "render"], ["robot", "check"], ["bench", "sim"], ["bench", "render"],
                 ["factory"], ["stage", "to"], ["stage", "fct"], ["artifacts", "list"], ["serve"], ["replay"],
                 ["bench", "to"], ["bench", "factory"], ["bench", "ppo"], ["bench", "write"], ["bench", "shards"],
                 ["stage", "rollouts"], ["stage", "release"], ["eval", "forces"], ["dataset", "list"],
                 ["dataset", "info"], ["dataset", "pull"], ["dataset", "verify"], ["dataset", "diff"],
                 ["artifacts", "fetch"], ["stage", "vla"], ["score"], ["bench", "vla"], ["eval", "vla-offline"],
                 ["eval", "vla"], ["artifacts", "put"], ["eval", "paper"], ["eval", "compare"]]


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


def _publish(store, version: str, episodes: list[dict], state_dim: int, failed_attempts: int = 0) -> None:
    from opt2vla.dataset.quality import release_quality
    from storage import write_artifact
    from storage.releases import RELEASE_STAGE, publish_release

    attempts = [{"episode": i, "band": e["band"], "success": True, "fell": False, "force_mae_n": 1.0}
                for i, e in enumerate(episodes)]
    attempts += [{"episode": len(episodes), "band": "firm", "success": False, "fell": True, "force_mae_n": None}
                 ] * failed_attempts

    info = {"features": {"observation.state": {"dtype": "float32", "shape": [state_dim]}}}
    with write_artifact(store, stage=RELEASE_STAGE, code_version="test", config={"name": "g1-x", "v": version},
                        seed=0, upstream={"rollouts/wipe/0": version * 32}) as writer:
        writer.add_bytes("lerobot/meta/info.json", json.dumps(info).encode())
        writer.add_bytes("meta/episodes.jsonl", "".join(json.dumps(e) + "\n" for e in episodes).encode())
        writer.add_bytes("meta/quality.json", json.dumps(release_quality({"wipe": attempts})).encode())
    publish_release(store, "g1-x", version, writer.digest, {"episodes": len(episodes)})


def test_dataset_info_and_diff_report_counts_config_and_schema(tmp_path):
    from storage import open_store

    store = open_store(str(tmp_path / "store"))
    wipe = {"skill": "wipe", "band": "firm"}
    _publish(store, "v1", [wipe, wipe], 78)
    _publish(store, "v2", [wipe, {"skill": "wipe", "band": "strong"}], 80, failed_attempts=2)
    info = json.loads(run("dataset", "info", "g1-x", "--json", "--store", str(tmp_path / "store")).stdout)
    assert info["release"] == "g1-x@v2" and info["counts"] == {"wipe": {"firm": 1, "strong": 1}}
    wipe_quality = info["skills"]["wipe"]
    assert info["episodes"] == 2 and wipe_quality["yield"] == 0.5 and wipe_quality["attempts"] == 4
    assert wipe_quality["exhausted_slots"] == 1 and wipe_quality["bands"]["firm"]["yield"] == pytest.approx(1 / 3)
    assert wipe_quality["fall_rate"] == 0.5 and wipe_quality["bands"]["strong"]["force_mae_n"] == 1.0
    diff = json.loads(run("dataset", "diff", "g1-x@v1", "g1-x@v2", "--json", "--store",
                          str(tmp_path / "store")).stdout.strip().splitlines()[-1])
    assert diff["counts"] == {"wipe/firm": [2, 1], "wipe/strong": [None, 1]}
    assert diff["config"] == {"v": ["v1", "v2"]} and list(diff["upstream"]) == ["rollouts/wipe/0"]
    assert diff["features"]["observation.state"] == [{"dtype": "float32", "shape": [78]},
                                                     {"dtype": "float32", "shape": [80]}]
    missing = run("dataset", "info", "g1-x@v9", "--store", str(tmp_path / "store"))
    assert missing.returncode == 2 and "versions: v1, v2" in missing.stderr


@pytest.mark.parametrize(("command", "folder"), [(["eval", "forces", "--no-students"], ".runs/eval-smoke"),
                                                 (["eval", "vla-offline"], ".runs/vla-offline-smoke"),
                                                 (["eval", "vla"], ".runs/vla-smoke"),
                                                 (["eval", "paper"], ".runs/paper-smoke")])
def test_evaluations_write_into_the_ignored_run_folder_unless_out_is_given(tmp_path, command, folder):
    (tmp_path / ".runs").write_text("a file where the run folder would be: the default is refused, naming it")
    done = subprocess.run([*CLI, *command, "--preset", "smoke", "--store", str(tmp_path / "s")], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and folder in done.stderr, done.stderr
    assert not (tmp_path / "results").exists()


def test_the_controllers_stage_trains_only_fct_unless_asked():
    import inspect

    from cli.common import checked_variants
    from flows.fct_training import fct_training
    from schemas.control import Variant

    assert inspect.signature(fct_training.fn).parameters["variants"].default == [Variant.FCT]  # as the UI form shows
    assert checked_variants(None, default=("FCT",)) == [Variant.FCT]
    assert checked_variants(["MO", "FC"], default=("FCT",)) == [Variant.MO, Variant.FC]
    assert "default: FCT" in " ".join(run("stage", "fct", "--help").stdout.split())


def test_help_shows_placeholders_not_python_types():
    text = run("eval", "vla", "--help").stdout
    assert "PATH" in text and "TEXT..." in text
    for args in (("eval", "vla"), ("stage", "to"), ("dataset",), (), ("artifacts", "fetch"), ("dataset", "pull")):
        shown = run(*args, "--help").stdout
        assert "--help" in shown and re.search(r"<\w[^>]*>", shown) is None, args  # no <bool>, <str>, <list[str]>


def test_flow_parameters_refuse_an_unknown_preset_or_skill_before_a_run():
    """What Prefect checks before a run starts (a deployment's run from the UI or the API is validated the same way),
    and the flat form fields it shows."""
    from prefect.exceptions import ParameterTypeError
    from prefect.utilities.callables import parameter_schema

    from flows.release import release
    from flows.to_generation import to_generation

    with pytest.raises(ParameterTypeError, match="'smoke', 'local', 'bench' or 'paper'"):
        to_generation.validate_parameters({"preset": "locl"})
    with pytest.raises(ParameterTypeError, match="'wipe', 'shelf_push' or 'box_pickup'"):
        to_generation.validate_parameters({"skills": ["wipe", "sweep"]})
    with pytest.raises(ParameterTypeError, match="cannot be published"):
        release.validate_parameters({"version": "latest"})
    assert release.validate_parameters({"preset": "smoke", "version": "v3"})["version"] == "v3"
    schema = parameter_schema(release).model_dump()["properties"]
    assert list(schema) == ["preset", "store", "cluster", "skills", "version"]  # one form field per parameter
    assert schema["preset"]["enum"] == ["smoke", "local", "bench", "paper"]  # a dropdown in the UI's form
    assert all(field.get("description") for field in schema.values())


def test_the_consoles_prefect_logging_config_loads_and_quiets_the_exit_drain(tmp_path):
    """The logging config the CLI writes for Prefect: valid, its console at warnings, the queue workers' "Still
    processing items" drain notice at errors only."""
    import yaml

    script = ("import os; os.environ.pop('PREFECT_LOGGING_SETTINGS_PATH', None); "
              "from cli.common import _quiet_prefect_console; _quiet_prefect_console(); "
              "print(os.environ['PREFECT_LOGGING_SETTINGS_PATH'])")
    env = {k: v for k, v in os.environ.items() if k not in ("OPT2VLA_DEBUG", "OPT2VLA_VERBOSE")}
    done = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, env=env,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    config = yaml.safe_load(open(done.stdout.strip()))
    assert config["handlers"]["console"]["level"] == "WARNING"
    assert config["loggers"]["EventsWorker"] == {"level": "ERROR"} == config["loggers"]["APILogWorker"]
    assert "prefect" in config["loggers"]  # Prefect's own loggers are kept
