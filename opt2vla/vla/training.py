"""Fine-tune one planner variant on a release's cached features, with validation curves and offline metrics.

Offline metrics (a cheap pre-screen before the closed loop), on the held-out episodes, from the first step of each
predicted chunk: the end-effector target error (cm, mean over the four targets), the force-reference MAE (N, over
the skill's evaluated hands), and the share of episodes whose mean predicted force over the command-active frames
(reference above 0.5 N) lies in the prompt's scoring band for every evaluated hand.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from opt2vla import progress  # noqa: E402
from opt2vla.skills.success import CONTACT_THRESHOLD_N, evaluated_hands  # noqa: E402
from opt2vla.vla.configuration_opt2vla import Opt2VlaConfig  # noqa: E402
from opt2vla.vla.features import ReleaseFeatures  # noqa: E402
from opt2vla.vla.modeling_opt2vla import Opt2VlaPolicy  # noqa: E402
from opt2vla.vla.samples import ReleaseTable, make_batch, split_episodes  # noqa: E402
from schemas.dataset import in_prompt_band  # noqa: E402
from schemas.vla import VlaTrainingConfig, variant_spec  # noqa: E402

EE_DIMS = slice(0, 12)
FORCE_DIMS = slice(12, 14)
OFFLINE_STRIDE = 5
"""Validation frames scored per episode: every 5th (10 Hz), enough for episode means at a fifth of the cost."""
GRAD_CLIP_NORM = 10.0
VALIDATION_BATCH = 64


@dataclass(frozen=True)
class TrainedVariant:
    policy: Opt2VlaPolicy
    curves: dict[str, list[float]]
    offline: dict[str, float]
    validation_episodes: list[int]


def policy_config(variant: str, table: ReleaseTable, config: VlaTrainingConfig) -> Opt2VlaConfig:
    m = config.model
    return Opt2VlaConfig(variant=variant, device="cpu", torque_columns=table.torque_columns.tolist(), width=m.width,
                         heads=m.heads, dit_layers=m.dit_layers, backbone_attention_layers=m.backbone_attention_layers,
                         inference_steps=m.inference_steps, image_size=list(m.image_size),
                         vision_grid=list(m.vision_tokens), text_tokens=m.text_tokens,
                         learning_rate=config.learning_rate, weight_decay=config.weight_decay)


def _rows_of(table: ReleaseTable, episodes: np.ndarray) -> np.ndarray:
    return np.flatnonzero(np.isin(table.episode, episodes))


Batches = Callable[[np.ndarray], dict]
"""The policy's inputs for some table rows (cached features, or decoded frames for full fine-tuning)."""


@contextmanager
def _validating(policy: Opt2VlaPolicy, seed: int) -> Iterator[None]:
    """Evaluation mode, no gradients and fixed noise for a validation pass; training mode and the training RNG
    state afterwards, so validating does not change the training run."""
    state = torch.random.get_rng_state()
    torch.manual_seed(seed)
    policy.eval()
    try:
        with torch.no_grad():
            yield
    finally:
        policy.train()
        torch.random.set_rng_state(state)


def _validation_loss(policy: Opt2VlaPolicy, batch_of: Batches, rows: np.ndarray, seed: int) -> float:
    """The flow loss on fixed validation rows."""
    with _validating(policy, seed):
        losses = [policy(batch_of(rows[i:i + VALIDATION_BATCH]))[0].item()
                  for i in range(0, len(rows), VALIDATION_BATCH)]
    return float(np.mean(losses))


def _first_step_errors(predicted: np.ndarray, true: np.ndarray, hands: list[int]) -> tuple[float, float]:
    """(mean end-effector target error in cm, force-reference MAE in N over ``hands``) of first chunk steps."""
    ee = np.linalg.norm((predicted[:, EE_DIMS] - true[:, EE_DIMS]).reshape(len(true), 4, 3), axis=-1)
    forces = np.abs(predicted[:, FORCE_DIMS][:, hands] - true[:, FORCE_DIMS][:, hands])
    return 100.0 * float(ee.mean()), float(forces.mean())


def _validation_errors(policy: Opt2VlaPolicy, table: ReleaseTable, batch_of: Batches, rows: np.ndarray,
                       seed: int) -> tuple[float, float]:
    """First-step errors on fixed validation rows (both hands' forces), for the curves."""
    with _validating(policy, seed):
        predicted = np.concatenate([policy.predict_action_chunk(batch_of(rows[i:i + VALIDATION_BATCH]))[:, 0]
                                    .numpy() for i in range(0, len(rows), VALIDATION_BATCH)])
    return _first_step_errors(predicted, table.action[rows], [0, 1])


@torch.no_grad()
def offline_metrics(policy: Opt2VlaPolicy, table: ReleaseTable, batch_of: Batches, episodes: np.ndarray,
                    seed: int) -> dict[str, float]:
    """First-chunk-step errors on ``episodes`` (see the module docstring)."""
    torch.manual_seed(seed)
    policy.eval()
    ee_errors, force_errors, agree = [], [], []
    by_index = {e["episode_index"]: e for e in table.episodes}
    for episode in episodes:
        rows = _rows_of(table, np.array([episode]))[::OFFLINE_STRIDE]
        predicted = policy.predict_action_chunk(batch_of(rows))[:, 0].numpy()
        true = table.action[rows]
        record = by_index[int(episode)]
        hands = evaluated_hands(record["skill"])
        ee_error, force_error = _first_step_errors(predicted, true, hands)
        ee_errors.append(ee_error)
        force_errors.append(force_error)
        forces, true_forces = predicted[:, FORCE_DIMS][:, hands], true[:, FORCE_DIMS][:, hands]
        active = true_forces.max(axis=1) > CONTACT_THRESHOLD_N
        means = forces[active].mean(axis=0) if active.any() else np.zeros(len(hands))
        agree.append(all(in_prompt_band(float(m), record["band"]) for m in means))
    return {"ee_error_cm": float(np.mean(ee_errors)), "force_mae_n": float(np.mean(force_errors)),
            "band_agreement": float(np.mean(agree)), "validation_episodes": len(episodes)}


def train_variant(table: ReleaseTable, features: ReleaseFeatures, variant: str, config: VlaTrainingConfig,
                  frames: np.ndarray | None = None) -> TrainedVariant:
    """``config.steps`` AdamW steps of batch ``config.batch_size`` on the training episodes (seeded). Full
    fine-tuning (C8) needs the decoded ``frames`` (:func:`opt2vla.vla.features.decode_frames`)."""
    spec = variant_spec(variant)
    if spec.train_backbone and frames is None:
        raise ValueError(f"{variant} trains the encoders: it needs the decoded frames, not only cached features")

    def batch_of(rows: np.ndarray) -> dict:
        return make_batch(table, features, rows, spec, frames if spec.train_backbone else None)

    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    train_episodes, val_episodes = split_episodes(table, config.validation_fraction, config.seed)
    train_rows, val_rows = _rows_of(table, train_episodes), _rows_of(table, val_episodes)
    val_subset = val_rows[rng.permutation(len(val_rows))[:4 * VALIDATION_BATCH]] if len(val_rows) else val_rows
    policy = Opt2VlaPolicy(policy_config(variant, table, config), dataset_stats=table.stats)
    policy.train()
    optimizer = policy.config.get_optimizer_preset().build(policy.get_optim_params())
    curves: dict[str, list[float]] = {"step": [], "flow_loss": [], "aux_loss": [], "validation_step": [],
                                      "validation_flow_loss": [], "validation_ee_error_cm": [],
                                      "validation_force_mae_n": []}
    for step in progress.track(range(1, config.steps + 1), description=f"VLA {variant}"):
        rows = train_rows[rng.integers(0, len(train_rows), config.batch_size)]
        loss, info = policy(batch_of(rows))
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.get_optim_params(), GRAD_CLIP_NORM)
        optimizer.step()
        curves["step"].append(step)
        curves["flow_loss"].append(info["flow_loss"])
        if "aux_loss" in info:
            curves["aux_loss"].append(info["aux_loss"])
        if len(val_subset) and (step % config.eval_every == 0 or step == config.steps):
            curves["validation_step"].append(step)
            curves["validation_flow_loss"].append(_validation_loss(policy, batch_of, val_subset, config.seed))
            ee_error, force_error = _validation_errors(policy, table, batch_of, val_subset[:VALIDATION_BATCH],
                                                       config.seed)
            curves["validation_ee_error_cm"].append(ee_error)
            curves["validation_force_mae_n"].append(force_error)
    offline = offline_metrics(policy, table, batch_of, val_episodes, config.seed) if len(val_episodes) else {}
    return TrainedVariant(policy, curves, offline, val_episodes.tolist())


def plot_curves(curves: dict[str, list[float]], title: str, out: Path) -> Path:
    """Training flow loss (and the aux loss) per step with the validation flow loss; the validation end-effector
    and force errors of the first chunk step."""
    fig, (ax, errors) = plt.subplots(1, 2, figsize=(11, 3.5))
    ax.plot(curves["step"], curves["flow_loss"], lw=0.8, label="flow loss (train)")
    if curves["aux_loss"]:
        ax.plot(curves["step"], curves["aux_loss"], lw=0.8, label="future-torque loss (train)")
    if curves["validation_flow_loss"]:
        ax.plot(curves["validation_step"], curves["validation_flow_loss"], marker="o", label="flow loss (validation)")
    ax.set(xlabel="training step", ylabel="loss", title=title, yscale="log")
    ax.legend()
    if curves["validation_ee_error_cm"]:
        errors.plot(curves["validation_step"], curves["validation_ee_error_cm"], marker="o", label="EE target (cm)")
        errors.plot(curves["validation_step"], curves["validation_force_mae_n"], marker="s", label="force ref. (N)")
        errors.legend()
    errors.set(xlabel="training step", title="validation error, first chunk step")
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def save_trained(trained: TrainedVariant, variant: str, out: Path) -> Path:
    """``out/policy`` (``save_pretrained``), ``curves.json``, ``curves.png``, ``offline.json``."""
    out.mkdir(parents=True, exist_ok=True)
    trained.policy.save_pretrained(out / "policy")
    (out / "curves.json").write_text(json.dumps(trained.curves))
    plot_curves(trained.curves, f"VLA {variant}", out / "curves.png")
    (out / "offline.json").write_text(json.dumps({**trained.offline,
                                                  "validation_episode_indices": trained.validation_episodes}))
    return out
