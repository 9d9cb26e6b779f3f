"""The privileged teacher completes every skill under the evaluation protocol; grips hold and strokes keep contact
with the contact model of the robot and scenes; DAgger labels are the teacher's actions on the student's states."""

import copy
import dataclasses

import numpy as np
import pytest
import torch

from opt2vla.control.env import ForceTrackingEnv, in_base_frame
from opt2vla.control.force_tracking import EVALUATION_RANDOMIZATION
from opt2vla.control.observations import actor_columns
from opt2vla.control.references import ReferenceLibrary
from opt2vla.control.rollout import run_first_episodes, sustained_window, teacher_actor
from opt2vla.control.teacher import ARM_JOINTS, PrivilegedTeacher, TeacherGains
from opt2vla.control.training import DaggerData, collect_dagger_round
from opt2vla.geometry import box_corners, quat_to_matrix
from opt2vla.sim.batched import CONTROL_DT_S, N_ROBOT_QPOS
from opt2vla.skills.box_pickup import BOX_HALF_M
from opt2vla.trajopt.library import Case, solve_group, tables
from schemas.control import ControlEnvConfig, Variant
from schemas.skills import BoxPickupParams, ShelfPushParams, WipeParams
from schemas.trajopt import TrajOptConfig
from tests.cases import short_s

EVALUATION = ControlEnvConfig(randomization=EVALUATION_RANDOMIZATION)
CONTACT_FRACTION = {0.3: 0.97, 0.6: 0.92}
MAX_MAE_N = {0.3: 1.5, 0.6: 2.6}
"""Measured with the teacher on 7.2 s wipes at 5, 10, 20 N: contact over 98.0-99.9 % of the pressed steps and
0.7-1.1 N MAE at mu 0.3, 93.9-98.8 % and 1.2-2.3 N at 0.6."""


def _library(cases: list[Case]) -> ReferenceLibrary:
    knots, _ = tables(solve_group(cases, TrajOptConfig()))
    return ReferenceLibrary(knots)


@pytest.fixture(scope="module")
def wipe_library() -> ReferenceLibrary:
    """Two double strokes (7.2 s) at 5, 10 and 20 N, the drag planned at the friction range's middle."""
    return _library([Case("wipe", WipeParams(), f, duration_s=7.2) for f in (5.0, 10.0, 20.0)])


@pytest.fixture(scope="module")
def lightest_grips() -> ReferenceLibrary:
    """The lightest grips the pads carry with the TO's 20 % margin: 0.5 kg at 3.5 N, 1 kg at 6.5 N, 2 kg at 12.5 N
    per hand (the paper's 3, 5 and 10 N are dropped by the library at mu 1.0)."""
    return _library([Case("box_pickup", BoxPickupParams(box_mass_kg=m), f, duration_s=short_s("box_pickup"))
                     for m, f in ((0.5, 3.5), (1.0, 6.5), (2.0, 12.5))])


def _teacher_episodes(skill: str, library: ReferenceLibrary):
    env = ForceTrackingEnv(skill, library, Variant.FCT, len(library), EVALUATION, seed=0,
                           trajectories=np.arange(len(library)))
    try:
        return run_first_episodes(env, teacher_actor)
    finally:
        env.close()


def test_the_teacher_pushes_the_box_into_the_wall_band_at_the_commanded_force():
    library = _library([Case("shelf_push", ShelfPushParams(), 10.0, duration_s=short_s("shelf_push"))])
    [outcome] = _teacher_episodes("shelf_push", library)
    assert outcome.success and not outcome.fell and outcome.mae_n < 1.0


def test_a_push_commanded_to_stop_short_of_the_wall_still_brings_the_box_there():
    """The training randomization's command offsets (2 cm) can end a push short of the wall; the teacher's
    guarded move (``push_lead_m`` ahead of a touching palm until the force loop may engage) still brings the box
    into the wall band. (Before the hands stopped colliding with each other, the box also stopped short without
    the lead in this scene; now it reaches the wall either way.)"""
    offset = ShelfPushParams(box_offset_y_m=0.03)
    library = _library([Case("shelf_push", offset, 5.0, duration_s=short_s("shelf_push"))])
    env = ForceTrackingEnv("shelf_push", library, Variant.FCT, 1, EVALUATION, seed=0, trajectories=np.array([0]))
    try:
        env._ee_command_offset[0, 4] = 0.025  # the right palm's push ends 2.5 cm short (base y, away from the wall)
        env._obs = env._observe(env.sim.sense(), env.current_references())  # the actor reads the offset command
        [outcome] = run_first_episodes(env, teacher_actor)
    finally:
        env.close()
    assert outcome.success and not outcome.fell


def test_the_idle_hand_reads_no_force_where_the_pushing_hand_passes_close():
    """At +3 cm box offset the pushing right hand passes within the left hand's collider; the hands do not collide,
    so the idle left palm's force label stays at zero through the push and the hold."""
    library = _library([Case("shelf_push", ShelfPushParams(box_offset_y_m=0.03), 10.0,
                             duration_s=short_s("shelf_push"))])
    [outcome] = _teacher_episodes("shelf_push", library)
    assert outcome.success and np.array(outcome.palm_force_n)[:, 0].max() <= 0.5


def test_the_guarded_push_leads_only_once_the_reference_push_has_ended():
    """A touching palm on its reference, the box short of the wall: while the plan's palm still moves along the
    push, the label follows the plan (the same as a lead-free teacher's); once the plan's palm stands still, the lead
    acts. A lead along the whole push taught the student, which does not see the wall contact, to press on after
    it. (Driven by the teacher itself the palm lags a moving plan by more than the lead, so only such a state, one a
    student visits, tells the two apart.)"""
    library = _library([Case("shelf_push", ShelfPushParams(), 5.0, duration_s=short_s("shelf_push"))])
    env = ForceTrackingEnv("shelf_push", library, Variant.FCT, 1, EVALUATION, seed=0, trajectories=np.array([0]))
    try:
        model, kp, box_at_start = env.sim.model, env._kp0, env.sim.qpos()[:, N_ROBOT_QPOS:]
    finally:
        env.close()
    face = PrivilegedTeacher("shelf_push", model, 1, kp).faces[1]
    times = np.arange(0.0, library.duration_s(np.array([0]))[0], CONTROL_DT_S)
    palm = library.sample(np.zeros(len(times), dtype=int), times)
    speed = np.diff(palm.ee_pos[:, 1], axis=0) @ -np.asarray(face.normal) / CONTROL_DT_S
    touching = palm.hand_in_contact[1:, 1]
    still = TeacherGains().push_still_m_s

    def labels(k: int, previous: int) -> list[np.ndarray]:
        """With and without the lead, at step ``k`` after a call at step ``previous``."""
        out = []
        for lead in (TeacherGains().push_lead_m, 0.0):
            teacher = PrivilegedTeacher("shelf_push", model, 1, kp, gains=TeacherGains(push_lead_m=lead))
            for step in (previous, k):
                ref = library.sample(np.array([0]), times[step:step + 1])
                qpos = np.concatenate([ref.base_pos, ref.base_quat, ref.joint_pos], axis=1)
                target = teacher.action(qpos, np.array([[0.0, 5.0]]), ref, box_at_start)
            out.append(target)
        return out

    pushing = int(np.flatnonzero(touching & (speed > 2 * still))[0]) + 1
    with_lead, lead_free = labels(pushing, pushing - 1)
    np.testing.assert_allclose(with_lead, lead_free, atol=1e-12)
    with_lead, lead_free = labels(pushing, pushing)  # the same reference twice: the plan's palm stands still
    assert np.abs(with_lead - lead_free).max() > 1e-3


def test_the_lightest_grips_lift_the_box_and_hold_it_for_two_seconds(lightest_grips):
    """The box's lowest point stays >= 5 cm above the tabletop through the final 2 s of holding, at the commanded
    grip (the force loop does not squeeze harder than asked)."""
    for e, outcome in enumerate(_teacher_episodes("box_pickup", lightest_grips)):
        pose = np.asarray(outcome.object_pose)
        lowest = box_corners(pose[:, :3], pose[:, 3:], BOX_HALF_M)[..., 2].min(axis=-1)
        hold = lowest[-int(2.0 / 0.005):] - lightest_grips.scenes[e]["table_height_m"]
        assert outcome.success and not outcome.fell, lightest_grips.scenes[e]
        assert hold.min() >= 0.05, (lightest_grips.scenes[e], hold.min())
        assert outcome.mae_n < 0.5


@pytest.mark.parametrize("mu", [0.3, 0.6])
def test_pressed_strokes_against_real_friction_keep_contact_and_wipe_five_centimetres(wipe_library, mu):
    """At both ends of the wiping friction range (the plan's drag is the middle's, the teacher corrects the rest),
    at 5, 10 and 20 N: the palm keeps the tabletop over almost every step of the pressed strokes and holds the
    force; one stroke of >= 5 cm passes the appendix test, except at 5 N on mu 0.6 (the gentle press loses the
    table for a few steps at each reversal: no 5 cm stroke in two double strokes; over the 15 s wipe the local
    Table I passes it)."""
    config = ControlEnvConfig(randomization=EVALUATION_RANDOMIZATION.model_copy(update={"table_friction": (mu, mu)}))
    env = ForceTrackingEnv("wipe", wipe_library, Variant.FCT, len(wipe_library), config, seed=0,
                           trajectories=np.arange(len(wipe_library)))
    assert [env.episode_scene(e)["table_friction"] for e in range(len(wipe_library))] == [mu] * len(wipe_library)
    pressed_forces: list[list[float]] = [[] for _ in range(len(wipe_library))]

    def after_step(step, sensing, ref, alive):
        window = sustained_window("wipe", ref, wipe_library.target_force_n, wipe_library.duration_s(
            np.arange(len(wipe_library))), step * 0.005) & alive
        for e in np.flatnonzero(window):
            pressed_forces[e].append(float(sensing.palm_force[e, 1]))

    try:
        outcomes = run_first_episodes(env, teacher_actor, after_step)
    finally:
        env.close()
    for e, outcome in enumerate(outcomes):
        assert outcome.success or (mu, wipe_library.target_force_n[e]) == (0.6, 5.0)
        assert not outcome.fell
        forces = np.array(pressed_forces[e])
        assert len(forces) > 800 and (forces > 0.0).mean() > CONTACT_FRACTION[mu], (forces > 0.0).mean()
        assert outcome.mae_n < MAX_MAE_N[mu], outcome.mae_n


def test_dagger_labels_are_the_teachers_actions_on_the_students_own_states(library):
    """A student that outputs zeros drives the robot; every visited state is labelled by the teacher, which an
    identical env driven by the same actions (its teacher following them) reproduces step by step, and the labels
    are not what was executed."""
    def zero_student(obs):
        return torch.zeros(obs.batch_size[0], 29)

    env = ForceTrackingEnv("box_pickup", library, Variant.FCT, 2, EVALUATION, seed=0, trajectories=np.arange(2))
    twin = ForceTrackingEnv("box_pickup", library, Variant.FCT, 2, EVALUATION, seed=0, trajectories=np.arange(2))
    try:
        data = DaggerData(2 * env.max_episode_length, ["policy"])
        collect_dagger_round(env, zero_student, 0.0, 0.0, torch.Generator().manual_seed(0), data)
        visited, labels = data.observations, data.labels
        twin.reset_all()
        expected = []
        for _ in range(twin.max_episode_length):
            expected.append(torch.from_numpy(twin.teacher_action()).float())
            twin.teacher_follows(np.zeros((2, 29)), np.arange(2))
            twin.step(torch.zeros(2, 29))
    finally:
        env.close()
        twin.close()
    torch.testing.assert_close(labels, torch.cat(expected))
    assert len(visited) == len(labels) == 2 * env.max_episode_length and list(visited.keys()) == ["policy"]
    assert labels.abs().mean() > 0.1  # the teacher asks for the reach the zero student never makes


def _wiping_teacher_after(library: ReferenceLibrary, executed_deviation, pressing_steps: int = 0
                          ) -> tuple[np.ndarray, ...]:
    """Drive one wipe env by its teacher until the right hand presses (force loop on, left hand free) and
    ``pressing_steps`` more, then let a
    copy of the teacher follow its own action and another copy its action plus ``executed_deviation(teacher)``;
    returns, at the same state, (deviation, the second copy's next action minus the first's, the first copy's next
    action minus that of the teacher that did not follow, the pressing hand's set-point shift per newton)."""
    env = ForceTrackingEnv("wipe", library, Variant.FCT, 1, EVALUATION, seed=0, trajectories=np.array([0]))
    try:
        teacher = env.teacher
        pressed = 0
        for _ in range(env.max_episode_length):
            action = env.teacher_action()
            pressed += bool(teacher._regulated[0, 1])
            if pressed > pressing_steps:
                break
            env.step(torch.from_numpy(action).float())
        assert teacher._regulated[0, 1] and not teacher._regulated[0, 0]
        own, shifted = copy.deepcopy(teacher), copy.deepcopy(teacher)
        deviation = executed_deviation(teacher)
        target = teacher._target.copy()
        own.follow(target, np.array([0]))
        shifted.follow(target + deviation, np.array([0]))
        qpos = env.sim.qpos()
        reference = env.library.sample(env._trajectory, env._t + CONTROL_DT_S)
        inputs = (qpos[:, :N_ROBOT_QPOS], env._palm_force, reference, qpos[:, N_ROBOT_QPOS:])
        own_next = own.action(*inputs)
        per_newton = own._force_direction[0, 1] / own.gains.force_integral_per_s
        return deviation, shifted.action(*inputs) - own_next, own_next - teacher.action(*inputs), per_newton
    finally:
        env.close()


def test_the_teachers_integrators_follow_an_executed_deviation(wipe_library):
    """Back-calculation: executing the teacher's action plus a deviation along what an integral acts through (the
    pressing hand's force direction, the free hand's palm-position integral) makes the teacher's next action, at
    the same state, continue from the executed one (compared with a copy that followed its own action)."""
    def along_the_integrals(teacher) -> np.ndarray:
        deviation = np.zeros((1, 29))
        direction = teacher._force_direction[0, 1]
        deviation[0, ARM_JOINTS["right"]] = 0.02 * direction / np.linalg.norm(direction)
        # only along the axes where the free palm's integral is off its limit: where it saturates (the free palm
        # lags its target in x), the copy that did not deviate keeps clipping the next step's error and the other not
        limit = teacher.gains.position_integral_limit_m / teacher.gains.position_integral_per_s
        free = np.abs(teacher._position_integral[0, 0]) < 0.99 * limit
        assert free.sum() >= 2
        deviation[0, ARM_JOINTS["left"]] = teacher._integral_map[0, 0] @ (free * np.array([0.002, -0.001, 0.001]))
        return deviation

    deviation, shift, *_ = _wiping_teacher_after(wipe_library, along_the_integrals)
    np.testing.assert_allclose(shift, deviation, atol=1e-9)


def test_a_followed_label_corrects_by_the_force_loops_proportional_term(wipe_library):
    """Following its own action, the teacher's force integral takes over the proportional term's push: its next
    label at the same state presses by ``force`` x the last force error more than the teacher that did not follow
    (whose proportional term is recomputed from scratch), so a label corrects a student's executed push by the
    whole force loop, not by one step's integral increment; the free hand's label is unchanged."""
    captured = {}

    def nothing(teacher) -> np.ndarray:
        captured["error"] = teacher._force_error[0, 1]
        return np.zeros((1, 29))

    _, _, handover, per_newton = _wiping_teacher_after(wipe_library, nothing, pressing_steps=200)
    assert abs(captured["error"]) > 0.05  # the pressing hand is off its target force
    np.testing.assert_allclose(handover[0, ARM_JOINTS["right"]], TeacherGains().force * captured["error"] * per_newton,
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(handover[0, ARM_JOINTS["left"]], 0.0, atol=1e-12)


def test_the_teacher_carries_an_arm_posture_no_integral_absorbs_and_not_the_legs(wipe_library):
    """A deviation of the free arm's posture orthogonal to its palm-position integral, and of a leg, are not
    absorbed by any integral: the arm's is carried into the next action, faded by one control step of
    ``carry_time_constant_s``; the leg's is not (the stance follows the TO)."""
    def about_the_palm_task(teacher) -> np.ndarray:
        deviation = np.zeros((1, 29))
        integral_map = teacher._integral_map[0, 0]
        null = np.linalg.svd(integral_map.T)[2][-1]  # orthogonal to what the position integral moves
        deviation[0, ARM_JOINTS["left"]] = 0.03 * null
        deviation[0, 0] = 0.05  # left hip pitch
        return deviation

    deviation, shift, *_ = _wiping_teacher_after(wipe_library, about_the_palm_task)
    fade = np.exp(-CONTROL_DT_S / TeacherGains().carry_time_constant_s)
    np.testing.assert_allclose(shift[0, ARM_JOINTS["left"]], fade * deviation[0, ARM_JOINTS["left"]], atol=1e-9)
    assert abs(shift[0, 0]) < 1e-12


def test_the_teacher_follows_the_commands_as_the_actor_reads_them(wipe_library):
    """With the references' noise on (the paper's stand-in for command errors; one offset per episode), the teacher
    tracks the noisy end-effector and force commands the actor observes, not the clean ones: its action equals the same
    teacher's on the next reference shifted by the observed offsets (end effectors rotated from the base frame
    into the world), and differs from its action on the clean reference."""
    config = ControlEnvConfig(randomization=EVALUATION_RANDOMIZATION.model_copy(
        update={"ref_ee_pos_std_m": 0.02, "ref_contact_force_std_n": 2.0}))
    env = ForceTrackingEnv("wipe", wipe_library, Variant.FCT, 1, config, seed=0, trajectories=np.array([0]))
    try:
        for _ in range(env.max_episode_length):
            if env.current_references().hand_in_contact[0, 1]:
                break
            obs, *_ = env.step(torch.from_numpy(env.teacher_action()).float())
        columns = actor_columns(Variant.FCT)
        s, now = env.sim.sense(), env.current_references()
        seen_ee = obs["policy"][0, columns["ref_ee_pos"]].double().numpy().reshape(4, 3)
        seen_force = obs["policy"][0, columns["ref_contact_force"]].double().numpy()
        clean_ee = in_base_frame(now.ee_pos, s.base_pos, s.base_quat).reshape(4, 3)
        rotation = quat_to_matrix(s.base_quat)[0]
        nxt = env.library.sample(env._trajectory, env._t + CONTROL_DT_S)
        followed = dataclasses.replace(nxt, ee_pos=nxt.ee_pos + (rotation @ (seen_ee - clean_ee).T).T[None],
                                       contact_force_n=np.maximum(nxt.contact_force_n + seen_force
                                                                  - now.contact_force_n, 0.0))
        qpos = env.sim.qpos()
        inputs = (qpos[:, :N_ROBOT_QPOS], env._palm_force)
        expected, clean = (copy.deepcopy(env.teacher).action(*inputs, ref, qpos[:, N_ROBOT_QPOS:])
                           for ref in (followed, nxt))
        label = env.teacher_action()
    finally:
        env.close()
    np.testing.assert_allclose(label, (expected - env.sim.default_joint_pos) / env.cfg.action_scale, atol=1e-4)
    assert np.abs(expected - clean).max() > 1e-3
