import numpy as np
import pytest

from opt2vla.control.delay import ActionDelay
from opt2vla.geometry import orientation_error


def test_each_environment_applies_the_action_issued_its_delay_ago():
    delay = ActionDelay(num_envs=3, max_delay_steps=4, dim=1)
    delay.reset(np.arange(3), np.array([0, 2, 4]), np.zeros((3, 1)))
    applied = [delay(np.full((3, 1), float(step)))[:, 0] for step in range(1, 7)]
    np.testing.assert_array_equal([a[0] for a in applied], [1, 2, 3, 4, 5, 6])  # no delay
    np.testing.assert_array_equal([a[1] for a in applied], [0, 0, 1, 2, 3, 4])  # 10 ms
    np.testing.assert_array_equal([a[2] for a in applied], [0, 0, 0, 0, 1, 2])  # 20 ms
    with pytest.raises(ValueError, match="0-4 control periods"):
        delay.reset(np.array([0]), np.array([5]), np.zeros((1, 1)))


def test_orientation_error_is_the_relative_rotation_vector():
    identity = np.array([1.0, 0.0, 0.0, 0.0])
    angle = 0.3
    about_z = np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])
    np.testing.assert_allclose(orientation_error(identity, about_z), [0.0, 0.0, angle], atol=1e-12)
    np.testing.assert_allclose(orientation_error(about_z, about_z), 0.0, atol=1e-12)
    np.testing.assert_allclose(orientation_error(identity, -about_z), [0.0, 0.0, angle], atol=1e-12)  # q ~ -q
