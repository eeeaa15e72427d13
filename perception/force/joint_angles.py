"""Finger joint angles from the joint network's keypoints: the gripper's kinematic chain fitted to the image.

A fluidic origami finger has no joint encoders. Its joint angles come from the wrist image: the joint
network finds each marker (K keypoints, finger-major, each joint's marker then the tip), and a damped
Gauss-Newton fit finds the angles q (fingers, joints) whose markers, through the chain's forward kinematics,
the palm pose (from the arm's encoders) and the wrist camera's pose and intrinsics, project onto them:

    q -> FK (palm frame) -> palm pose (world) -> camera pose, intrinsics (pixels) <- keypoints (fractions * size)

The fingers do not share joints, so the normal equations are solved per finger (batched). A Huber weight
per marker keeps one misplaced keypoint from dragging the whole finger.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perception.force.keypoints import quat_matrix
from sim_cell.interface import CameraFrame, FingerChain, GripperSpec, Observation, Pose


@dataclass(frozen=True)
class JointFitConfig:
    """The least-squares fit of the joint angles to the keypoints."""

    iterations: int = 8  # Gauss-Newton steps at most per frame
    tolerance_rad: float = 1e-5  # stop once no joint moves more than this in a step (rad)
    damping: float = 1e-3  # Levenberg damping, relative to the normal matrix's diagonal
    huber_px: float = 2.0  # markers farther off than this (px) weigh less (Huber): a misplaced keypoint
    max_step_rad: float = 0.3  # no joint moves more than this in one step (rad): keeps a far start stable


def _skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices of vectors (..., 3) -> (..., 3, 3)."""
    z = np.zeros(v.shape[:-1])
    return np.stack([
        np.stack([z, -v[..., 2], v[..., 1]], -1),
        np.stack([v[..., 2], z, -v[..., 0]], -1),
        np.stack([-v[..., 1], v[..., 0], z], -1),
    ], -2)


def palm_from_tcp(tcp: Pose, chain: FingerChain) -> Pose:
    """The palm's world pose from the TCP's (arm forward kinematics): the TCP is fixed in the palm frame."""
    rot = quat_matrix(tcp.orientation)
    position = np.asarray(tcp.position, float) - rot @ np.asarray(chain.tcp_m, float)
    return Pose(tuple(float(v) for v in position), tcp.orientation)


def measured_palm(obs: Observation, chain: FingerChain) -> Pose:
    """The palm pose the arm's encoders give: the named frame when observed, else from the TCP pose."""
    if obs.frames is not None and "gripper/palm" in obs.frames:
        return obs.frames["gripper/palm"]
    return palm_from_tcp(obs.tcp_pose, chain)


class FingerKinematics:
    """Forward kinematics of a `FingerChain` as arrays built once: markers and their Jacobians from q."""

    def __init__(self, chain: FingerChain) -> None:
        self.fingers = len(chain.base)
        self.joints = len(chain.axes[0])
        self.markers = len(chain.markers[0])
        self._base_rot = np.stack([quat_matrix(b.orientation) for b in chain.base])  # (F, 3, 3)
        self._base_pos = np.array([b.position for b in chain.base], float)  # (F, 3)
        axes = np.array(chain.axes, float)
        self._axes = axes / np.linalg.norm(axes, axis=-1, keepdims=True)  # (F, J, 3)
        self._k = _skew(self._axes)  # (F, J, 3, 3)
        self._k2 = self._k @ self._k
        self._eye = np.eye(3)
        self._lengths = np.array(chain.link_lengths_m, float)  # (F, J)
        self._link = np.array([[link for link, _ in finger] for finger in chain.markers], int)  # (F, M)
        self._offset = np.array([[off for _, off in finger] for finger in chain.markers], float)  # (F, M, 3)
        self._finger_index = np.arange(self.fingers)[:, None].repeat(self.markers, 1)  # (F, M)
        # marker m of finger f moves with joint n when it rides on link n or beyond
        self.moves = self._link[:, :, None] >= np.arange(self.joints)[None, None, :]  # (F, M, J)

    def links(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every link's frame in the palm frame: rotations (F, J, 3, 3) and joint positions (F, J, 3) (m)."""
        s, c = np.sin(q)[..., None, None], np.cos(q)[..., None, None]
        turn = self._eye + s * self._k + (1.0 - c) * self._k2  # Rodrigues, each joint in its parent (F, J, 3, 3)
        rots = np.empty_like(turn)
        rot = self._base_rot
        for n in range(self.joints):
            rot = rots[:, n] = rot @ turn[:, n]
        reach = rots[..., 2] * self._lengths[..., None]  # each link from its joint to the next (F, J, 3)
        poss = self._base_pos[:, None, :] + np.cumsum(reach, axis=1) - reach
        return rots, poss

    def forward(self, q: np.ndarray) -> np.ndarray:
        """Marker positions (F, M, 3) in the palm frame (m) for joint angles q (F, J) (rad)."""
        return self._markers(*self.links(np.asarray(q, float)))

    def _markers(self, rots: np.ndarray, poss: np.ndarray) -> np.ndarray:
        f, link = self._finger_index, self._link
        return poss[f, link] + (rots[f, link] @ self._offset[..., None])[..., 0]

    def forward_with_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Markers (F, M, 3) in the palm frame (m) and their derivatives (F, M, J, 3) by each joint angle (m/rad)."""
        rots, poss = self.links(q)
        x = self._markers(rots, poss)
        w = (rots @ self._axes[..., None])[:, None, :, :, 0]  # each joint's axis in the palm frame (F, 1, J, 3)
        r = x[:, :, None, :] - poss[:, None, :, :]  # from each joint to each marker (F, M, J, 3)
        jac = np.empty(r.shape)
        jac[..., 0] = w[..., 1] * r[..., 2] - w[..., 2] * r[..., 1]  # w x r, spelt out: np.cross is slow here
        jac[..., 1] = w[..., 2] * r[..., 0] - w[..., 0] * r[..., 2]
        jac[..., 2] = w[..., 0] * r[..., 1] - w[..., 1] * r[..., 0]
        return x, jac * self.moves[..., None]


class JointAngleEstimator:
    """Joint angles (rad) from the joint network's keypoints, fitted through the gripper's `FingerChain`."""

    def __init__(self, spec: GripperSpec, config: JointFitConfig | None = None) -> None:
        if spec.chain is None:
            raise ValueError(f"gripper {spec.name!r} has no finger chain to fit joint angles to")
        self.chain = spec.chain
        self.config = config or JointFitConfig()
        self.kinematics = FingerKinematics(spec.chain)
        k = self.kinematics
        rest = np.asarray(spec.rest_rad[0], float) if spec.rest_rad else np.zeros(k.fingers * k.joints)
        self.rest_q = rest.reshape(k.fingers, k.joints)  # the start without a previous estimate: free at 0 Pa
        self._eye_joints = np.eye(k.joints)

    def project(self, q: np.ndarray, wrist: CameraFrame, palm: Pose) -> np.ndarray:
        """The chain's markers at joint angles q (F, J) in the wrist image: (F, M, 2) px (u right, v down)."""
        a, t = self._camera_from_palm(wrist, palm)
        cam = self.kinematics.forward(np.asarray(q, float)) @ a.T + t
        k = wrist.intrinsics
        return np.stack([k[0, 0] * cam[..., 0] / cam[..., 2] + k[0, 2],
                         k[1, 1] * cam[..., 1] / cam[..., 2] + k[1, 2]], -1)

    def estimate(self, keypoints_uv: np.ndarray, wrist: CameraFrame, palm: Pose,
                 previous_q: np.ndarray | None = None, marker_weight: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """Joint angles q (F, J) (rad) and the markers' RMS reprojection residual (px) at the last iterate.

        keypoints_uv: (F * M, 2) fractions of the image's width and height, finger-major; wrist: the frame they
        were found in (its pose and intrinsics); palm: the palm's world pose then; previous_q: the start
        (default: the rest angles at 0 Pa); marker_weight: (F * M,) in [0, 1], each keypoint's confidence
        (0 leaves it out of the fit; default all 1)."""
        k, c = self.kinematics, self.config
        h, w = wrist.rgb.shape[:2]
        target = np.asarray(keypoints_uv, float).reshape(k.fingers, k.markers, 2) * (w, h)
        camera = self._camera(wrist, palm)
        trust = np.ones((k.fingers, k.markers)) if marker_weight is None else \
            np.asarray(marker_weight, float).reshape(k.fingers, k.markers)
        q = np.array(self.rest_q if previous_q is None else previous_q, float).reshape(k.fingers, k.joints)
        for _ in range(c.iterations):
            uv, duv = self._pixels(q, *camera)
            residual = uv - target  # (F, M, 2) px
            step = self._step(duv, residual, trust)
            q = q + step
            if np.abs(step).max() < c.tolerance_rad:
                break
        kept = trust > 0
        rms = np.sqrt(np.sum(residual**2, axis=-1)[kept].mean()) if kept.any() else float("nan")
        return q, float(rms)

    def covariance(self, q: np.ndarray, wrist: CameraFrame, palm: Pose, sigma_px: float,
                   marker_weight: np.ndarray | None = None) -> np.ndarray:
        """The fitted angles' covariance per finger (F, J, J) (rad^2) for keypoints off by sigma_px (px) each way,
        independently: sigma^2 (D^T W D)^-1 at q. A joint no kept marker moves has an infinite variance."""
        k = self.kinematics
        _, duv = self._pixels(np.asarray(q, float), *self._camera(wrist, palm))
        trust = np.ones((k.fingers, k.markers)) if marker_weight is None else \
            np.asarray(marker_weight, float).reshape(k.fingers, k.markers)
        d = duv.transpose(0, 2, 1, 3).reshape(k.fingers, k.joints, 2 * k.markers)  # (F, J, 2M)
        normal = (d * np.repeat(trust, 2, axis=-1)[:, None, :]) @ d.transpose(0, 2, 1)
        seen = (trust[:, :, None] * k.moves).sum(axis=1) > 0  # (F, J): some kept marker rides on or beyond the joint
        cov = sigma_px**2 * np.linalg.pinv(normal + 1e-12 * self._eye_joints)
        f, j = np.nonzero(~seen)
        cov[f, j, j] = np.inf
        return cov

    def _pixels(self, q: np.ndarray, a: np.ndarray, t: np.ndarray, focal: np.ndarray,
                centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The markers' pixels (F, M, 2) at q and their derivatives by each joint angle (F, M, J, 2) (px/rad)."""
        x, jac = self.kinematics.forward_with_jacobian(q)
        cam = x @ a.T + t  # (F, M, 3)
        inv_depth = 1.0 / cam[..., 2:3]
        ray = cam[..., :2] * inv_depth
        dcam = jac @ a.T  # (F, M, J, 3)
        duv = (focal * inv_depth[..., None]) * (dcam[..., :2] - ray[:, :, None, :] * dcam[..., 2:3])
        return focal * ray + centre, duv

    def _camera(self, wrist: CameraFrame, palm: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A, t) from palm-frame points to camera coordinates, the focal lengths and the principal point (px)."""
        a, t = self._camera_from_palm(wrist, palm)
        intr = wrist.intrinsics
        return a, t, np.array([intr[0, 0], intr[1, 1]]), np.array([intr[0, 2], intr[1, 2]])

    def _step(self, duv: np.ndarray, residual: np.ndarray, trust: np.ndarray) -> np.ndarray:
        """One damped, Huber-weighted Gauss-Newton step (F, J) (rad), solved finger by finger."""
        c, (fingers, markers, joints, _) = self.config, duv.shape
        distance = np.sqrt(np.sum(residual**2, axis=-1))
        weight = trust * np.where(distance <= c.huber_px, 1.0, c.huber_px / np.maximum(distance, 1e-12))  # (F, M)
        d = duv.transpose(0, 2, 1, 3).reshape(fingers, joints, 2 * markers)  # (F, J, 2M)
        dw = d * np.repeat(weight, 2, axis=-1)[:, None, :]
        normal = dw @ d.transpose(0, 2, 1)  # (F, J, J)
        normal = normal + (c.damping * normal + 1e-12) * self._eye_joints
        gradient = dw @ residual.reshape(fingers, 2 * markers, 1)  # (F, J, 1)
        return np.clip(-np.linalg.solve(normal, gradient)[..., 0], -c.max_step_rad, c.max_step_rad)

    @staticmethod
    def _camera_from_palm(wrist: CameraFrame, palm: Pose) -> tuple[np.ndarray, np.ndarray]:
        """The affine map (A, t) from palm-frame points to camera coordinates: cam = A x + t."""
        cam_rot, palm_rot = quat_matrix(wrist.pose.orientation), quat_matrix(palm.orientation)
        a = cam_rot.T @ palm_rot
        t = cam_rot.T @ (np.asarray(palm.position, float) - np.asarray(wrist.pose.position, float))
        return a, t
