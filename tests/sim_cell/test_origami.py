"""The origami gripper's pseudo-rigid-body chain, in real PyBullet physics."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.motion import JointMove, MotionLimits, Setpoint
from sim_cell._pybullet import pb
from sim_cell.grippers.origami import padded_inertia
from sim_cell.interface import ArmSetpoint, Command
from sim_cell.world import CellConfig, SimCell


def _hold(cell: SimCell, pressure_pa: float, seconds: float) -> list[float]:
    forces = []
    for _ in range(int(seconds / cell.control_dt_s)):
        cell.act(Command(None, pressure_pa))
        cell.step()
        forces.append(cell.observe(False, False).load_cell_force_n)
    return forces


@pytest.mark.parametrize("gripper", ["origami3", "origami2"])
def test_free_fingers_settle_on_rest_angles(gripper: str) -> None:
    # The object is far from the gripper: nothing touches the fingers.
    with SimCell(CellConfig(gripper=gripper, object_xy_m=(0.75, -0.4))) as cell:
        model = cell.gripper_model
        for pressure in (0.0, 20e3, 40e3, 60e3, 80e3):
            _hold(cell, pressure, 1.0)
            q = cell.observe(False, False).finger_q
            phi = model.rest_angles(cell.pressure_pa)
            assert np.abs(q - phi).max() < 0.03, (pressure, q, phi)


def test_rest_angles_deploy_then_bend() -> None:
    with SimCell(CellConfig()) as cell:
        model = cell.gripper_model
        folded, deployed, bent = (model.rest_angles(p) for p in (0.0, 0.3 * 80e3, 80e3))
        assert np.ptp(folded[0]) > 0.5  # zig-zag: joints folded in alternate directions
        assert np.abs(deployed[0]).max() < np.abs(folded[0]).max()  # unfolding lengthens the finger
        assert (bent[0] > 0.3).all()  # then every joint bends inwards


@pytest.mark.parametrize("gripper", ["origami3", "origami2"])
def test_padded_chain_meets_the_explicit_stability_bound(gripper: str) -> None:
    """h^2 lambda_max(M^-1 K) + 2 h lambda_max(M^-1 C) < 4 with PyBullet's own mass matrix."""
    with SimCell(CellConfig(gripper=gripper)) as cell:
        d = cell.gripper_model.design
        obs = cell.observe(False, False)
        q = np.concatenate([obs.arm_q, obs.finger_q.ravel()]).tolist()
        mass = np.array(pb.calculateMassMatrix(cell._robot, q, physicsClientId=cell._client))
        h = 1.0 / cell.config.physics_hz
        k_max = d.k0_nm_per_rad * (1 + d.kp) * (1 + d.k_theta * d.max_deflection_rad**2)
        n = d.joints
        for f in range(2):
            idx = slice(7 + f * n, 7 + (f + 1) * n)
            m_inv = np.linalg.inv(mass[idx, idx])
            lam_k = np.linalg.eigvals(m_inv * k_max).real.max()
            lam_c = np.linalg.eigvals(m_inv * d.damping_nms).real.max()
            assert h * h * lam_k + 2 * h * lam_c < 4.0
        assert padded_inertia(d) > 10 * d.link_mass_kg * d.link_length_m**2 / 12  # the pad is real


def _move_to_grasp(cell: SimCell) -> None:
    from controllers.grasp import top_down

    target = top_down(np.array(cell.object.start_pose.position), cell.object.grip_yaw_rad)
    obs = cell.observe(False, False)
    start = Setpoint(obs.arm_q, np.zeros(7), np.zeros(7))
    move = JointMove(start, cell.inverse_kinematics(target, obs.arm_q), MotionLimits(), cell.control_dt_s)
    while not move.finished:
        s = move.update()
        cell.act(Command(ArmSetpoint(s.q, s.qd), 0.0))
        cell.step()
    _hold(cell, 0.0, 0.5)


def test_steady_grip_force_rises_monotonically_with_pressure() -> None:
    with SimCell(CellConfig(object="test-flat-20")) as cell:
        _move_to_grasp(cell)
        steady = []
        for pressure in (50e3, 56e3, 62e3, 68e3, 74e3, 80e3):
            forces = _hold(cell, pressure, 1.5)
            steady.append(float(np.mean(forces[-20:])))
        assert steady[0] > 0.05, steady  # in contact over the whole range
        assert all(b > a for a, b in zip(steady, steady[1:])), steady


def test_same_seed_same_world() -> None:
    def run() -> tuple[float, tuple]:
        with SimCell(CellConfig(seed=3)) as cell:
            forces = _hold(cell, 40e3, 0.5)
            return float(np.sum(forces)), cell.object.start_pose.position

    assert run() == run()


@pytest.mark.parametrize("gripper", ["origami3", "origami2"])
def test_the_spec_names_the_markers_colours_as_drawn_and_far_enough_apart_to_tell(gripper: str) -> None:
    # Perception looks for each marker by the colour the spec gives it (perception/force/keypoints.py): it must be the
    # colour the cell draws, in the keypoints' order, and no two markers within the match's chromaticity tolerance.
    from perception.force.keypoints import MARKER_CHROMA

    with SimCell(CellConfig(gripper=gripper)) as cell:
        drawn = cell.gripper_model.marker_colors().reshape(-1, 3)
        spec = cell.gripper
    assert np.array_equal(np.array(spec.marker_rgb), drawn)
    assert len(spec.marker_rgb) == sum(len(f) for f in spec.chain.markers)
    chroma = drawn / drawn.sum(axis=1, keepdims=True)
    apart = np.linalg.norm(chroma[:, None] - chroma[None], axis=2) + np.eye(len(chroma)) * 9
    assert apart.min() > 1.4 * MARKER_CHROMA
