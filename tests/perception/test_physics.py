"""The physics estimate of the grip force, its fusion with the network's in the observer, and occluded joints."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from perception.force.joint_angles import JointAngleEstimator
from perception.force.keypoints import project
from perception.force.observer import ForceObserver, ForcePipeline, Fusion, ObserverConfig
from perception.force.origripnet import OriGripNetSource
from perception.force.physics import GripStatics, PhysicsNoise
from sim_cell.grippers import make_gripper
from sim_cell.interface import Observation

SPEC = make_gripper("origami3").spec
DT = 1 / 60


def test_fixed_deflections_give_the_force_computed_by_hand() -> None:
    """Joints held 0.05, 0.03 and 0.01 rad open of phi(P) at 40 kPa: each finger pushes (tau_0 - tau_1) / (L_0 cos q_0),
    tau = k0 (1 + kp P / P_max)(1 + k_theta d^2) d, with origami3's k0 0.25 N m/rad, kp 3, k_theta 2, P_max 80 kPa and
    26 mm links."""
    statics, pressure = GripStatics(SPEC), 40e3
    phi = statics.rest.phi(pressure).reshape(2, 3)
    deflection = np.array([0.05, 0.03, 0.01])
    q = phi - deflection
    k = 0.25 * (1 + 3 * 0.5)
    tau = k * (1 + 2 * deflection**2) * deflection
    by_hand = (tau[0] - tau[1]) / (0.026 * np.cos(q[0, 0]))
    # by hand: k = 0.625 N m/rad; tau_0 = 0.625 * 1.005 * 0.05 = 0.031406 N m, tau_1 = 0.625 * 1.0018 * 0.03 = 0.018784;
    # phi at half P_max is all bend, 0.5 rad * smoothstep(1/3) = 0.1296, so q_0 = 0.0796 rad; 0.012622 / (0.026 * 0.99683)
    assert phi[0, 0] == pytest.approx(0.1296, abs=1e-4) and by_hand == pytest.approx(0.4870, abs=1e-4)
    np.testing.assert_allclose(statics.finger_forces(q, pressure), [by_hand, by_hand], rtol=1e-9)
    free = statics.estimate(phi, np.zeros((2, 3, 3)), pressure)
    assert free.value_n == pytest.approx(0.0, abs=1e-12)  # at phi(P) nothing pushes


def test_the_propagated_variance_is_the_angles_covariance_carried_through() -> None:
    """First order: against the spread of the force over angles drawn from the covariance."""
    statics = GripStatics(SPEC, PhysicsNoise(sigma_n=(0.0,)))
    pressure = 50e3
    q = statics.rest.phi(pressure).reshape(2, 3) - 0.04
    a = np.array([[4e-6, -1e-6, 0.0], [-1e-6, 9e-6, 2e-6], [0.0, 2e-6, 5e-6]])
    cov = np.stack([a, 2 * a])
    draws = np.random.default_rng(0).multivariate_normal(np.zeros(6), np.block([[a, 0 * a], [0 * a, 2 * a]]), 4000)
    values = [statics.finger_forces(q + d.reshape(2, 3), pressure).mean() for d in draws]
    assert statics.estimate(q, cov, pressure).variance_n2 == pytest.approx(np.var(values), rel=0.08)


def test_a_moving_rest_angle_is_not_read_as_a_push() -> None:
    """A free finger lags phi(P) by what its damping holds while the zig-zag unfolds: the lag is taken out."""
    statics, pressure, rate = GripStatics(SPEC), 12e3, 20e3
    lag = SPEC.spring.damping_nms * statics.rest.rate(pressure, rate).reshape(2, 3)
    slope = SPEC.spring.slope(pressure, np.zeros((2, 3)))
    q = statics.rest.phi(pressure).reshape(2, 3) - lag / slope  # where the damping holds a free joint behind phi
    assert abs(statics.finger_forces(q, pressure, 0.0).mean()) > 0.3  # read statically: a push from nothing
    assert statics.finger_forces(q, pressure, rate).mean() == pytest.approx(0.0, abs=0.02)


def test_the_true_angles_give_the_load_cells_force_in_a_steady_grip(grip) -> None:  # noqa: ANN001
    """The estimate needs no force label and no object model: from the cell's true joint angles (truth, to judge the
    model alone) it reads the load cell within 3 % once the grip is steady."""
    _, run, _ = grip
    statics = GripStatics(SPEC)
    held = run[-60:]
    assert min(o.load_cell_force_n for o in held) > 1.0
    for obs in held:
        push = statics.finger_forces(obs.finger_q, obs.pressure_measured_pa).mean()  # truth: the model judged alone
        assert push == pytest.approx(obs.load_cell_force_n, rel=0.03)


def test_occluded_markers_drop_their_joints_and_the_other_finger_stands_in(grip) -> None:  # noqa: ANN001
    """Finger 0's markers past its first joint unseen: its joints 1 and 2 have no variance bound, it leaves the
    estimate, and finger 1's push is the estimate; with both fingers' unseen there is none."""
    _, run, _ = grip
    obs = next(o for o in reversed(run) if o.wrist is not None)
    fit, statics = JointAngleEstimator(SPEC), GripStatics(SPEC)
    h, w = obs.wrist.rgb.shape[:2]
    keypoints = project(obs.markers_m, obs.wrist).reshape(-1, 2) / (w, h)  # truth: perfect keypoints, for the test
    palm = obs.frames["gripper/palm"]
    seen = np.ones(8)
    seen[[1, 2, 3]] = 0.0  # finger 0: the markers of joints 1 and 2 and its tip
    q, _ = fit.estimate(keypoints, obs.wrist, palm, None, seen)
    cov = fit.covariance(q, obs.wrist, palm, 0.5, seen)
    assert np.isinf(cov[0, 1, 1]) and np.isinf(cov[0, 2, 2]) and np.isfinite(cov[1]).all()
    est = statics.estimate(q, cov, obs.pressure_measured_pa)
    assert np.isnan(est.finger_n[0]) and est.value_n == pytest.approx(est.finger_n[1])
    assert est.value_n == pytest.approx(obs.load_cell_force_n, rel=0.05)
    seen[[5, 6, 7]] = 0.0
    cov = fit.covariance(q, obs.wrist, palm, 0.5, seen)
    assert np.isnan(statics.estimate(q, cov, obs.pressure_measured_pa).value_n)


class _Reading:
    """A source whose keypoints' heat maps all read diffuse (0.9 of the image), but `clear`'s (0.2)."""

    name = "reading"

    def __init__(self, inner: OriGripNetSource, clear: tuple[int, ...] = ()) -> None:
        self.inner, self.clear = inner, clear

    def update(self, obs: Observation):  # noqa: ANN201
        est = self.inner.update(obs)
        if est.keypoint_spreads is None:
            return est
        spreads = np.full(len(est.keypoint_spreads), 0.9)
        spreads[list(self.clear)] = 0.2
        return replace(est, keypoint_spreads=spreads)


def _covered(obs: Observation, marker: int) -> Observation:
    """The observation with one marker painted over on the wrist frame, in the occlusion fault's grey."""
    if obs.wrist is None:
        return obs
    h, w = obs.wrist.rgb.shape[:2]
    u, v = np.round(project(obs.markers_m, obs.wrist).reshape(-1, 2)[marker]).astype(int)  # truth: where to paint
    rgb = obs.wrist.rgb.copy()
    rgb[max(0, v - 4):v + 5, max(0, u - 4):u + 5] = (96, 80, 70)
    return replace(obs, wrist=replace(obs.wrist, rgb=rgb))


def _fit_weights(pipe: ForcePipeline) -> list[np.ndarray]:
    """Every marker weight the pipeline's joint fit is given from now on."""
    weights, fit = [], pipe.joints.estimate

    def estimate(keypoints_uv, wrist, palm, previous_q=None, marker_weight=None):  # noqa: ANN001, ANN202
        weights.append(np.asarray(marker_weight, float))
        return fit(keypoints_uv, wrist, palm, previous_q, marker_weight)

    pipe.joints.estimate = estimate
    return weights


def test_a_marker_the_frame_does_not_show_leaves_the_fit_whatever_the_heat_maps_say(grip) -> None:  # noqa: ANN001
    """In the pipeline, where the design's markers have colours: finger 1's tip painted over leaves the joint fit in
    every frame, and the markers in view stay in it although every heat map reads diffuse; the physics estimate
    comes from both fingers. (By the spread alone every keypoint would leave, and there would be no estimate.)"""
    cell, run, commands = grip
    pipe = ForcePipeline(_Reading(OriGripNetSource("origami3")), cell.gripper, cell.control_dt_s,
                         fusion=Fusion(True, True, PhysicsNoise(spread_max=(0.5,) * 8)))
    weights = _fit_weights(pipe)
    for obs, command in zip(run, commands):
        pipe.update(_covered(obs, 7), command)
    w = np.array(weights)
    assert len(w) > 60 and not w[:, 7].any()  # the painted tip, never
    assert w[:, [1, 2, 3, 5, 6]].mean() > 0.95  # the joints' and finger 0's tip markers in view (the base ones, 0 and
    # 4, show no colour where the network puts them, and move with no joint)
    assert np.isfinite(pipe.physics.finger_n).all() and pipe.physics.value_n > 0.5


def test_without_marker_colours_the_heat_maps_spread_decides_which_keypoints_the_fit_keeps(grip) -> None:  # noqa: ANN001
    """A design drawn without marker colours falls back to the spread: finger 1's tip keypoint diffuse leaves the fit,
    the others stay, and the physics estimate still comes from both fingers' proximal joints."""
    cell, run, commands = grip
    spec = replace(cell.gripper, marker_rgb=())
    pipe = ForcePipeline(_Reading(OriGripNetSource("origami3"), clear=tuple(range(7))), spec, cell.control_dt_s,
                         fusion=Fusion(True, True, PhysicsNoise(spread_max=(0.5,) * 8)))
    weights = _fit_weights(pipe)
    for obs, command in zip(run, commands):
        pipe.update(obs, command)
    expected = np.array([1.0] * 7 + [0.0])
    assert len(weights) > 60 and all((w == expected).all() for w in weights)
    assert np.isfinite(pipe.physics.finger_n).all()


@pytest.mark.parametrize("name, fusion", [("fused", Fusion(True, True)), ("physics", Fusion(False, True))])
def test_the_fused_and_physics_pipelines_never_read_the_truth(grip, name: str, fusion: Fusion) -> None:  # noqa: ANN001
    cell, run, commands = grip
    told, blind = (ForcePipeline(OriGripNetSource("origami3", name=name), cell.gripper, cell.control_dt_s,
                                 fusion=fusion) for _ in range(2))
    for obs, command in zip(run, commands):
        a = told.update(obs, command)
        b = blind.update(replace(obs, finger_q=np.full_like(obs.finger_q, np.nan), markers_m=None,
                                 load_cell_force_n=float("nan")), command)  # no truth at all
        assert (a.value_n, a.variance_n2, a.contact, a.physics_n) == (b.value_n, b.variance_n2, b.contact, b.physics_n) \
            or (np.isnan(a.physics_n) and np.isnan(b.physics_n) and a.value_n == b.value_n)
    assert np.isfinite(b.value_n) and np.isfinite(b.physics_n) and b.contact


def _stream_run(fuse_physics: bool, physics_n: float) -> list[float]:
    """The observer over 3 s: the network reads 1.0 N each frame (30 Hz); the physics, when fused, `physics_n`."""
    obs, out = ForceObserver(ObserverConfig(), DT), []
    for k in range(180):
        obs.predict(0.0, True, k * DT)
        if k % 2 == 0:
            obs.update(1.0, 0.02, k * DT, stream=0)
            if fuse_physics:
                obs.update(physics_n, 0.02, k * DT, stream=1)
        out.append(obs.value_n)
    return out


def test_fusion_with_one_measurement_missing_is_the_other_alone() -> None:
    assert _stream_run(True, float("nan")) == _stream_run(False, 0.0)  # nan measurements are dropped, bit for bit
    both = _stream_run(True, 1.2)[-1]
    assert both == pytest.approx(1.1, abs=0.01)  # two agreeing measurements of equal variance: their mean


def test_a_failing_measurement_is_gated_out_and_takes_the_filter_nowhere() -> None:
    """The physics stream reads 4 N while the network reads 1 N: it is gated out on its own, and since the network's
    measurements keep fitting, its outliers never re-initialise the filter on it."""
    run = _stream_run(True, 4.0)
    assert max(abs(v - 1.0) for v in run[20:]) < 0.05
