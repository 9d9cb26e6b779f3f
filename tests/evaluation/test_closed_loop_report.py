"""The scene set follows the appendix (ten scenes, each appearance twice, the same scenes for the three prompts) and
the closed-loop tables aggregate scored episodes with early-terminated and windowless ones in the denominators."""

from __future__ import annotations

import copy
import json
import subprocess
import sys

import numpy as np
import pytest

from opt2vla.evaluation.closed_loop_report import (
    closed_loop_table,
    failure_breakdown,
    markdown,
    plot_failure_flow,
    plot_heatmaps,
    tracking_table,
)
from opt2vla.evaluation.protocol import EpisodeScore
from opt2vla.evaluation.scenes import scene_set
from schemas.dataset import band_of


def test_ten_scenes_per_prompt_each_appearance_twice(library) -> None:
    scenes = scene_set("box_pickup", library)
    assert list(scenes) == ["gentle", "firm", "strong"] and all(len(s) == 10 for s in scenes.values())
    for band, episodes in scenes.items():
        assert sorted(e.appearance for e in episodes) == sorted(list(range(5)) * 2)
        assert all(e.band == band and band_of(library.target_force_n[e.trajectory]) in ("firm", "strong")
                   for e in episodes)  # the fixture's library holds 8 and 14 N only: the nearest of them
        assert all(e.prompt.startswith("Pick up the box") for e in episodes)
    assert [e.appearance for e in scenes["gentle"]] == [e.appearance for e in scenes["strong"]]
    assert {e.trajectory for e in scenes["gentle"]} == {0} and {e.trajectory for e in scenes["strong"]} == {1}


def test_scenes_are_placements_with_a_reference_for_every_prompt(library) -> None:
    """A heavy box's placement whose lightest grip is firm is left out: its gentle episode could not pass."""
    both = copy.copy(library)
    light, heavy = ({**library.scenes[0], "box_mass_kg": mass} for mass in (1.0, 2.0))
    both.scenes = [light, light, light, heavy, heavy]
    both.target_force_n = np.array([3.0, 10.0, 17.0, 10.0, 17.0])
    both.stroke_angles_deg = np.zeros(5)
    scenes = scene_set("box_pickup", both)
    assert {band: {e.trajectory for e in episodes} for band, episodes in scenes.items()} == {
        "gentle": {0}, "firm": {1}, "strong": {2}}


def test_a_stroke_direction_makes_its_own_scene(library) -> None:
    """Two wipe plans at the same height but other stroke directions are two scenes, not one (ties no longer go to
    the first direction)."""
    both = copy.copy(library)
    both.scenes = [library.scenes[0]] * 6
    both.target_force_n = np.array([3.0, 10.0, 17.0] * 2)
    both.stroke_angles_deg = np.array([-20.0] * 3 + [20.0] * 3)
    scenes = scene_set("box_pickup", both)
    assert [e.trajectory for e in scenes["gentle"]] == [0, 3] * 5
    assert len({(e.trajectory, e.appearance) for e in scenes["gentle"]}) == 10  # ten distinct scenes


def _score(task: bool, band: bool, mean: bool, windows: int = 1, early: bool = False) -> EpisodeScore:
    first = None if task and band and mean else ("task" if not task else "band" if not band else "mean_force")
    return EpisodeScore(skill="wipe", prompt_band="firm", task=task, band=band, mean_force=mean, first_unmet=first,
                        windows=((0, 10),) if windows else (), window_samples=10 * windows, hands=(1,),
                        issued_mean_n=(10.0,) if windows else None, measured_mean_n=(12.0,) if windows else None,
                        pointwise_mae_n=(3.0,) if windows else None, terminated_early=early)


def test_tables_count_every_episode_and_table_iv_only_windows(tmp_path) -> None:
    episodes = [_score(True, True, True), _score(True, False, False), _score(False, False, False, windows=0),
                _score(False, False, False, early=True)]
    scores = {"C7": {"wipe": {"gentle": episodes[:2], "firm": episodes[2:], "strong": episodes[:1]}}}
    table = closed_loop_table(scores)
    assert table["C7"]["wipe"]["firm"] == {"task": 0.0, "band": 0.0, "joint": 0.0, "episodes": 2,
                                          "joint_ci95": [0.0, pytest.approx(0.6576, abs=1e-4)], "terminated_early": 1}
    assert table["C7"]["wipe"]["avg"]["joint"] == pytest.approx(2 / 5) and table["C7"]["overall"]["episodes"] == 5
    assert table["C7"]["wipe"]["avg"]["band"] == pytest.approx(2 / 5)  # cumulative: task and band
    tracking = tracking_table(scores)
    assert tracking["C7"]["wipe"] == {"mae_n": 3.0, "mean_force_error_n": 2.0, "episodes": 4}  # no-window excluded
    assert failure_breakdown(scores, "C7") == {"task": 2, "band": 1, "mean_force": 0, "joint": 2}
    text = markdown(table, tracking)
    assert "| C7 | 40.0 | 40.0 |" in text and "Table IV" in text
    assert plot_heatmaps(scores, tmp_path / "h.png").stat().st_size > 0
    assert plot_failure_flow(scores, tmp_path / "f.png").stat().st_size > 0
    json.dumps(table)


def test_eval_vla_without_trained_variants_is_one_line(tmp_path) -> None:
    done = subprocess.run([sys.executable, "-m", "cli", "eval", "vla", "--store", str(tmp_path / "s"),
                           "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "no release 'g1-force-local'" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out" / "closed_loop.json").exists()


@pytest.mark.parametrize(("extra", "message"), [
    ([], "no wipe FCT controller for preset 'local'"),  # no release asked for: the controllers are what is missing
    (["--variant", "C7"], "--oracles-only evaluates no planner: leave out --variant and --release")])
def test_eval_vla_oracles_only_needs_no_release(tmp_path, extra: list[str], message: str) -> None:
    done = subprocess.run([sys.executable, "-m", "cli", "eval", "vla", "--oracles-only", *extra, "--store",
                           str(tmp_path / "s"), "--out", str(tmp_path / "out")], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2 and message in done.stderr and len(done.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out" / "closed_loop.json").exists()


def test_a_scored_batch_is_kept_and_a_rerun_resumes_from_it(tmp_path) -> None:
    from tasks.vla_evaluation import _cached_batch

    scores = [_score(True, True, True), _score(False, False, False, windows=0, early=True)]
    key = {"row": "C7", "skill": "wipe", "band": "firm"}
    assert _cached_batch(tmp_path, key, lambda: scores) == scores

    def must_not_run() -> list:
        raise AssertionError("a cached batch ran again")

    assert _cached_batch(tmp_path, key, must_not_run) == scores  # same key: read back, equal field for field
    assert _cached_batch(tmp_path, key | {"band": "strong"}, lambda: scores[:1]) == scores[:1]
    assert len(list(tmp_path.glob("*.json"))) == 2


def test_a_planner_code_change_reruns_the_planner_rows_and_keeps_the_oracle_rows(tmp_path, monkeypatch) -> None:
    import tasks.vla_evaluation as evaluation

    scores = [_score(True, True, True)]
    oracle, planner = {"row": "oracle", "planner": None}, {"row": "C7", "planner": "digest-of-c7"}
    for key in (oracle, planner):
        evaluation._cached_batch(tmp_path, key, lambda: scores)
    from opt2vla import provenance

    monkeypatch.setitem(provenance.STAGE_VERSIONS, "vla_training", "vla_training-bumped")

    def must_not_run() -> list:
        raise AssertionError("an oracle batch ran again after a planner-only change")

    assert evaluation._cached_batch(tmp_path, oracle, must_not_run) == scores
    assert evaluation._cached_batch(tmp_path, planner, lambda: scores[:0]) == []  # recomputed under the new code


def test_the_tracking_plots_name_the_logs_a_copied_cache_came_without(tmp_path) -> None:
    from tasks.vla_evaluation import diagnosis_logs

    scores = {"C7": {"wipe": {"gentle": [], "firm": []}, "shelf_push": {"gentle": []}}}
    (tmp_path / "C7_wipe_gentle_00.mcap").write_bytes(b"")
    (tmp_path / "C7_shelf_push_gentle_00.mcap").write_bytes(b"")
    files, missing = diagnosis_logs(tmp_path, "C7", scores)
    assert files["wipe"]["firm"] == tmp_path / "C7_wipe_firm_00.mcap"
    assert missing == ["C7_wipe_firm_00.mcap"]
    (tmp_path / "C7_wipe_firm_00.mcap").write_bytes(b"")
    assert diagnosis_logs(tmp_path, "C7", scores)[1] == []
