"""The card's "Load it" commands run on a release folder laid out as published (LeRobot, GR00T export, MCAP)."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from opt2vla.dataset.card import dataset_card
from opt2vla.dataset.gr00t_export import export_v21
from opt2vla.robot import g1_constants as g1
from schemas.dataset import FrameLayout
from tests.dataset.test_gr00t_export import MODALITY, REPO_ID, _datasets_cache, v30_root  # noqa: F401 (fixtures)
from tests.dataset.test_mcap_log import episode  # noqa: F401 (fixture)

EPISODES = [{"skill": "wipe", "band": "gentle", "box_mass_kg": None, "frames": 10, "target_force_n": 3.0,
             "measured_force_n": 3.1, "prompt": "Wipe the table with gentle pressure."}]
QUALITY = {"skills": {"wipe": {"episodes": 1, "attempts": 1, "yield": 1.0, "fall_rate": 0.0, "force_mae_n": 0.1,
                               "exhausted_slots": 0, "bands": {}}}}


def _card(episodes: list[dict]) -> str:
    return dataset_card("g1-test", REPO_ID, episodes, FrameLayout(g1.JOINT_NAMES, g1.ARM_JOINT_NAMES).features(),
                        {"digests": {}, "code_version": "0+test", "preset": "smoke", "seed": 0},
                        {"frames": 70, "max_state_abs_diff": 0.0, "max_video_mean_abs_diff": 0.0}, "licence", QUALITY)


def _load_section() -> str:
    card = _card(EPISODES)
    return card[card.index("## Load it"):card.index("## Provenance")]


@pytest.fixture
def release(v30_root: Path, episode, tmp_path: Path) -> Path:  # noqa: F811 (fixtures)
    """A release folder with the parts the card's commands read."""
    root = tmp_path / "release"
    shutil.copytree(v30_root, root / "lerobot")
    export_v21(v30_root, root / "gr00t", MODALITY, REPO_ID)
    (root / "mcap").mkdir()
    shutil.copyfile(episode[0], root / "mcap" / "episode_000000.mcap")
    return root


def test_load_section_names_lerobot_gr00t_and_foxglove() -> None:
    section = _load_section()
    for tool in ("**LeRobot**", "**GR00T**", "**Foxglove**"):
        assert tool in section
    assert "launch_finetune.py" in section and "--embodiment-tag NEW_EMBODIMENT" in section
    assert "meta/stats.json" in section and "chest_camera_optical" in section


def test_the_card_lists_the_prompts_its_episodes_hold() -> None:
    card = _card([*EPISODES, *EPISODES, {**EPISODES[0], "prompt": "Wipe the table with firm pressure."}])
    assert 'Prompts: "Wipe the table with firm pressure."; "Wipe the table with gentle pressure."' in card


def test_load_commands_work_on_the_release(release: Path) -> None:
    section = _load_section().replace("DIR", str(release))
    python_blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    bash_blocks = re.findall(r"```bash\n(.*?)```", section, re.S)
    exec(python_blocks[0], {})  # the LeRobot snippet  # noqa: S102

    gr00t, foxglove = bash_blocks
    for path in re.findall(rf"{re.escape(str(release))}/\S+", gr00t):  # every file GR00T is pointed at exists
        assert Path(path).exists(), path
    result = subprocess.run(["bash", "-c", foxglove.replace("python -c", f"{sys.executable} -c", 1)],
                            capture_output=True, text=True, check=True)
    assert "/camera/chest" in result.stdout and "'skill': 'box_pickup'" in result.stdout
