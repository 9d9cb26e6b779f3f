import numpy as np
import pytest

from opt2vla.control.history import History
from opt2vla.control.randomization import observation_noise, sample_episode
from schemas.control import Randomization


def test_history_is_filled_with_the_first_sample_and_rolls_oldest_first():
    history = History(num_envs=2, length=3, dim=2)
    history.reset(np.array([0, 1]), np.array([[1.0, 1.0], [5.0, 5.0]]))
    np.testing.assert_array_equal(history.flat()[1], [5, 5, 5, 5, 5, 5])
    history.push(np.array([[2.0, 2.0], [6.0, 6.0]]))
    history.push(np.array([[3.0, 3.0], [7.0, 7.0]]))
    np.testing.assert_array_equal(history.flat()[0], [1, 1, 2, 2, 3, 3])
    history.reset(np.array([1]), np.array([[9.0, 9.0]]))
    np.testing.assert_array_equal(history.flat()[1], [9] * 6)
    np.testing.assert_array_equal(history.flat()[0], [1, 1, 2, 2, 3, 3])  # other environments untouched


def test_episode_draws_stay_in_the_papers_ranges_and_are_seeded():
    config = Randomization()
    draws = sample_episode(config, np.random.default_rng(0), 4000)
    assert 0.95 <= draws.motor_strength.min() and draws.motor_strength.max() <= 1.05
    assert 0.9 <= draws.kp_factor.min() and draws.kd_factor.max() <= 1.1
    assert 0.9 <= draws.gravity_factor.min() and draws.gravity_factor.max() <= 1.1
    assert set(np.unique(draws.action_delay_steps)) == {0, 1, 2, 3, 4}  # 0-20 ms at 5 ms control periods
    assert np.abs(draws.table_height_offset_m).max() <= 0.01
    again = sample_episode(config, np.random.default_rng(0), 4000)
    np.testing.assert_array_equal(draws.kp_factor, again.kp_factor)


def test_observation_noise_has_the_tables_standard_deviations():
    """Per step for the proprioception; once per episode for the commands (the teacher follows them)."""
    noise = observation_noise(Randomization(), np.random.default_rng(1), 20000)
    commands = sample_episode(Randomization(), np.random.default_rng(1), 20000)
    assert commands.ee_command_offset_m.std() == pytest.approx(0.02, rel=0.02)
    assert commands.force_command_offset_n.std() == pytest.approx(2.0, rel=0.02)
    assert not {"ref_ee_pos", "ref_contact_force"} & set(noise)
    assert noise["joint_pos"].std() == pytest.approx(0.0875, rel=0.02)
    assert noise["projected_gravity"].std() == pytest.approx(0.0375, rel=0.02)
