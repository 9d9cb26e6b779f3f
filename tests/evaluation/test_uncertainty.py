"""Intervals and paired tests: Wilson intervals with their known values, the exact McNemar test on discordant pairs,
pairing by (skill, prompt, scene), a planner's training seeds pooled into one row, and the committed v5 comparison
read back as the README states it."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

from opt2vla.evaluation.closed_loop_report import closed_loop_table, load_scores, markdown, tracking_table
from opt2vla.evaluation.uncertainty import ordering_tests, paired_test, wilson_interval
from tests.evaluation.test_closed_loop_report import _score

COMMITTED_V5 = Path(__file__).parents[2] / "results" / "vla" / "closed_loop_episodes.json"


def test_wilson_intervals_have_their_known_values() -> None:
    assert wilson_interval(75, 90) == pytest.approx((0.7431, 0.8963), abs=1e-4)
    low, high = wilson_interval(0, 10)
    assert low == 0.0 and high == pytest.approx(0.2775, abs=1e-4)  # no success is not a rate of exactly zero
    assert wilson_interval(10, 10)[1] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="at least one episode"):
        wilson_interval(0, 0)


def test_the_paired_test_counts_only_discordant_pairs() -> None:
    a = [True] * 60 + [True] * 8 + [False] * 6 + [False] * 16
    b = [True] * 60 + [False] * 8 + [True] * 6 + [False] * 16
    test = paired_test("C6", "C4", "token", a, b)
    assert (test.better_only, test.worse_only, test.episodes) == (8, 6, 90)
    assert test.p_value == pytest.approx(0.7905, abs=1e-4) and "not supported" in test.sentence()
    assert paired_test("x", "y", "z", [True] * 5, [True] * 5).p_value == 1.0  # all concordant: no evidence
    strong = paired_test("x", "y", "z", [True] * 14 + [False] * 2, [False] * 14 + [True] * 2)
    assert strong.p_value == pytest.approx(0.00418, abs=1e-5) and ": supported" in strong.sentence()
    assert "reversed" in paired_test("y", "x", "z", [False] * 14 + [True] * 2, [True] * 14 + [False] * 2).sentence()


def test_orderings_pair_the_same_scene_and_prompt_and_skip_missing_rows() -> None:
    win, lose = _score(True, True, True), _score(False, False, False)
    scores = {"C7": {"wipe": {"gentle": [lose], "firm": [win, win, lose], "strong": [win]}},
              "C6": {"wipe": {"gentle": [lose], "firm": [lose, win, lose], "strong": [lose]}},
              "C4": {"wipe": {"gentle": [lose], "firm": [win, win, win], "strong": [win]}}}
    tests = {(t.better, t.worse): t for t in ordering_tests(scores)}
    assert set(tests) == {("C7", "C6"), ("C6", "C4")}  # C8, C2 and C0 were not scored
    assert (tests["C7", "C6"].better_only, tests["C7", "C6"].worse_only) == (2, 0)
    assert (tests["C6", "C4"].better_only, tests["C6", "C4"].worse_only) == (0, 3)
    table = closed_loop_table(scores)
    assert table["C7"]["overall"]["joint_ci95"] == pytest.approx(list(wilson_interval(3, 5)))
    text = markdown(table, tracking_table(scores), ordering_tests(scores))
    assert "95 % CI (Wilson)" in text and "C6 > C4 (torque as a token" in text


def test_a_planners_seeds_pool_into_one_row_whose_rate_is_their_mean() -> None:
    win, lose = _score(True, True, True), _score(False, False, False)

    def prompts(episodes: list) -> dict:
        return {"wipe": {band: episodes for band in ("gentle", "firm", "strong")}}

    scores = {"C7": prompts([win, win, lose, lose]),  # seed 0: 50 %
              "C7@1": prompts([win, win, win, lose]),  # seed 1: 75 %
              "C7@2": prompts([win, lose, lose, lose]),  # seed 2: 25 %
              "C6": prompts([lose, lose, lose, lose]), "C0": prompts([lose, win, lose, lose])}
    table = closed_loop_table(scores)
    overall = table["C7"]["overall"]
    assert set(table) == {"C7", "C6", "C0"}
    assert overall["joint"] == pytest.approx(0.5) and overall["seeds"] == 3 and overall["episodes"] == 36
    assert overall["joint_by_seed"] == {"C7": 0.5, "C7@1": 0.75, "C7@2": 0.25}
    assert overall["joint_std"] == pytest.approx(0.2041, abs=1e-4)
    assert overall["joint_ci95"] == pytest.approx(list(wilson_interval(18, 36)))
    assert table["C6"]["overall"]["seeds"] == 1 and "joint_std" not in table["C6"]["overall"]
    tests = {(t.better, t.worse): t for t in ordering_tests(scores)}
    assert tests["C7", "C6"].episodes == 12  # against a one-seed row: the first seed's episodes
    assert (tests["C7", "C0"].better_only, tests["C7", "C0"].worse_only) == (3, 0)
    both = ordering_tests({**scores, "C6@1": scores["C6"], "C6@2": scores["C6"]})
    assert next(t for t in both if t.worse == "C6").episodes == 36  # two pooled rows: seed with seed
    assert "50.0 (3 seeds, ± 20.4)" in markdown(table, tracking_table(scores))


def test_the_preset_lists_each_planner_at_its_training_seeds() -> None:
    from schemas.presets import get_preset

    bench = get_preset("bench").vla
    assert bench.runs(["C0", "C7"]) == ["C0", "C7", "C7@1", "C7@2"]
    assert len(bench.runs()) == 9 + 2 * 3  # C0-C8, two more seeds of C4, C6 and C7
    variant, seeded = bench.run("C7@2")
    assert (variant, seeded.seed) == ("C7", 2) and bench.run("C7")[1] is bench
    assert bench.artifact_config("C7") == bench.model_copy(update={"seeds": {}}).artifact_config("C7")  # same digest
    assert seeded.artifact_config("C7") != bench.artifact_config("C7")
    with pytest.raises(ValueError, match="seeds"):
        type(bench)(seeds={"C9": 2})


def test_scores_round_trip_through_the_episodes_file(tmp_path) -> None:
    scores = {"C7": {"wipe": {"firm": [_score(True, True, True), _score(True, False, False, early=True)]}}}
    path = tmp_path / "closed_loop_episodes.json"
    path.write_text(json.dumps({row: {skill: {band: [dataclasses.asdict(s) | {"joint": s.joint} for s in b]
                                              for band, b in by_band.items()} for skill, by_band in by_skill.items()}
                                for row, by_skill in scores.items()}))
    assert load_scores([path]) == scores


def test_compare_reads_the_committed_v5_comparison_as_the_readme_quotes_it() -> None:
    done = subprocess.run([sys.executable, "-m", "cli", "eval", "compare", str(COMMITTED_V5), "--json"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["rows"]["C7"]["joint"] == pytest.approx(73 / 90)
    tests = {(t["better"], t["worse"]): t for t in result["orderings"]}
    assert tests["C7", "C6"]["p_value"] == pytest.approx(0.0042, abs=1e-4)
    assert (tests["C6", "C4"]["better_only"], tests["C6", "C4"]["worse_only"]) == (8, 6)
