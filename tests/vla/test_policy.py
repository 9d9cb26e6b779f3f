"""The planner's variants as Table II defines them, its LeRobot save/load round trip, and its training on a smoke
release."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from opt2vla.vla.configuration_opt2vla import STATE_DIM, Opt2VlaConfig
from opt2vla.vla.modeling_opt2vla import Opt2VlaPolicy, StateAndTorqueEncoder
from opt2vla.vla.samples import STATE_KEY, TEXT_TOKENS_KEY, VISION_TOKENS_KEY, make_batch
from opt2vla.vla.training import policy_config, train_variant
from schemas.dataset import CAMERA_KEY
from schemas.errors import ConfigError
from schemas.vla import CHUNK, VARIANTS, VlaModelConfig, VlaTrainingConfig, variant_spec

SMALL = VlaModelConfig(width=32, heads=2, dit_layers=2)
N_TORQUE = 14


def _policy(variant: str, **kwargs) -> Opt2VlaPolicy:
    torch.manual_seed(0)
    return Opt2VlaPolicy(Opt2VlaConfig(variant=variant, device="cpu", width=32, heads=2, dit_layers=2, **kwargs))


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_each_variant_reads_its_state_and_torque_as_table_ii_says(variant: str) -> None:
    policy = _policy(variant)
    spec = VARIANTS[variant]
    state = policy._state_vector(torch.randn(2, 10, STATE_DIM))
    encoded = policy.head.state_encoder(state, torch.zeros(2, dtype=torch.long))
    kinematic = STATE_DIM - N_TORQUE
    expected_width = {"none": kinematic * spec.history, "state": STATE_DIM * spec.history,
                      "token": (kinematic + N_TORQUE) * spec.history}[spec.torque.value]
    assert state.shape == (2, 1, expected_width)
    assert encoded.shape[1] == (2 if spec.torque.value == "token" else 1)  # C6-C8: exactly one extra token
    assert isinstance(policy.head.state_encoder, StateAndTorqueEncoder) == (spec.torque.value == "token")
    assert (policy.aux_head is not None) == (variant in ("C1", "C3", "C5", "C7", "C8"))


def test_c0_ignores_the_torque_and_c4_reads_its_history() -> None:
    c0, c4 = _policy("C0"), _policy("C4")
    state = torch.randn(1, 10, STATE_DIM)
    changed_torque, changed_past = state.clone(), state.clone()
    changed_torque[..., 64:] += 5.0
    changed_past[:, 0] += 5.0
    assert torch.equal(c0._state_vector(state), c0._state_vector(changed_torque))
    assert torch.equal(c0._state_vector(state), c0._state_vector(changed_past))  # history 1: the newest only
    assert not torch.equal(c4._state_vector(state), c4._state_vector(changed_torque))
    assert not torch.equal(c4._state_vector(state), c4._state_vector(changed_past))


@pytest.mark.parametrize("variant", ["C0", "C4", "C7"])
def test_the_predicted_chunk_answers_the_state_and_torque_history_the_variant_reads(variant: str) -> None:
    """At the action model's output, not only at its state encoder: the DiT's self-attention carries the state
    (and torque) tokens to the action tokens (with cross-attention alone no state changes any chunk)."""
    policy = _policy(variant).eval()
    state = torch.randn(1, 10, STATE_DIM)
    changed_torque, changed_past, changed_now = state.clone(), state.clone(), state.clone()
    changed_torque[..., STATE_DIM - N_TORQUE:] += 5.0
    changed_past[:, 0, :STATE_DIM - N_TORQUE] += 5.0
    changed_now[:, -1, :STATE_DIM - N_TORQUE] += 5.0
    tokens = {VISION_TOKENS_KEY: torch.randn(1, 4, 1280), TEXT_TOKENS_KEY: torch.randn(1, 16, 384)}

    def chunk(history: torch.Tensor) -> torch.Tensor:
        torch.manual_seed(0)  # the same flow noise
        return policy.predict_action_chunk({STATE_KEY: history, **tokens})

    reads = {"now": True, "past": VARIANTS[variant].history > 1, "torque": VARIANTS[variant].torque.value != "none"}
    for name, history in (("now", changed_now), ("past", changed_past), ("torque", changed_torque)):
        assert (not torch.equal(chunk(history), chunk(state))) == reads[name], name


def test_unknown_variant_is_one_clear_error() -> None:
    with pytest.raises(ConfigError, match=r"unknown VLA variant 'C9' \(allowed: C0, C1, .*C8\)"):
        variant_spec("C9")


def test_history_repeats_the_first_observation_at_an_episode_start(smoke_table, smoke_features) -> None:
    first = int(np.flatnonzero(smoke_table.episode == 1)[0])
    batch = make_batch(smoke_table, smoke_features, np.array([first, first + 25]), variant_spec("C7"))
    history = batch["observation.state"]
    assert torch.equal(history[0], history[0, :1].expand_as(history[0]))  # nothing before frame 0
    np.testing.assert_array_equal(history[1, -3:].numpy(), smoke_table.state[[first + 5, first + 15, first + 25]])
    np.testing.assert_array_equal(history[1, :-3].numpy(), np.repeat(smoke_table.state[[first]], 7, axis=0))
    end = int(np.flatnonzero(smoke_table.episode == 1)[-1])
    pad = make_batch(smoke_table, smoke_features, np.array([end - 3]), variant_spec("C7"))["action_is_pad"][0]
    assert pad.tolist() == [False] * 4 + [True] * (CHUNK - 4)


def test_save_and_load_predict_the_same_chunk(tmp_path, smoke_table, smoke_features) -> None:
    config = policy_config("C7", smoke_table, VlaTrainingConfig(model=SMALL))
    policy = Opt2VlaPolicy(config, dataset_stats=smoke_table.stats)
    policy.save_pretrained(tmp_path / "policy")
    loaded = Opt2VlaPolicy.from_pretrained(tmp_path / "policy")
    batch = make_batch(smoke_table, smoke_features, np.arange(3), policy.spec)
    policy.eval()
    torch.manual_seed(3)
    expected = policy.predict_action_chunk(batch)
    torch.manual_seed(3)
    assert torch.equal(loaded.predict_action_chunk(batch), expected)
    assert torch.equal(loaded.action_mean, torch.as_tensor(smoke_table.stats["action"]["mean"]))
    assert not any(k.startswith(("vision_encoder", "text_encoder")) for k in loaded.state_dict())  # T-H: not saved


def test_training_steps_lower_the_loss(smoke_table, smoke_features) -> None:
    config = VlaTrainingConfig(steps=60, batch_size=16, eval_every=20, learning_rate=1e-3, model=SMALL)
    trained = train_variant(smoke_table, smoke_features, "C7", config)
    flow, aux = (np.array(trained.curves[k]) for k in ("flow_loss", "aux_loss"))
    assert flow[-10:].mean() < 0.7 * flow[:10].mean() and aux[-10:].mean() < 0.7 * aux[:10].mean()
    assert len(trained.curves["validation_flow_loss"]) == 3  # steps 20, 40, 60 on the held-out episode
    for key in ("validation_ee_error_cm", "validation_force_mae_n"):
        assert len(trained.curves[key]) == 3 and np.all(np.isfinite(trained.curves[key]))
    assert set(trained.offline) >= {"ee_error_cm", "force_mae_n", "band_agreement"}


def _raw_batch(smoke_table, smoke_release) -> dict:
    from opt2vla.dataset.lerobot_writer import load

    dataset = load(smoke_release / "lerobot", "test/vla")
    items = [dataset[i] for i in (0, 50)]
    images = torch.stack([(item[CAMERA_KEY] * 255).round().to(torch.uint8) for item in items])
    rows = np.array([0, 50])
    return {"observation.state": torch.from_numpy(smoke_table.state[rows])[:, None].expand(-1, 10, -1),
            CAMERA_KEY: images, "task": [item["task"] for item in items],
            "action": torch.from_numpy(smoke_table.action[rows])[:, None].expand(-1, CHUNK, -1),
            "action_is_pad": torch.zeros(2, CHUNK, dtype=torch.bool),
            "future_torque": torch.zeros(2, CHUNK, N_TORQUE),
            "future_torque_is_pad": torch.zeros(2, CHUNK, dtype=torch.bool)}


def _encoder_weights(policy: Opt2VlaPolicy) -> list[torch.Tensor]:
    vision, text = policy.encoders()
    return [p.detach().clone() for p in [*vision.parameters(), *text.parameters()]]


@pytest.mark.parametrize(("variant", "trains"), [("C7", False), ("C8", True)])
def test_only_full_fine_tuning_changes_the_encoders(variant, trains, smoke_table, smoke_release) -> None:
    policy = _policy(variant)
    before = _encoder_weights(policy)
    optimizer = torch.optim.SGD(policy.get_optim_params(), lr=1e-2)
    batch = _raw_batch(smoke_table, smoke_release)
    for _ in range(2):
        loss, _ = policy(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    after = _encoder_weights(policy)
    changed = any(not torch.equal(a, b) for a, b in zip(before, after, strict=True))
    assert changed == trains


def test_the_one_embodiment_fast_path_computes_what_groot_computes() -> None:
    from lerobot.policies.groot.action_head.flow_matching_action_head import CategorySpecificLinear

    policy = _policy("C7")
    layers = [m for m in policy.head.modules() if isinstance(m, CategorySpecificLinear)]
    assert len(layers) == 7 and all(type(m) is not CategorySpecificLinear for m in layers)
    for layer in layers:
        x = torch.randn(3, 5, layer.W.shape[1])
        ids = torch.zeros(3, dtype=torch.long)
        torch.testing.assert_close(layer(x, ids), CategorySpecificLinear.forward(layer, x, ids))


def test_full_fine_tuning_trains_on_decoded_frames(smoke_release, smoke_table, smoke_features) -> None:
    from opt2vla.vla.features import decode_frames

    frames = decode_frames(smoke_release / "lerobot", SMALL.image_size)
    assert frames.shape == (len(smoke_table.state), 3, *SMALL.image_size) and frames.dtype == np.uint8
    config = VlaTrainingConfig(steps=2, batch_size=4, eval_every=2, model=SMALL)
    with pytest.raises(ValueError, match="C8 trains the encoders: it needs the decoded frames"):
        train_variant(smoke_table, smoke_features, "C8", config)
    trained = train_variant(smoke_table, smoke_features, "C8", config, frames)
    assert any(k.startswith("vision_encoder.") for k in trained.policy.state_dict())  # trained: saved with it
    assert len(trained.curves["flow_loss"]) == 2 and np.isfinite(trained.offline["force_mae_n"])
