"""Inverse dynamics against analytic answers, conservation laws and a per-frame reference."""
import numpy as np
import pytest

from assimilate.engine.body import GRAVITY
from assimilate.engine.contact import ContactModel
from assimilate.engine.costs import transition_costs
from assimilate.engine.dynamics import inverse_dynamics
from assimilate.engine.kinematics import FIELDS, kinematics
from assimilate.engine.motion import Motion

from synthetic import body, smooth_random, still, with_rotation

G = 9.81
NO_GROUND = ContactModel(floor=-100.0)


def test_horizontal_arm_held_still_needs_m_g_r_at_the_shoulder():
    b = body()
    arm = [b.segment_names.index(n) for n in ("upperarm_l", "forearm_l", "hand_l")]
    # The left arm hangs along -Z; turning it -90 degrees about Y points it along +X (sideways).
    motion = with_rotation(still(b), arm[0], (0.0, -np.pi / 2, 0.0))
    dyn = inverse_dynamics(b, motion, ContactModel())
    # Lever arm of each arm segment's centre of mass from the shoulder, along the straight arm.
    along = np.cumsum([0.0] + [b.length[i] for i in arm[:-1]])
    lever = along + np.array([np.linalg.norm(b.com[i]) for i in arm])
    expected = G * float(np.dot(b.mass[arm], lever))
    torque = dyn.joint_torque[5, arm[0]]
    assert torque[1] == pytest.approx(-expected, rel=1e-9)  # a moment about -Y lifts +X
    assert abs(torque[0]) < 1e-9 and abs(torque[2]) < 1e-9
    assert expected > 5.0  # about 10 N m: the check is not vacuous


def test_standing_still_ground_reaction_equals_weight():
    b = body()
    dyn = inverse_dynamics(b, still(b), ContactModel())
    total = dyn.contact_force.sum(axis=-2)
    weight = b.total_mass * G
    np.testing.assert_allclose(total[:, 2], weight, rtol=0.01)
    assert np.abs(total[:, :2]).max() < 1e-6
    assert np.abs(dyn.residual_force).max() < 1e-6 * weight
    assert dyn.planted.all()


def test_free_flight_gets_no_contact_and_momentum_changes_by_gravity_alone():
    b = body()
    states, dt = 40, 1 / 30
    t = np.arange(states) * dt
    root = np.array([0.0, 0.0, 3.0]) + np.outer(t, [0.5, 1.0, 2.0]) + 0.5 * np.outer(t ** 2, GRAVITY)
    motion = Motion(dt, root, still(b, states).rotation)
    dyn = inverse_dynamics(b, motion, ContactModel())
    assert not dyn.planted.any()
    assert np.abs(dyn.contact_force).max() == 0.0
    momentum = (b.mass[:, None] * dyn.kinematics.com_velocity).sum(axis=-2)
    rate = np.diff(momentum, axis=0) / dt
    np.testing.assert_allclose(rate, np.broadcast_to(b.total_mass * GRAVITY, rate.shape), atol=1e-6)
    assert np.abs(dyn.residual_force).max() < 1e-6


def test_momentum_balance_on_a_random_motion_with_ground_contact():
    b = body()
    motion = smooth_random(b, states=120, seed=3, amplitude=0.3)
    dyn = inverse_dynamics(b, motion)  # contact model fitted to the motion
    assert dyn.planted.any() and not dyn.planted.all()
    com = (b.mass[:, None] * dyn.kinematics.com_position).sum(axis=-2) / b.total_mass
    dP = b.total_mass * (com[2:] - 2 * com[1:-1] + com[:-2]) / motion.dt ** 2
    external = dyn.contact_force.sum(axis=-2) + dyn.residual_force + b.total_mass * GRAVITY
    np.testing.assert_allclose(external[1:-1], dP, atol=1e-6 * b.total_mass * G)


def test_joint_and_external_power_match_the_change_of_mechanical_energy():
    b = body()
    motion = smooth_random(b, states=300, dt=1 / 120, seed=5, amplitude=0.5)
    dyn = inverse_dynamics(b, motion)
    kin = dyn.kinematics
    omega = kin.angular_velocity
    # Energy: translational + rotational kinetic + potential, per state.
    inertia_world = np.einsum("tbij,bjk,tblk->tbil", kin.rotation, b.inertia, kin.rotation)
    kinetic = 0.5 * (b.mass * np.sum(kin.com_velocity ** 2, -1)).sum(-1) \
        + 0.5 * np.einsum("tbi,tbij,tbj->t", omega, inertia_world, omega)
    potential = (b.mass * G * kin.com_position[..., 2]).sum(-1)
    energy = kinetic + potential
    dE = np.gradient(energy, motion.dt)
    parent_omega = np.where((b.parents < 0)[:, None], 0.0, omega[:, np.maximum(b.parents, 0)])
    joint_velocity = np.gradient(kin.position, motion.dt, axis=0)
    power = np.sum(dyn.joint_torque * (omega - parent_omega), axis=(-1, -2)) \
        + np.sum(dyn.residual_force * joint_velocity[:, 0], -1)
    point_velocity = joint_velocity + np.cross(omega, dyn.contact_point - kin.position)
    power += np.sum(dyn.contact_force * point_velocity, axis=(-1, -2))
    inner = slice(5, -5)
    error = np.sqrt(np.mean((power[inner] - dE[inner]) ** 2)) / np.sqrt(np.mean(dE[inner] ** 2))
    # Discretisation tolerance: central differences at 120 Hz on motion up to 1.5 Hz.
    assert error < 0.02, error


def _per_frame_reference(b, kin, contact_force, contact_point):
    """Classical recursive Newton-Euler, one frame and one segment at a time (children first)."""
    T, B = kin.position.shape[:2]
    force = np.zeros((T, B, 3))
    torque = np.zeros((T, B, 3))
    for t in range(T):
        for s in range(B - 1, -1, -1):
            R = kin.rotation[t, s]
            I = R @ b.inertia[s] @ R.T
            w, a = kin.angular_velocity[t, s], kin.angular_acceleration[t, s]
            F = b.mass[s] * (kin.com_acceleration[t, s] - GRAVITY)
            N = I @ a + np.cross(w, I @ w)
            f = F - contact_force[t, s]
            n = N + np.cross(kin.com_position[t, s] - kin.position[t, s], F) \
                - np.cross(contact_point[t, s] - kin.position[t, s], contact_force[t, s])
            for c in np.flatnonzero(b.parents == s):
                f = f + force[t, c]
                n = n + torque[t, c] + np.cross(kin.position[t, c] - kin.position[t, s], force[t, c])
            force[t, s], torque[t, s] = f, n
    return force, torque


def test_vectorised_dynamics_equal_a_per_frame_reference():
    b = body()
    motion = smooth_random(b, states=25, seed=11, amplitude=0.6)
    dyn = inverse_dynamics(b, motion)
    force, torque = _per_frame_reference(b, dyn.kinematics, dyn.contact_force, dyn.contact_point)
    np.testing.assert_allclose(dyn.joint_force, force, atol=1e-8)
    np.testing.assert_allclose(dyn.joint_torque, torque, atol=1e-8)


def test_forward_kinematics_equal_a_per_frame_chain():
    b = body()
    motion = smooth_random(b, states=7, seed=2)
    kin = kinematics(b, motion)
    from assimilate.engine.rotations import quat_to_matrix
    for t in range(7):
        rot = [None] * b.segment_count
        pos = [None] * b.segment_count
        for s, p in enumerate(b.parents):
            local = b.rest_rotation[s] @ quat_to_matrix(motion.rotation[t, s])
            rot[s] = local if p < 0 else rot[p] @ local
            pos[s] = motion.root_position[t] if p < 0 else pos[p] + rot[p] @ b.joint_offset[s]
        np.testing.assert_allclose(kin.rotation[t], np.array(rot), atol=1e-12)
        np.testing.assert_allclose(kin.position[t], np.array(pos), atol=1e-12)


def test_a_batch_of_motions_equals_each_motion_alone():
    b = body()
    batch = smooth_random(b, states=20, seed=4, batch=(3,))
    model = ContactModel()
    together = transition_costs(inverse_dynamics(b, batch, model))
    for n in range(3):
        alone = transition_costs(inverse_dynamics(b, Motion(batch.dt, batch.root_position[n], batch.rotation[n]),
                                                  model))
        np.testing.assert_allclose(together.g_tau[n], alone.g_tau, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(together.g_phi[n], alone.g_phi, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(together.h_N[n], alone.h_N, rtol=1e-10, atol=1e-9)


def test_kinematics_not_kept_by_inverse_dynamics_are_computed_on_demand_equal_to_the_eager_ones():
    b = body()
    motion = smooth_random(b, states=1100, seed=5, batch=(2,))  # longer than a chunk: windows are stitched
    eager = kinematics(b, motion)
    lazy = inverse_dynamics(b, motion, ContactModel()).kinematics
    assert "rotation" not in lazy._fields  # inverse dynamics keeps only what the contacts and costs read
    for name in FIELDS:
        value = getattr(lazy, name)
        assert value.shape == getattr(eager, name).shape, name
        np.testing.assert_array_equal(value, getattr(eager, name), err_msg=name)
    assert eager.rotation.shape == (2, 1100, b.segment_count, 3, 3)
    assert eager.root_velocity.shape == (2, 1100, 3) and eager.joint_step.shape == (2, 1099, b.segment_count, 3)
    root = eager.position[..., 0, :]  # state velocities: the mean of the neighbouring half steps
    np.testing.assert_allclose(eager.root_velocity[:, 1:-1], (root[:, 2:] - root[:, :-2]) / (2 * motion.dt),
                               rtol=1e-9, atol=1e-12)


def test_given_contacts_replace_the_detected_ones():
    b = body()
    motion = smooth_random(b, states=30, seed=6)
    detected = inverse_dynamics(b, motion, ContactModel())
    assert detected.planted.any()  # the random motion stands on the floor part of the time
    again = inverse_dynamics(b, motion, ContactModel(), planted=detected.planted)
    np.testing.assert_array_equal(again.joint_torque, detected.joint_torque)
    airborne = inverse_dynamics(b, motion, ContactModel(), planted=np.zeros((30, 2, 3), bool))
    assert not airborne.contact_force.any() and not airborne.planted.any()
    # with no contact the residual at the root carries everything the ground carried before
    np.testing.assert_allclose(airborne.residual_force, detected.residual_force + detected.contact_force.sum(-2),
                               atol=1e-9)


def test_costs_follow_the_paper_equations():
    b = body()
    motion = smooth_random(b, states=30, seed=8)
    dyn = inverse_dynamics(b, motion, NO_GROUND)
    costs = transition_costs(dyn)
    kin = dyn.kinematics
    t, s = 10, b.segment_names.index("thigh_l")
    step = kin.joint_step[t, s]
    move = kin.position[t + 1, s] - kin.position[t, s]
    tau_power = [dyn.joint_torque[k, s] @ step / motion.dt for k in (t, t + 1)]
    phi_power = [dyn.joint_force[k, s] @ move / motion.dt for k in (t, t + 1)]
    assert costs.g_tau[t, s] == pytest.approx(0.5 * (tau_power[0] ** 2 + tau_power[1] ** 2))
    assert costs.g_phi[t, s] == pytest.approx(0.5 * (phi_power[0] ** 2 + phi_power[1] ** 2))
    assert costs.g[t] == pytest.approx(costs.g_tau[t].sum() + costs.g_phi[t].sum())
    # A leaf segment with no ground contact carries only itself: there h equals g exactly.
    hand = b.segment_names.index("hand_l")
    np.testing.assert_allclose(costs.h_N[:, hand], costs.g_tau[:, hand], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(costs.h_F[:, hand], costs.g_phi[:, hand], rtol=1e-9, atol=1e-12)
    # The thigh carries the leg below it: there g exceeds h on average.
    assert costs.g_phi[:, s].mean() > costs.h_F[:, s].mean()


def test_still_motion_costs_nothing():
    b = body()
    costs = transition_costs(inverse_dynamics(b, still(b), ContactModel()))
    assert np.abs(costs.g).max() < 1e-12 and np.abs(costs.h).max() < 1e-12


def test_percentiles_by_group_equal_numpys():
    from assimilate.engine.contact import _percentile_by_group
    rng = np.random.default_rng(0)
    for n in (0, 1, 2, 7, 50):
        values, group = rng.normal(size=n), rng.integers(0, 6, size=n)
        expected = [np.percentile(values[group == k], 10) if (group == k).any() else 0.0 for k in range(6)]
        np.testing.assert_array_equal(_percentile_by_group(values, group, 6, 10.0), expected)
