"""The task-space impedance controller against its formula, written out independently."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest
from scipy.spatial.transform import Rotation

from contactbench.envs.sim.bullet import PybulletWorld as World
from contactbench.envs.sim.panda import EE_LINK, HOME_Q, TORQUE_LIMITS, Panda


def exact_torque(robot: Panda, q_model: np.ndarray) -> np.ndarray:
    """tau - g = J^T (K e + D (v_d - J qd)) + N^T (k_n (q_0 - q) - d_n qd), clipped.

    J, Lambda and N at ``q_model`` (the control step's start), e, q and qd now.
    """
    q, qd = robot.joint_state()
    zero = [0.0] * 9
    lin, ang = pb.calculateJacobian(robot.body, EE_LINK, [0, 0, 0], q_model.tolist(), zero,
                                    zero, physicsClientId=robot.world.client)
    jac = np.vstack((np.asarray(lin)[:, :7], np.asarray(ang)[:, :7]))
    mass = np.asarray(pb.calculateMassMatrix(robot.body, q_model.tolist(),
                                             physicsClientId=robot.world.client))[:7, :7]
    minv = np.linalg.inv(mass)
    lam = np.linalg.inv(jac @ minv @ jac.T + 1e-6 * np.eye(6))
    k = robot.stiffness
    d = 2 * robot.gains.damping_ratio * np.sqrt(k * np.clip(np.diag(lam), 1e-4, None))
    ee = robot.ee_pose()
    target_rot = Rotation.from_quat(robot._target_quat)
    rot_err = (target_rot * Rotation.from_quat(ee[3:]).inv()).as_rotvec()
    e = np.r_[robot._target_pos - ee[:3], rot_err]
    null_t = np.eye(7) - jac.T @ lam @ jac @ minv
    g = robot.gains
    tau = (jac.T @ (k * e + d * (robot._target_twist - jac @ qd[:7]))
           + null_t @ (g.null_stiffness * (robot.posture - q[:7]) - g.null_damping * qd[:7]))
    return np.clip(tau, -TORQUE_LIMITS, TORQUE_LIMITS)


@pytest.fixture()
def robot():
    world = World()
    r = Panda(world)
    r.reset(np.asarray(HOME_Q), 0.04)
    yield r
    world.close()


def test_torque_matches_the_formula_every_physics_step(robot):
    ee = robot.ee_pose()
    target = ee.copy()
    target[:3] += [0.004, -0.003, 0.002]
    target[3:] = (Rotation.from_rotvec([0.01, -0.02, 0.005]) * Rotation.from_quat(ee[3:])).as_quat()
    robot.set_target(target, np.array([0.01, 0.0, -0.02, 0.0, 0.05, 0.0]))
    for _ in range(3):  # a moving arm, so qd and the linearisation matter
        robot.update_model()
        for _ in range(robot.world.physics.substeps):
            robot.apply_torques()
            robot.world.step()
    robot.update_model()
    q_model, _ = robot.joint_state()
    for _ in range(robot.world.physics.substeps):
        want = exact_torque(robot, q_model)
        got = robot.apply_torques()
        # Rotation error: the controller's 2 sign(w) vec(q_t q^-1) vs the
        # rotation vector, equal to second order in the (small) angle. J and
        # Lambda are the control step's (refreshed once per step).
        assert np.allclose(got, want, rtol=1e-3, atol=1e-3)
        robot.world.step()
