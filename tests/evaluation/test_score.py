"""`opt2vla score` on MCAP logs written by our own writer, with known MAE, R² and calibration slope."""

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from cli import app
from opt2vla.control.rollout import teacher_actor
from opt2vla.dataset.camera_frame import CameraMount
from opt2vla.dataset.mcap_log import ControlLog, relabel_episode_mcap, write_episode_mcap
from opt2vla.dataset.mcap_metadata import release_metadata
from opt2vla.evaluation.score import PALM_FORCE_TOPIC, ScoreInputError, read_palm_force, score_files, sustained_mask
from opt2vla.rollouts.recorder import EpisodeSpec, record_batch

DT = 0.005
MOUNT = CameraMount(frame_id="chest_optical", parent_frame_id="pelvis", translation=np.zeros(3),
                    rotation=np.array([1.0, 0.0, 0.0, 0.0]))
WIPE_TARGETS_N = (5.0, 10.0, 15.0, 20.0)
WIPE_OFFSETS_N = (0.3, -0.3, -0.3, 0.3)
"""Per-episode offsets orthogonal to the centred targets: the fit keeps slope 0.8 and intercept 1 N exactly."""


def write_log(path: Path, skill: str, target_n: float, reference_n: np.ndarray, measured_n: np.ndarray) -> Path:
    """A minimal episode (one joint, one body, no camera frames) with the given (T, 2) palm forces."""
    n = len(reference_n)
    zeros = np.zeros((n, 1))
    log = ControlLog(t_s=np.arange(n) * DT, joint_names=("joint",), joint_pos=zeros, joint_vel=zeros,
                     joint_torque=zeros, ee_target=np.zeros((n, 4, 3)), ee_pos=np.zeros((n, 4, 3)),
                     force_ref=reference_n, palm_force=measured_n, palm_force_vec=np.zeros((n, 2, 3)),
                     wrist_wrench=np.zeros((n, 2, 6)), body_names=("pelvis",),
                     body_pos=np.zeros((n, 1, 3)), body_quat=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1, 1)), camera=MOUNT)
    return write_episode_mcap(path, log, [], {"skill": skill, "target_force_n": target_n})


def wipe_episode(path: Path, target_n: float, offset_n: float) -> Path:
    """Right palm: a 0.5 s ramp (never at the target), 1.5 s at the target, a 0.25 s release. Measured during the
    hold: 0.8 x target + 1 N + offset +- 0.5 N (alternating); the unevaluated left palm is far off throughout."""
    ramp = np.linspace(0.0, target_n, 100, endpoint=False)
    right_ref = np.concatenate([ramp, np.full(300, target_n), ramp[::-1][:50]])
    hold = 0.8 * target_n + 1.0 + offset_n + 0.5 * np.tile([1.0, -1.0], 150)
    right = np.concatenate([np.zeros(100), hold, np.zeros(50)])
    return write_log(path, "wipe", target_n, np.stack([np.full(450, target_n), right_ref], 1),
                     np.stack([np.zeros(450), right], 1))


def pickup_episode(path: Path, target_n: float) -> Path:
    """Both palms: a 0.5 s ramp, 3 s at the target; measured exact for the first second of the hold, then 1 N off
    (left above, right below) for the final 2 s, which alone are scored."""
    ramp = np.linspace(0.0, target_n, 100, endpoint=False)
    reference = np.concatenate([ramp, np.full(601, target_n)])
    off = np.arange(len(reference)) >= len(reference) - 401  # t >= t_end - 2 s
    measured = np.stack([reference + off, reference - off], 1)
    return write_log(path, "box_pickup", target_n, np.stack([reference, reference], 1), measured)


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[Path]]:
    folder = tmp_path_factory.mktemp("score")
    wipe = [wipe_episode(folder / f"wipe_{i}.mcap", t, d)
            for i, (t, d) in enumerate(zip(WIPE_TARGETS_N, WIPE_OFFSETS_N, strict=True))]
    pickup = [pickup_episode(folder / f"pickup_{i}.mcap", t) for i, t in enumerate((8.0, 14.0))]
    return {"wipe": wipe, "box_pickup": pickup}


def test_the_log_reads_back_with_its_skill_target_and_times(logs):
    log = read_palm_force(logs["wipe"][1])
    assert (log.skill, log.target_force_n) == ("wipe", 10.0)
    np.testing.assert_allclose(log.t_s, np.arange(450) * DT, atol=1e-9)
    assert log.measured_n.shape == log.reference_n.shape == (450, 2)
    assert np.flatnonzero(sustained_mask(log)).tolist() == list(range(100, 400))


def test_wipe_mae_r2_and_slope_are_the_constructed_ones(logs):
    """Per-sample errors |-0.2 t + 1 + d +- 0.5|: 0.5, 1.3, 2.3 and 2.7 N per episode, MAE 1.7 N. The episode means
    0.8 t + 1 + d: slope 0.8, intercept 1 N, R² = 80 / (80 + 0.36) (0.64 x 125 explained, 4 x 0.09 residual)."""
    m = score_files(logs["wipe"])["skills"]["wipe"]
    assert (m["episodes"], m["scored_episodes"], m["samples"]) == (4, 4, 1200)
    assert m["mae_n"] == pytest.approx(1.7)
    assert m["calibration_slope"] == pytest.approx(0.8)
    assert m["calibration_intercept_n"] == pytest.approx(1.0)
    assert m["r2"] == pytest.approx(80.0 / 80.36)
    low, high = m["mae_ci95_n"]
    assert 0.5 <= low < 1.7 < high <= 2.7


def test_the_bootstrap_is_seeded(logs):
    """Few resamples, so that another seed visibly moves the percentiles of four episodes."""
    first = score_files(logs["wipe"], seed=3, resamples=100)
    assert first == score_files(logs["wipe"], seed=3, resamples=100)
    other = score_files(logs["wipe"], seed=4, resamples=100)
    assert other["skills"]["wipe"]["mae_ci95_n"] != first["skills"]["wipe"]["mae_ci95_n"]


def test_pickup_scores_both_hands_over_the_final_2_s_only(logs):
    m = score_files(logs["box_pickup"])["skills"]["box_pickup"]
    assert m["mae_n"] == pytest.approx(1.0)
    assert m["samples"] in (2 * 2 * 400, 2 * 2 * 401)  # the sample at exactly t_end - 2 s may round either way
    assert m["calibration_slope"] == pytest.approx(1.0) and m["r2"] == pytest.approx(1.0)


def test_one_episode_has_no_ci_or_fit(logs):
    m = score_files(logs["wipe"][:1])["skills"]["wipe"]
    assert m["mae_n"] == pytest.approx(0.5)
    assert m["mae_ci95_n"] is None and m["calibration_slope"] is None and m["r2"] is None


def test_the_cli_prints_json_per_skill(logs):
    runner = CliRunner()
    files = [str(p) for p in logs["wipe"] + logs["box_pickup"]]
    done = runner.invoke(app, ["score", *files, "--json", "--seed", "3"])
    assert done.exit_code == 0, done.output
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result == json.loads(json.dumps(score_files([Path(f) for f in files], seed=3)))
    assert set(result["skills"]) == {"wipe", "box_pickup"}
    table = runner.invoke(app, ["score", *files])
    assert table.exit_code == 0 and "box_pickup" in table.stderr and json.loads(table.stdout.splitlines()[-1])
    assert "sustained-contact" in runner.invoke(app, ["score", "--help"]).stdout


def test_a_file_without_the_palm_force_topic_is_one_line_naming_file_and_topic(tmp_path, logs):
    """A valid MCAP without that topic (here: without any channel) stops the whole run with one line."""
    from mcap.writer import Writer

    bare = tmp_path / "bare.mcap"
    with open(bare, "wb") as stream:
        writer = Writer(stream)
        writer.start()
        writer.finish()
    with pytest.raises(ScoreInputError, match=f"no {PALM_FORCE_TOPIC} topic"):
        read_palm_force(bare)
    done = CliRunner().invoke(app, ["score", str(logs["wipe"][0]), str(bare)])
    assert done.exit_code == 2 and done.stdout == ""
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and str(bare) in lines[0] and PALM_FORCE_TOPIC in lines[0]
    assert "Traceback" not in done.output


def test_a_file_that_is_not_an_mcap_is_refused(tmp_path):
    junk = tmp_path / "junk.mcap"
    junk.write_text("not an mcap")
    with pytest.raises(ScoreInputError, match="not a readable MCAP file"):
        read_palm_force(junk)


def test_a_released_teacher_episode_scores_as_its_rollout_did(library, tmp_path):
    """A real pickup episode (the privileged teacher on the fixture library), written as a shard writes it and
    relabelled as a release does: the MCAP's sustained phase gives the rollout's in-simulation MAE (up to the one
    boundary sample that the log's end time can shift)."""
    [episode] = record_batch("box_pickup", library, teacher_actor, [EpisodeSpec(index=0, trajectory=0, appearance=1)],
                             seed=0)
    shard = write_episode_mcap(tmp_path / "shard.mcap", episode.control, episode.camera, episode.summary())
    released = relabel_episode_mcap(shard, tmp_path / "episode_000000.mcap",
                                    release_metadata({**episode.summary(), "episode_index": 0}))
    done = CliRunner().invoke(app, ["score", str(released), "--json"])
    assert done.exit_code == 0, done.output
    m = json.loads(done.stdout.splitlines()[-1])["skills"]["box_pickup"]
    assert m["mae_n"] == pytest.approx(episode.force_mae_n, rel=2e-2)
    assert abs(m["samples"] - 2 * 400) <= 2 * 2  # two hands, 2 s at 200 Hz
