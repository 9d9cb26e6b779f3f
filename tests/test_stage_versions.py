"""Each stage's behaviour probe against the behaviour recorded for its version (``tests/stage_behaviour.py``): a
change of what TO generation, controller training, recording, the release or the closed loop computes fails here
until the stage's version in ``opt2vla/provenance.py`` is bumped; a refactor that keeps them passes and retrains
nothing. The VLA stages' probes are in ``tests/vla/test_stage_versions.py``."""

from __future__ import annotations

import hashlib

import numpy as np
import pyarrow as pa
import torch

from opt2vla.control.observations import group_dims
from opt2vla.control.rollout import teacher_actor
from opt2vla.control.training import train_controller
from opt2vla.dataset.card import dataset_card
from opt2vla.dataset.lerobot_writer import G1_LAYOUT
from opt2vla.dataset.mcap_metadata import release_metadata
from opt2vla.dataset.quality import release_quality
from opt2vla.evaluation.closed_loop import ClosedLoopEpisode, run_closed_loop
from opt2vla.evaluation.protocol import score_episode
from opt2vla.rollouts.recorder import EpisodeSpec, record_batch
from schemas.control import Variant
from schemas.presets import PRESETS
from tests.stage_behaviour import Probe, check_behaviour, sums

WALL_CLOCK_COLUMNS = ("solve_s",)
"""Columns that time the run rather than describe its result."""


def _table_sums(name: str, table: pa.Table) -> Probe:
    probe: Probe = {f"{name}.rows": table.num_rows}
    for column in (c for c in table.column_names if c not in WALL_CLOCK_COLUMNS):
        values = table.column(column).to_pylist()
        try:
            array = np.asarray(values, dtype=float)
        except (TypeError, ValueError):
            probe[f"{name}.{column}.sha256"] = hashlib.sha256(repr(values).encode()).hexdigest()[:16]
            continue
        probe |= sums(f"{name}.{column}", np.nan_to_num(array, nan=0.0, posinf=0.0, neginf=0.0))
    return probe


def test_to_generation_behaves_as_recorded(library_tables) -> None:
    knots, stats = library_tables
    check_behaviour("to_generation", _table_sums("knots", knots) | _table_sums("stats", stats))


def test_fct_training_behaves_as_recorded(library, tmp_path) -> None:
    """The smoke preset's controller training (DAgger round, its selection, PPO iterations, the exports)."""
    result = train_controller("box_pickup", Variant.FCT, library, PRESETS["smoke"].fct_settings("box_pickup"),
                              tmp_path, seed=0)
    policy = torch.jit.load(str(result.policy_jit))
    observation = torch.linspace(-1.0, 1.0, group_dims(Variant.FCT)["policy"])[None]
    probe = sums("action", policy(observation).detach().numpy())
    for name, curve in sorted(result.curves.items()):
        probe |= sums(f"curve.{name}", np.nan_to_num(np.asarray(curve, dtype=float)))
    check_behaviour("fct_training", probe)


def test_rollouts_behave_as_recorded(library) -> None:
    """One recorded episode with the teacher: its frames, its 200 Hz log and its metadata row."""
    [episode] = record_batch("box_pickup", library, teacher_actor, [EpisodeSpec(index=0, trajectory=0, appearance=1)],
                             seed=3)
    probe: Probe = {key: value for key, value in episode.summary().items() if not isinstance(value, dict)}
    for key, frames in sorted(episode.frames.items()):
        probe |= sums(f"frame.{key}", frames / 255.0 if key == "image" else frames)
    for key in ("joint_pos", "joint_torque", "ee_pos", "force_ref", "palm_force", "body_pos"):
        probe |= sums(f"log.{key}", getattr(episode.control, key))
    camera = b"".join(f.format.encode() + f.data for f in episode.camera)  # the MCAP log's encoded camera
    probe["camera.sha256"] = hashlib.sha256(camera).hexdigest()[:16]
    check_behaviour("rollouts", probe)


def test_the_release_behaves_as_recorded() -> None:
    """What the release adds to its shards: per-episode MCAP labels, the yield and force statistics, the card."""
    attempts = [{"episode": 0, "attempt": 0, "band": "firm", "target_force_n": 10.0, "trajectory": 0,
                 "success": False, "fell": True, "force_mae_n": None},
                {"episode": 0, "attempt": 1, "band": "firm", "target_force_n": 10.0, "trajectory": 2,
                 "success": True, "fell": False, "force_mae_n": 0.4},
                {"episode": 1, "attempt": 0, "band": "gentle", "target_force_n": 3.0, "trajectory": 1,
                 "success": True, "fell": False, "force_mae_n": 0.2}]
    quality = release_quality({"box_pickup": attempts})
    episodes = [{"episode_index": k, "episode": a["episode"], "skill": "box_pickup", "band": a["band"],
                 "prompt": f"Pick up the box {'firmly' if a['band'] == 'firm' else 'gently'}.",
                 "target_force_n": a["target_force_n"], "box_mass_kg": 1.0, "frames": 100, "success": True,
                 "fell": False, "force_mae_n": a["force_mae_n"], "measured_force_n": a["target_force_n"]}
                for k, a in enumerate(a for a in attempts if a["success"])]
    card = dataset_card("g1-probe", "opt2vla/g1-probe", episodes, G1_LAYOUT.features(),
                        {"code_version": "probe", "preset": "smoke", "seed": 0, "digests": {}},
                        {"episodes": 2, "frames": 200}, "licence", quality)
    probe: Probe = {"card.sha256": hashlib.sha256(card.encode()).hexdigest()[:16],
                    "quality.sha256": hashlib.sha256(repr(quality).encode()).hexdigest()[:16],
                    "labels.sha256": hashlib.sha256(repr([release_metadata(e) for e in episodes]).encode()).hexdigest()[
                        :16]}
    check_behaviour("release", probe)


def test_the_closed_loop_behaves_as_recorded(library) -> None:
    """The oracle row of one scene: reference commands, the teacher as the controller, the paper's scoring."""
    episode = ClosedLoopEpisode(trajectory=1, appearance=1, prompt="Pick up the box firmly.", band="firm")
    [run] = run_closed_loop("box_pickup", library, teacher_actor, None, [episode], seed=123)
    score = score_episode(run.trace)
    probe: Probe = {"task": score.task, "band": score.band, "joint": score.joint,
                    "terminated_early": bool(run.trace.terminated_early), "windows": repr(score.windows)}
    for key, value in sorted(vars(run.trace).items()):
        if isinstance(value, np.ndarray) and value.dtype.kind in "fiub":
            probe |= sums(f"trace.{key}", value)
    check_behaviour("closed_loop", probe)
