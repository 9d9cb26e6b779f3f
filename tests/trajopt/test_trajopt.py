"""Whole-body TO on the G1: solutions are dynamically feasible, hit the prescribed forces, and are judged."""

import numpy as np
import pytest

from opt2vla.robot.model import HAND_PAD_FRICTION
from opt2vla.trajopt import plans
from opt2vla.trajopt.library import Case, case_groups, solve_group, summary_stats, tables
from opt2vla.trajopt.problem import ProblemBuilder
from opt2vla.trajopt.robot import trajopt_robot
from opt2vla.trajopt.solve import (
    CONTACT_GAP_TOLERANCE_M,
    DRAG_JUDGED_SPEED_M_S,
    knot_dynamics_residual,
    reference_forces,
    retarget_forces,
    solve_plan,
)
from schemas.skills import BoxPickupParams, ShelfPushParams, WipeParams
from schemas.to_generation import ToGenerationConfig, WipeGrid
from schemas.trajopt import TrajOptConfig

CONFIG = TrajOptConfig()


@pytest.fixture(scope="module")
def wipe_results():
    config = ToGenerationConfig(skill="wipe", grid=WipeGrid(forces_n=(6.0, 14.0), table_heights_m=(0.67,)))
    (group,) = case_groups(config)
    return solve_group(group, config.solver)


def test_wipe_trajectories_are_valid_and_press_at_the_prescribed_force(wipe_results):
    for case, traj in wipe_results:
        assert traj.verdict["valid"], traj.verdict["reason"]
        assert traj.verdict["dynamics_residual"] <= 1e-6
        pressing = traj.hand_in_contact[:, 1] & np.array([p == "stroke" for p in traj.phase])
        assert pressing.sum() > 40
        np.testing.assert_allclose(traj.hand_normal_force_n[pressing, 1], case.force_n, atol=0.5)
        np.testing.assert_allclose(traj.hand_force_n[pressing, 1, 2], case.force_n, atol=0.5)  # the normal is z
        assert not traj.hand_in_contact[:, 0].any()  # the left hand stays off the table
        # the palm is on the tabletop and strokes along the forward axis
        np.testing.assert_allclose(traj.ee_pos[pressing, 1, 2], case.scene.table_height_m, atol=2e-3)
        assert np.ptp(traj.ee_pos[pressing, 1, 0]) > 0.11  # the 12 cm strokes, followed by the 3-D contact
        assert traj.t_s[pressing][-1] - traj.t_s[pressing][0] >= 12.0  # the paper's long back-and-forth wipe
        # the feet do not move
        assert np.abs(traj.ee_pos[:, 2:] - traj.ee_pos[0, 2:]).max() < 1e-3
        assert np.all(np.abs(traj.u) <= trajopt_robot().torque_limits + 1e-9)


def test_force_retargeting_is_exact_for_the_dynamics(wipe_results):
    """Shifting the torques by -J^T df (base wrench taken by the feet) gives the new forces at the same motion: each
    knot's force moves from the warm start's own to exactly the new prescribed force, its drag included."""
    (low_case, low), _ = wipe_results
    robot = trajopt_robot()
    phases = plans.wipe_plan(robot, low_case.scene, 14.0)
    problem, labels = ProblemBuilder(robot, CONFIG).build(phases)
    xs, _ = low.warm_start
    us = retarget_forces(robot, low, reference_forces(labels, phases), phases, labels)
    problem.calc(xs, us)
    gaps = max(np.abs(m.state.diff(d.xnext, x)).max()
               for m, d, x in zip(problem.runningModels, problem.runningDatas, xs[1:], strict=True))
    assert gaps < 1e-6
    stroke = [k for k, (name, _) in enumerate(labels[:-1]) if name == "stroke"]
    forces = np.array([problem.runningDatas[k].differential.multibody.contacts.contacts.todict()["right_palm"].f.linear
                       for k in stroke])
    np.testing.assert_allclose(forces, reference_forces(labels, phases)[stroke, 1], atol=1e-6)  # drag included
    np.testing.assert_allclose(forces[:, 2], 14.0, atol=1e-6)


def test_a_grip_too_weak_for_the_box_is_rejected_with_a_reason():
    case = Case("box_pickup", BoxPickupParams(box_mass_kg=2.0), 3.0, duration_s=5.6)  # 3 N cannot carry 1 kg a hand
    ((_, traj),) = solve_group([case], CONFIG)
    assert not traj.verdict["valid"]
    assert "grip cannot carry the box with a 20% friction margin" in traj.verdict["reason"]
    # the lift's acceleration asks for more than the static weight
    assert traj.verdict["grip_friction_margin_n"] < CONFIG.hand_friction * 3.0 - 1.2 * 2.0 * 9.81 / 2 < 0


def test_the_grip_keeps_a_margin_over_the_lift_acceleration():
    """With rubber-on-cardboard pads (mu 1.0), 1 kg at the paper's lightest 5 N per hand holds the box's weight
    statically (5.0 > 4.9 N) but not with a 20 % margin over the lift: rejected, as is 6.0 N (the lift's 0.58 m/s^2
    peak asks for 6.2 N); 6.5 N is carried. One contact model for the TO and the simulator."""
    cases = [Case("box_pickup", BoxPickupParams(box_mass_kg=1.0), f, duration_s=5.6) for f in (5.0, 6.0, 6.5)]
    verdicts = [traj.verdict for _, traj in solve_group(cases, CONFIG)]
    assert [v["valid"] for v in verdicts] == [False, False, True], [v["reason"] for v in verdicts]
    assert CONFIG.hand_friction * 5.0 - 9.81 / 2 > 0 > verdicts[0]["grip_friction_margin_n"]
    assert CONFIG.hand_friction == HAND_PAD_FRICTION == 1.0


def test_a_force_prescribed_off_the_surface_is_rejected():
    """Without the touch phase the wipe's force ramps up while the palm, lagging its descent, is still ~1 cm above
    the tabletop: rejected. Every plan's valid trajectory presses only on its surface, a moving one included."""
    robot = trajopt_robot()
    without_touch = [p for p in plans.wipe_plan(robot, WipeParams(), 10.0) if p.name != "touch"]
    verdict = solve_plan(robot, CONFIG, without_touch).verdict
    assert not verdict["valid"] and "force prescribed off the surface" in verdict["reason"]
    assert verdict["max_contact_gap_m"] > 0.005
    shelf = Case("shelf_push", ShelfPushParams(), 10.0, duration_s=6.2)  # the hand's surface moves with the box
    ((_, pushed),) = solve_group([shelf], CONFIG)
    assert pushed.verdict["valid"], pushed.verdict["reason"]
    assert pushed.verdict["max_contact_gap_m"] <= CONTACT_GAP_TOLERANCE_M


def test_the_stored_knots_balance_the_dynamics_and_a_broken_convention_shows(wipe_results):
    """The verdict's dynamics residual is computed from the stored knots (Pinocchio's inverse dynamics against the
    torques, foot wrenches and hand forces): ~1e-12 on a cold solve and a warm one, and well above 1e-3 when the
    stored base quaternion's order is wrong (w first), or the hand force loses its drag."""
    robot = trajopt_robot()
    for case, traj in wipe_results:
        phases = case.phases()
        assert traj.verdict["dynamics_residual"] == knot_dynamics_residual(robot, traj, phases) < 1e-6
    case, traj = wipe_results[0]
    wrong_order = type(traj)(**{**traj.__dict__, "q": traj.q.copy()})
    wrong_order.q[:, 3:7] = traj.q[:, [6, 3, 4, 5]]
    assert knot_dynamics_residual(robot, wrong_order, case.phases()) > 1e-3
    no_drag = type(traj)(**{**traj.__dict__, "hand_force_n": traj.hand_force_n.copy()})
    no_drag.hand_force_n[:, :, :2] = 0.0
    assert knot_dynamics_residual(robot, no_drag, case.phases()) > 1e-3


def test_the_wiping_palm_feels_coulomb_drag_against_its_slip(wipe_results):
    """Where the palm slides, the table's tangential force on it is mu f_n (the plan's table friction) against the
    palm's velocity, within 10 % (the verdict's check, recomputed here), and it reverses with the stroke."""
    for case, traj in wipe_results:
        mu = case.scene.table_friction
        velocity = np.gradient(traj.ee_pos[:, 1], traj.t_s, axis=0)
        sliding = (np.array([p == "stroke" for p in traj.phase])
                   & (np.linalg.norm(velocity[:, :2], axis=1) > DRAG_JUDGED_SPEED_M_S))
        tangential, normal = traj.hand_force_n[sliding, 1, :2], traj.hand_force_n[sliding, 1, 2]
        np.testing.assert_allclose(np.linalg.norm(tangential, axis=1), mu * normal, rtol=0.1)
        direction = velocity[sliding, :2] / np.linalg.norm(velocity[sliding, :2], axis=1, keepdims=True)
        assert np.all(np.einsum("ki,ki->k", tangential, direction) < -0.9 * mu * normal)
        assert (tangential[:, 0] > 0).any() and (tangential[:, 0] < 0).any()
        assert traj.verdict["max_drag_error"] <= 0.1


def test_tables_keep_invalid_trajectories_only_in_the_stats(wipe_results):
    bad = Case("wipe", WipeParams(), 9.0)
    _, traj = wipe_results[0]
    invalid = type(traj)(**{**traj.__dict__, "verdict": {**traj.verdict, "valid": False, "reason": "test"}})
    knots, stats = tables([*wipe_results, (bad, invalid)])
    assert stats.num_rows == 3 and knots.num_rows == sum(len(t.t_s) for _, t in wipe_results)
    assert set(knots.column("trajectory_id").to_pylist()) == {c.trajectory_id for c, _ in wipe_results}
    summary = summary_stats(stats)
    assert summary["trajectories"] == 3 and summary["valid"] == 2
    assert len(knots.column("q")[0].as_py()) == 36 and len(knots.column("ee_pos")[0].as_py()) == 12


def test_pickup_grid_respects_the_papers_per_mass_force_ranges():
    from schemas.to_generation import BoxPickupGrid

    config = ToGenerationConfig(skill="box_pickup", grid=BoxPickupGrid(forces_n=(3.0, 5.0, 10.0, 20.0)))
    forces = {g[0].scene.box_mass_kg: [c.force_n for c in g] for g in case_groups(config)}
    assert forces == {0.5: [3.0, 5.0, 10.0, 20.0], 1.0: [5.0, 10.0, 20.0], 2.0: [10.0, 20.0]}


def test_bad_grid_values_are_refused_with_the_field():
    from schemas.errors import ConfigError, validated

    with pytest.raises(ConfigError, match="forces_n"):
        validated(WipeGrid, {"forces_n": (5.0, 25.0)})
    with pytest.raises(ConfigError, match="table_heights_m"):
        validated(WipeGrid, {"forces_n": (5.0,), "table_heights_m": (1.4,)})


def test_squeeze_forces_push_the_palms_outward_and_balance_the_dynamics():
    """In the hold phase of a pickup the box pushes each palm outward with the prescribed force; with those forces,
    the TO torques and the foot wrenches, Pinocchio's inverse dynamics balances (the contact sign is right) and the
    palms sit on the box faces (the 1D contact reference is not mirrored)."""
    import pinocchio as pin

    case = Case("box_pickup", BoxPickupParams(box_mass_kg=1.0), 10.0, duration_s=5.6)
    ((_, traj),) = solve_group([case], CONFIG)
    assert traj.verdict["valid"], traj.verdict["reason"]
    robot = trajopt_robot().carrying(1.0)
    model, data = robot.model, robot.model.createData()
    k = len(traj.t_s) - 20  # mid hold: at rest
    assert traj.phase[k] == "hold"
    q, v, u = traj.q[k], traj.v[k], traj.u[k]
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    generalized = np.concatenate([np.zeros(6), u])
    for i, frame in enumerate(robot.foot_frames.values()):
        generalized += pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED).T @ traj.foot_wrench[k, i]
    for i, side in enumerate(("left", "right")):
        jac = pin.getFrameJacobian(model, data, robot.palm_frames[side], pin.LOCAL_WORLD_ALIGNED)
        generalized += jac[:3].T @ traj.hand_force_n[k, i]
    np.testing.assert_allclose(traj.hand_force_n[k, :, 1], [10.0, -10.0], atol=0.5)  # outward on each palm
    gravity_and_bias = pin.rnea(model, data, q, v, np.zeros(model.nv))
    assert np.abs(generalized - gravity_and_bias).max() < 0.5  # N or N m; small accelerations remain at rest
    np.testing.assert_allclose(traj.ee_pos[k, :2, 1], [0.12, -0.12], atol=2e-3)


def test_pickup_replayed_open_loop_in_mujoco_squeezes_and_lifts_the_box():
    """TO and simulator agree: the TO motion and torques alone, replayed in MuJoCo without force feedback, hold
    the box at the prescribed squeeze and lift it past the success threshold."""
    from opt2vla.skills.box_pickup import box_pickup_success
    from opt2vla.trajopt.replay import replay

    case = Case("box_pickup", BoxPickupParams(box_mass_kg=1.0), 10.0, duration_s=5.6)
    ((_, traj),) = solve_group([case], CONFIG)
    result = replay("box_pickup", case.scene, traj)
    holding = result.t_s > traj.t_s[-1] - 2.0
    np.testing.assert_allclose(result.palm_force_n[holding].mean(axis=0), 10.0, atol=1.0)
    box = result.data.body("pickup_box")
    assert box_pickup_success(box.xpos[None], box.xquat[None], case.scene.table_height_m)
    assert result.base_height_m.min() > 0.7
