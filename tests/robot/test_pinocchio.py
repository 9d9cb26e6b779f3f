import mujoco
import numpy as np
import pinocchio as pin

from opt2vla.robot import model as robot
from opt2vla.robot.consistency import random_configuration
from opt2vla.robot.pinocchio_model import (
    build_pinocchio_model,
    mj_to_pin_q,
    mj_to_pin_v,
    pin_to_mj_q,
    pin_to_mj_v,
)


def test_root_joint_and_torque_limits():
    model = build_pinocchio_model()
    assert model.names[1] == "root_joint"
    assert model.nq == 36 and model.nv == 35
    assert model.effortLimit[6 + 3] == 139  # left knee


def test_configuration_and_velocity_mappings_round_trip_and_preserve_kinetic_energy():
    mj_model = robot.build_robot_spec().compile()
    mj_data = mujoco.MjData(mj_model)
    pin_model = build_pinocchio_model()
    pin_data = pin_model.createData()
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = random_configuration(mj_model, rng)
        v = rng.normal(size=mj_model.nv)
        np.testing.assert_allclose(pin_to_mj_q(mj_to_pin_q(q)), q)
        np.testing.assert_allclose(pin_to_mj_v(q, mj_to_pin_v(q, v)), v, atol=1e-12)
        mj_data.qpos[:], mj_data.qvel[:] = q, v
        mujoco.mj_forward(mj_model, mj_data)
        mass = np.zeros((mj_model.nv, mj_model.nv))
        mujoco.mj_fullM(mj_model, mj_data, mass)
        energy_mj = 0.5 * v @ mass @ v
        energy_pin = pin.computeKineticEnergy(pin_model, pin_data, mj_to_pin_q(q), mj_to_pin_v(q, v))
        assert abs(energy_pin - energy_mj) <= 1e-9 * max(1.0, energy_mj)
