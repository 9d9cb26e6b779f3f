import mujoco
import numpy as np
import pytest

from opt2vla.control.references import ReferenceLibrary
from opt2vla.robot.pinocchio_model import pin_to_mj_q, pin_to_mj_v
from opt2vla.skills import get_skill
from opt2vla.trajopt.library import Case, solve_group, tables
from schemas.skills import BoxPickupParams
from schemas.trajopt import TrajOptConfig
from tests.cases import short_s


@pytest.fixture(scope="module")
def solved():
    cases = [Case("box_pickup", BoxPickupParams(box_mass_kg=1.0), f, duration_s=short_s("box_pickup"))
             for f in (8.0, 12.0)]
    results = solve_group(cases, TrajOptConfig())
    knots, _ = tables(results)
    return results, ReferenceLibrary(knots)


def test_knots_are_reproduced_in_mujoco_conventions(solved):
    results, library = solved
    assert len(library) == 2 and list(library.target_force_n) == [8.0, 12.0]
    _, traj = results[1]
    k = np.array([0, 37, len(traj.t_s) - 1])
    ref = library.sample(np.array([1, 1, 1]), traj.t_s[k])
    for row, knot in enumerate(k):
        q_mj = pin_to_mj_q(traj.q[knot])
        v_mj = pin_to_mj_v(q_mj, traj.v[knot])
        np.testing.assert_allclose(ref.base_pos[row], q_mj[:3], atol=1e-12)
        np.testing.assert_allclose(ref.base_quat[row], q_mj[3:7] / np.linalg.norm(q_mj[3:7]), atol=1e-12)
        np.testing.assert_allclose(ref.base_lin_vel_world[row], v_mj[:3], atol=1e-9)
        np.testing.assert_allclose(ref.joint_pos[row], q_mj[7:], atol=1e-12)
        np.testing.assert_allclose(ref.contact_force_n[row], traj.hand_force_ref_n[knot], atol=1e-12)
    np.testing.assert_allclose(ref.arm_torque[0], traj.u[0][-14:])


def test_references_interpolate_between_knots_and_hold_after_the_end(solved):
    results, library = solved
    _, traj = results[0]
    dt = library.knot_dt_s
    mid = library.sample(np.array([0]), np.array([10.5 * dt]))
    np.testing.assert_allclose(mid.joint_pos[0], 0.5 * (traj.q[10, 7:] + traj.q[11, 7:]), atol=1e-12)
    late = library.sample(np.array([0]), np.array([library.duration_s(np.array([0]))[0] + 3.0]))
    np.testing.assert_allclose(late.ee_pos[0].ravel(), traj.ee_pos[-1].ravel(), atol=1e-12)


def test_reference_end_effectors_match_mujoco_forward_kinematics(solved):
    """The library's palm and foot positions are where MuJoCo puts those sites at the reference configuration."""
    _, library = solved
    model = get_skill("box_pickup").nominal_model
    data = mujoco.MjData(model)
    ref = library.sample(np.array([0]), np.array([62 * library.knot_dt_s]))  # on a knot
    data.qpos[:3], data.qpos[3:7], data.qpos[7:36] = ref.base_pos[0], ref.base_quat[0], ref.joint_pos[0]
    mujoco.mj_kinematics(model, data)
    for i, site in enumerate(("left_palm", "right_palm", "left_foot", "right_foot")):
        np.testing.assert_allclose(data.site(site).xpos, ref.ee_pos[0, i], atol=1e-6)
