"""The grip force from the gripper's own physics: the pseudo-rigid-body model run backwards (seed 000, sec. II-B).

A fluidic finger is a chain of joints, each a torsional spring pulled towards its free rest angle phi(P)
(`JointSpring`, the rest-angle table in `GripperSpec`). Held open by an object, joint n is deflected by
d_n = phi_n(P) - theta_n and its spring pushes back with tau_n = k(P, d_n) d_n. At rest the contact balances
every spring. Whatever the object and wherever it touches, provided it touches beyond the first joint, the
two proximal joints see the same contact forces, and the difference of their torques is the contact force's
moment over the first link alone:

    tau_0 - tau_1 = F * lever_0,   lever_0 = w_0 . ((o_1 - o_0) x u)

with u the squeeze axis outwards (the direction the object pushes the finger), o_n the joints and w_0 the
first joint's axis. So F needs no force labels, no object model and no contact location. The load cell
reads the smaller of the two fingers' pushes; at rest they are equal, and the estimate is their mean.

    keypoints (px) -> joint angles theta (fitted, with covariance) -> d = phi(P) - theta -> tau -> F per finger

Its uncertainty is the joint fit's (the keypoints' error through the fit's Jacobian) carried through the
same map to first order, plus a model error measured on held-out data (`gripcell calibrate force`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perception.force.joint_angles import FingerKinematics
from sim_cell.interface import GripperSpec


class RestAngles:
    """The gripper's free rest angles phi(P), from the table in its spec, as arrays built once.

    The deflection weighs each joint by its lever arm to the fingertip (from the spec's finger chain): a load
    at the tips turns the proximal joints most (the joints share one stiffness law), and those are the joints
    the wrist image places best. Measured on the fragile suite with the shipped joint network: the fitted
    angles' deflection reads 0.040 rad on average in 0.3-1 N grips (truth 0.056) against 0.016 for the plain
    mean (truth 0.048), with the open fingers' 99th percentile at 0.032 against 0.040."""

    def __init__(self, gripper: GripperSpec) -> None:
        self._pa = np.asarray(gripper.rest_pa, float)
        self._rad = np.asarray(gripper.rest_rad, float)  # (pressures, joints)
        chain = gripper.chain
        if chain is not None:  # each joint's distance to its fingertip along the finger (m)
            lever = np.concatenate([np.cumsum(np.asarray(links, float)[::-1])[::-1] for links in chain.link_lengths_m])
        else:
            lever = np.ones(self._rad.shape[1] if self._rad.ndim == 2 else 0)
        self._weight = lever / lever.sum() if lever.size else lever

    @property
    def tabulated(self) -> bool:
        """The gripper has rest angles to be deflected from (a rigid head has none)."""
        return bool(len(self._pa))

    def _segment(self, pressure_pa: float) -> int:
        """The table's interval that holds a pressure (Pa): the first or last one beyond its ends."""
        return int(np.clip(np.searchsorted(self._pa, pressure_pa) - 1, 0, len(self._pa) - 2))

    def phi(self, pressure_pa: float) -> np.ndarray:
        """Every finger joint's free rest angle (flat, finger-major) (rad) at a pressure (Pa), interpolated."""
        i = self._segment(pressure_pa)
        w = float(np.clip((pressure_pa - self._pa[i]) / (self._pa[i + 1] - self._pa[i]), 0.0, 1.0))
        return (1.0 - w) * self._rad[i] + w * self._rad[i + 1]

    def rate(self, pressure_pa: float, pressure_rate_pa_s: float) -> np.ndarray:
        """How fast every rest angle moves (flat) (rad/s) while the pressure (Pa) changes at a rate (Pa/s)."""
        i = self._segment(pressure_pa)
        return (self._rad[i + 1] - self._rad[i]) / (self._pa[i + 1] - self._pa[i]) * pressure_rate_pa_s

    def deflection(self, finger_q: np.ndarray, pressure_pa: float) -> float:
        """Mean deflection (rad) of the finger joints from phi(P), weighted by lever arm: > 0 when held open."""
        if not len(self._pa):
            return 0.0
        return float(self._weight @ (self.phi(pressure_pa) - finger_q.ravel()))


def joint_deflection(gripper: GripperSpec, finger_q: np.ndarray, pressure_pa: float) -> float:
    """Mean deflection (rad) of the finger joints from their free rest angles phi(P), weighted by lever arm: > 0
    when held open."""
    return RestAngles(gripper).deflection(finger_q, pressure_pa)


@dataclass(frozen=True)
class PhysicsNoise:
    """The physics estimate's own error: the keypoints' behind the joint fit, and the model's per force bin.

    Measured on held-out frames with the shipped joint network (`gripcell calibrate force`) and kept in the
    weights' manifest beside the network's: the keypoints' RMS error, and per bin of the estimate the RMS error
    left over what the keypoints explain (the contact's lever, the fingers' own dynamics, the pressure sensor)."""

    keypoint_sigma_px: float = 1.0  # the joint network's keypoint error, each axis (px)
    edges_n: tuple[float, ...] = (0.0,)  # bins of the estimate (N) ...
    sigma_n: tuple[float, ...] = (0.1,)  # ... and the model's RMS error in each (N)
    unsteady_share: float = 0.5  # this share of the damping lag's correction is taken as its uncertainty too:
    # the fingers' faster modes (13 Hz) are not in it
    spread_max: tuple[float, ...] = ()  # per keypoint, the heat-map spread (fraction of the image) above which the
    # keypoint saw no marker and leaves the fit (occluded), for a design without marker colours (with them, the
    # colour check decides: `ForcePipeline._marker_weight`); () keeps every keypoint

    def marker_weight(self, spreads: np.ndarray | None) -> np.ndarray | None:
        """1 for each keypoint the joint network saw, 0 for one too diffuse (K,); None: all seen."""
        if spreads is None or not self.spread_max:
            return None
        return (np.asarray(spreads, float) <= np.asarray(self.spread_max, float)).astype(float)

    def model_variance(self, value_n: float) -> float:
        """The model's variance (N^2) at an estimated force (N): its bin's, the first below the first edge."""
        i = int(np.clip(np.searchsorted(self.edges_n, value_n, side="right") - 1, 0, len(self.sigma_n) - 1))
        return float(self.sigma_n[i]) ** 2


@dataclass(frozen=True)
class PhysicsEstimate:
    """The grip force the joints' deflection gives, with its first-order uncertainty."""

    value_n: float  # the fingers' mean push along the squeeze axis (N); nan when a finger's proximal joints are unknown
    variance_n2: float  # the joint angles' covariance carried through, with the model's error (N^2)
    finger_n: np.ndarray  # each finger's push (N), (fingers,)


NO_PHYSICS = PhysicsEstimate(float("nan"), float("inf"), np.zeros(0))  # no frame, or no finger to read a push from


class GripStatics:
    """The grip force from joint angles and pressure through the spec's spring law and finger chain."""

    def __init__(self, spec: GripperSpec, noise: PhysicsNoise | None = None) -> None:
        if spec.chain is None or spec.spring is None or not spec.rest_pa:
            raise ValueError(f"gripper {spec.name!r} has no finger chain, spring law and rest angles to read a force from")
        if spec.joints_per_finger < 2:
            raise ValueError(f"gripper {spec.name!r}: the force needs two joints per finger")
        self.noise = noise or PhysicsNoise()
        self.spring = spec.spring
        self.rest = RestAngles(spec)
        self.kinematics = FingerKinematics(spec.chain)
        base = np.array([b.position for b in spec.chain.base], float)
        out = base - base.mean(axis=0)
        out[:, 2] = 0.0  # the squeeze axis lies in the palm's plane, from the palm's centre out through each finger
        self._out = out / np.linalg.norm(out, axis=1, keepdims=True)  # (F, 3)
        axes = np.array(spec.chain.axes, float)
        self._axis0 = axes[:, 0] / np.linalg.norm(axes[:, 0], axis=-1, keepdims=True)  # (F, 3) in link 0's frame

    def torques(self, finger_q: np.ndarray, pressure_pa: float) -> np.ndarray:
        """Every joint's spring torque (N m), (fingers, joints): what the contact holds at rest."""
        phi = self.rest.phi(pressure_pa).reshape(np.shape(finger_q))
        return self.spring.torque(pressure_pa, phi - finger_q)

    def levers(self, finger_q: np.ndarray) -> np.ndarray:
        """Each finger's first-link lever (m), (fingers,): the moment about joint 0 of a unit push along u at joint 1."""
        rots, poss = self.kinematics.links(np.asarray(finger_q, float))
        w0 = (rots[:, 0] @ self._axis0[..., None])[..., 0]  # joint 0's axis in the palm frame (F, 3)
        return -np.einsum("fi,fi->f", w0, np.cross(poss[:, 1] - poss[:, 0], self._out))

    def finger_forces(self, finger_q: np.ndarray, pressure_pa: float, pressure_rate_pa_s: float = 0.0) -> np.ndarray:
        """Each finger's push on the object along the squeeze axis (N), (fingers,).

        pressure_rate_pa_s: how fast the pressure changes (Pa/s). A free finger lags its moving rest angles
        by what its damping holds, c * dphi/dt: while the zig-zag unfolds (phi's joints move apart) that reads
        up to 1 N of push from nothing in a 20 kPa/s ramp. Held, the joints stand still and the bend moves
        every phi alike, so the correction, a difference of two joints' rates, is then near zero too."""
        return self._statics(np.asarray(finger_q, float), pressure_pa, pressure_rate_pa_s)[0]

    def _statics(self, q: np.ndarray, pressure_pa: float,
                 pressure_rate_pa_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Each finger's push (N), the rest angles (F, J) (rad), the first links' levers (m) and the damping lag of
        free joints following phi, as tau_0 - tau_1 (N m): each made once."""
        phi = self.rest.phi(pressure_pa).reshape(q.shape)
        tau = self.spring.torque(pressure_pa, phi - q)
        lag = self.spring.damping_nms * self.rest.rate(pressure_pa, pressure_rate_pa_s).reshape(q.shape)
        lag = lag[:, 0] - lag[:, 1]
        lever = self.levers(q)
        return (tau[:, 0] - tau[:, 1] - lag) / lever, phi, lever, lag

    def estimate(self, finger_q: np.ndarray, covariance: np.ndarray, pressure_pa: float,
                 pressure_rate_pa_s: float = 0.0) -> PhysicsEstimate:
        """The grip force (N) and its variance (N^2) from joint angles (F, J) (rad) with their covariance per finger
        (F, J, J) (rad^2) at a pressure (Pa) changing at a rate (Pa/s). A finger whose first two angles are unknown
        (not finite, or of infinite variance: their markers occluded) is left out, and the other finger's push
        is the estimate; with neither known it is nan. The variance adds the model's (`PhysicsNoise`) and a share
        of the damping lag's correction to what the angles' covariance carries."""
        q = np.asarray(finger_q, float)
        known = np.isfinite(q[:, :2]).all(axis=1) & np.isfinite(covariance[:, :2, :2]).all(axis=(1, 2))
        if not known.any():
            return PhysicsEstimate(float("nan"), float("inf"), np.full(q.shape[0], np.nan))
        forces, phi, lever, lag = self._statics(np.where(np.isfinite(q), q, 0.0), pressure_pa, pressure_rate_pa_s)
        slope = self.spring.slope(pressure_pa, phi[:, :2] - q[:, :2])  # d tau / d deflection (F, 2)
        gradient = np.stack([-slope[:, 0], slope[:, 1]], axis=1) / lever[:, None]  # dF / d theta_0, theta_1 (F, 2);
        # the lever's own change with theta_0 is second order (cos of a small tilt)
        cov = np.where(known[:, None, None], covariance[:, :2, :2], 0.0)
        finger_var = np.einsum("fi,fij,fj->f", gradient, cov, gradient)[known]
        n, value = int(known.sum()), float(forces[known].mean())  # at rest both fingers push alike: one will do
        unsteady = self.noise.unsteady_share * float(np.abs((lag / lever)[known]).mean())
        variance = float(finger_var.sum()) / n**2 + self.noise.model_variance(value) + unsteady**2
        return PhysicsEstimate(value, variance, np.where(known, forces, np.nan))
