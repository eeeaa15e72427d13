"""Finger joint angles from the wrist image: the design chain against the real cell, the fit, the pipeline."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from perception.force.joint_angles import JointAngleEstimator, palm_from_tcp
from perception.force.keypoints import project, quat_matrix
from perception.force.observer import ContactConfig, ContactDetector, ForcePipeline
from perception.force.origripnet import OriGripNetSource
from perception.force.sources import ForceSource, OracleForceSource
from sim_cell.interface import Observation
from sim_cell.world import SimCell


def _true_keypoints(obs: Observation) -> np.ndarray:
    """The cell's true markers in the wrist image, as the joint network gives them: (K, 2) fractions."""
    h, w = obs.wrist.rgb.shape[:2]
    return project(obs.markers_m, obs.wrist).reshape(-1, 2) / (w, h)


def _frames(run: list[Observation]) -> list[Observation]:
    return [obs for obs in run if obs.wrist is not None]


def test_the_grip_deflects_the_fingers(grip: tuple[SimCell, list[Observation], list[float]]) -> None:
    cell, run, _ = grip
    assert run[-1].load_cell_force_n > 0.5  # the fixture really grips: the fits below see held fingers
    phi = cell.gripper_model.rest_angles(cell.pressure_pa)
    assert np.mean(phi - run[-1].finger_q) > 0.05


def test_chain_forward_kinematics_matches_the_cells_markers(grip: tuple[SimCell, list[Observation], list[float]]) -> None:
    cell, run, _ = grip
    fit = JointAngleEstimator(cell.gripper)
    for obs in _frames(run)[::10]:  # open, deploying, bending, holding
        palm = obs.frames["gripper/palm"]
        world = fit.kinematics.forward(obs.finger_q) @ quat_matrix(palm.orientation).T + palm.position
        assert np.abs(world - obs.markers_m).max() < 0.5e-3
        from_tcp = palm_from_tcp(obs.tcp_pose, fit.chain)  # the pose the fit falls back on without frames
        assert np.abs(np.subtract(from_tcp.position, palm.position)).max() < 0.5e-3


def test_fit_on_the_true_markers_recovers_the_true_angles(grip: tuple[SimCell, list[Observation], list[float]]) -> None:
    cell, run, _ = grip
    fit = JointAngleEstimator(cell.gripper)
    previous = None
    for obs in _frames(run):
        palm = obs.frames["gripper/palm"]
        q, residual = fit.estimate(_true_keypoints(obs), obs.wrist, palm, previous)  # warm, as the pipeline runs
        assert np.abs(q - obs.finger_q).max() < 0.01 and residual < 0.1
        previous = q
    for obs in _frames(run)[::15]:
        q, _ = fit.estimate(_true_keypoints(obs), obs.wrist, obs.frames["gripper/palm"], None)  # cold: from rest
        assert np.abs(q - obs.finger_q).max() < 0.01


def test_one_misplaced_keypoint_leaves_the_other_finger_alone(grip: tuple[SimCell, list[Observation], list[float]]) -> None:
    cell, run, _ = grip
    fit = JointAngleEstimator(cell.gripper)
    obs = _frames(run)[-1]
    keypoints = _true_keypoints(obs)
    keypoints[2] += 15.0 / 128  # finger 0's second joint marker, 15 px off
    q, residual = fit.estimate(keypoints, obs.wrist, obs.frames["gripper/palm"], None)
    assert np.abs(q[1] - obs.finger_q[1]).max() < 0.01
    assert residual > 3.0  # the fit shows it cannot place that marker


def _sources(name: str, gripper: str) -> tuple[ForceSource, ForceSource]:
    return (OriGripNetSource(gripper), OriGripNetSource(gripper)) if name == "origripnet" else \
        (OracleForceSource(), OracleForceSource())


@pytest.mark.parametrize("source", ["origripnet", "oracle"])
def test_pipeline_never_reads_the_cells_joint_angles(grip: tuple[SimCell, list[Observation], list[float]],
                                                     source: str) -> None:
    cell, run, commands = grip
    told, blind = (ForcePipeline(s, cell.gripper, cell.control_dt_s) for s in _sources(source, cell.gripper.name))
    fitted, truth = [], []
    for obs, command in zip(run, commands):
        a = told.update(obs, command)
        b = blind.update(replace(obs, finger_q=np.zeros_like(obs.finger_q), markers_m=None), command)  # no truth
        assert (a.value_n, a.variance_n2, a.contact, a.stamp_s, a.slip, a.fault) == \
               (b.value_n, b.variance_n2, b.contact, b.stamp_s, b.slip, b.fault)
        np.testing.assert_array_equal(told.finger_q, blind.finger_q)
        if obs.wrist is not None and blind.finger_q is not None:
            fitted.append(blind.finger_q)
            truth.append(obs.finger_q)
    assert a.contact  # the held object is found
    if source == "oracle":  # no keypoints: the joint angles stay unknown, contact is the load cell's force
        assert blind.finger_q is None and not fitted
        return
    error = np.array(fitted) - np.array(truth)
    assert np.sqrt(np.mean(error**2)) < 0.08  # the shipped joint network through the fit (measured 0.056 rad)


def test_unknown_joint_angles_leave_contact_to_the_force() -> None:
    c = ContactDetector(ContactConfig())
    assert not c.update(0.07, None)
    assert c.update(0.09, None)  # above force_on_n: no deflection needed
    assert c.update(0.05, None)  # hysteresis: on until below force_off_n
    assert not c.update(0.03, None)


def test_the_pipeline_tells_a_held_objects_sink_and_none_through_a_fault(
        grip: tuple[SimCell, list[Observation], list[float]]) -> None:
    """The default cell's object gripped and held still: no sink told before the grip, under a millimetre of one while
    held, and none while the camera's frames are missing (the object may sink unseen there)."""
    cell, run, commands = grip
    pipe = ForcePipeline(OriGripNetSource(cell.gripper.name), cell.gripper, cell.control_dt_s)
    told = [pipe.update(obs, command).sunk_m for obs, command in zip(run, commands)]
    assert told[0] is None
    held = [s for s in told[-60:] if s is not None]
    assert len(held) == 60, "no sink told in the held grip's last second"
    assert max(abs(s) for s in held) < 1e-3
    last, dt = run[-1], cell.control_dt_s
    blind = [pipe.update(replace(last, stamp_s=last.stamp_s + (k + 1) * dt, wrist=None), commands[-1])
             for k in range(30)]  # half a second without a frame
    assert blind[-1].fault is not None and blind[-1].sunk_m is None


def test_a_sink_moves_down_the_image_by_the_focal_length_over_the_depth() -> None:
    """A camera looking level along world +x at a point 0.2 m ahead: a sink of 1 m moves it f / 0.2 px down the image;
    a camera looking straight down sees no move down its image (the point moves along the view)."""
    from perception.force.keypoints import sink_rate_px_m
    from sim_cell.interface import CameraFrame, Pose

    f = 110.0
    k = np.array([[f, 0.0, 64.0], [0.0, f, 64.0], [0.0, 0.0, 1.0]])
    level = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # columns: x (world -y), y (world -z), z (+x)
    down = (1.0, 0.0, 0.0, 0.0)  # half a turn about x: z along world -z
    assert quat_matrix(down)[:, 2] == pytest.approx([0.0, 0.0, -1.0])
    frames = [CameraFrame(np.zeros((128, 128, 3), np.uint8), None, 0.0, Pose((0.0, 0.0, 0.5), q), k)
              for q in (_quat(level), down)]
    assert sink_rate_px_m(frames[0], np.array([0.2, 0.0, 0.5])) == pytest.approx(f / 0.2, rel=1e-2)
    assert sink_rate_px_m(frames[1], np.array([0.0, 0.0, 0.3])) == pytest.approx(0.0, abs=1e-6)
    assert sink_rate_px_m(frames[0], np.array([-0.2, 0.0, 0.5])) == 0.0  # behind the camera: not seen at all


def _quat(m: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a proper rotation matrix whose trace is above -1."""
    w = np.sqrt(1.0 + np.trace(m)) / 2.0
    return ((m[2, 1] - m[1, 2]) / (4 * w), (m[0, 2] - m[2, 0]) / (4 * w), (m[1, 0] - m[0, 1]) / (4 * w), w)
