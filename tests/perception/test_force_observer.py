"""The force observer: the Kalman filter, contact and slip detection, and the sensor checks."""

from __future__ import annotations

import numpy as np
import pytest

from perception.force.observer import (
    ContactConfig,
    ContactDetector,
    ForceObserver,
    ForcePipeline,
    MonitorConfig,
    ObserverConfig,
    SensorMonitor,
    SlipConfig,
    SlipDetector,
)
from perception.force.physics import joint_deflection
from perception.force.sources import ForceEstimate
from sim_cell.grippers import make_gripper
from sim_cell.interface import CameraFrame, Observation, Pose

DT = 1 / 60
GRIPPER = make_gripper("origami3").spec


def _obs(t: float, rgb: np.ndarray | None = None, pressure: float = 0.0, finger_q: np.ndarray | None = None,
         arm_qd: float = 0.0) -> Observation:
    wrist = None if rgb is None else CameraFrame(rgb, None, t, Pose((0, 0, 0)), np.eye(3))
    return Observation(t, np.zeros(7), np.full(7, arm_qd), Pose((0, 0, 0)),
                       np.zeros((2, 3)) if finger_q is None else finger_q, np.zeros((2, 3)), pressure, wrist, None,
                       None, 0.0, Pose((0, 0, 0)))


def test_filter_converges_on_a_steady_force_and_its_variance_shrinks() -> None:
    kf = ForceObserver(ObserverConfig(), DT)
    rng = np.random.default_rng(0)
    for k in range(240):
        kf.predict(0.0, True)
        if k % 2 == 0:  # a camera at half the control rate
            kf.update(1.0 + rng.normal(0, 0.1), 0.1**2)
    assert abs(kf.value_n - 1.0) < 0.05
    assert kf.variance_n2 < 0.1**2  # better than one measurement


def test_a_measurement_a_camera_period_late_gives_the_estimate_it_would_have_on_time() -> None:
    """A frame measured at tick k reaches the filter at k + 2 (the loop's cameras): fused into tick k's estimate and
    predicted on with the pressure steps since, it gives what the same frames fused on time give; taken as if
    measured when it arrived, the estimate lags the rising force."""
    on_time, late, lagging = (ForceObserver(ObserverConfig(gain_n_per_pa=1e-4), DT) for _ in range(3))
    steps = [150.0 * np.sin(k / 9) + 80.0 for k in range(120)]  # a grip that rises, with the pressure wavering
    truth = np.cumsum(np.array(steps) * 1e-4) + 0.5
    for k, step in enumerate(steps):
        stamp = k * DT
        for kf in (on_time, late, lagging):
            kf.predict(step, True, stamp)
        if k % 2 == 0 and k <= 116:  # the frames the late filter has had by the end (118's arrives at 120)
            on_time.update(truth[k], 0.02**2, stamp)
        if k % 2 == 0 and k >= 2:
            late.update(truth[k - 2], 0.02**2, stamp - 2 * DT)
            lagging.update(truth[k - 2], 0.02**2)
    assert late.value_n == pytest.approx(on_time.value_n, abs=1e-9)
    assert late.variance_n2 == pytest.approx(on_time.variance_n2, rel=1e-9)
    assert abs(late.value_n - truth[-1]) < abs(lagging.value_n - truth[-1])


def test_a_late_frame_out_of_contact_is_replayed_through_the_same_widened_predictions() -> None:
    """Out of contact, a pressure rise widens each tick's prediction (a touch may begin); a frame a camera period
    late, fused at its own tick, gives what the same frames on time give: the ticks since are predicted again with
    their own rises. Dropping the rises in the replay would leave the late filter narrower."""
    on_time, late = ForceObserver(ObserverConfig(), DT), ForceObserver(ObserverConfig(), DT)
    for k in range(120):
        stamp, step = k * DT, 100.0 if k % 3 else 0.0  # the pressure ramping in steps, no contact yet
        for kf in (on_time, late):
            kf.predict(step, False, stamp)
        reading = 0.3 if k >= 60 else 0.0
        if k % 2 == 0 and k <= 116:
            on_time.update(reading, 0.05**2, stamp, jitter_n2=0.02**2)
        if k % 2 == 0 and k >= 2:
            late.update(0.3 if k - 2 >= 60 else 0.0, 0.05**2, stamp - 2 * DT, jitter_n2=0.02**2)
    assert late.value_n == pytest.approx(on_time.value_n, abs=1e-9)
    assert late.variance_n2 == pytest.approx(on_time.variance_n2, rel=1e-9)


def test_prediction_alone_grows_the_variance_and_follows_the_pressure_in_contact() -> None:
    kf = ForceObserver(ObserverConfig(gain_n_per_pa=1e-4), DT)
    for _ in range(5):  # a jump from the open gripper's 0 N is gated, then taken up
        kf.update(1.0, 0.01)
    assert kf.value_n == pytest.approx(1.0, abs=0.05)
    before = kf.variance_n2
    for _ in range(30):
        kf.predict(200.0, True)  # 6 kPa over half a second
    assert kf.variance_n2 > before
    assert kf.value_n == pytest.approx(1.0 + 30 * 200.0 * 1e-4, abs=0.1)


def test_an_outlier_is_gated_and_a_lasting_change_is_taken_up() -> None:
    kf = ForceObserver(ObserverConfig(max_rejects=4), DT)
    for _ in range(60):
        kf.predict(0.0, True)
        kf.update(1.0, 0.01)
    assert kf.update(9.0, 0.01) is False
    assert kf.value_n < 1.2
    for _ in range(5):
        kf.update(3.0, 0.01)
    assert kf.value_n == pytest.approx(3.0, abs=0.2)


def test_nan_measurements_are_not_used() -> None:
    kf = ForceObserver(ObserverConfig(), DT)
    kf.update(0.2, 0.01)
    before = kf.value_n
    assert kf.update(float("nan"), 0.01) is False
    assert kf.value_n == before and kf.rejected_total == 1


def test_contact_needs_force_and_deflection_and_has_hysteresis() -> None:
    c = ContactDetector(ContactConfig())
    assert not c.update(0.1, 0.0)  # force alone, joints at rest: not yet
    assert c.update(0.1, 0.02)
    assert c.update(0.05, 0.001)  # above the off force: stays
    assert not c.update(0.01, 0.001)
    assert c.update(0.5, 0.0)  # a strong force is contact on its own
    assert c.update(0.01, 0.02)  # once on, the joints held open keep it on
    assert not ContactDetector(ContactConfig()).update(0.0, 0.2)  # the joints alone do not start it: a fit an
    # object's occlusion threw off (the loop's false contacts `calibrate force` found on the unseen objects)


def test_joint_deflection_is_zero_at_rest_and_positive_when_held_open() -> None:
    rest = make_gripper("origami3").rest_angles(50e3)
    assert joint_deflection(GRIPPER, rest, 50e3) == pytest.approx(0.0, abs=1e-3)
    assert joint_deflection(GRIPPER, rest - 0.05, 50e3) == pytest.approx(0.05, abs=1e-3)


def _scene(shift: int = 0) -> np.ndarray:
    rng = np.random.default_rng(3)
    img = (rng.random((128, 128, 3)) * 40).astype(np.uint8)
    img[60 + shift:90 + shift, 50:78] = (200, 60, 60)  # the held object between the fingers
    return img


def test_slip_is_a_shift_of_the_object_in_the_wrist_image() -> None:
    s = SlipDetector(SlipConfig(settle_s=0.0))
    assert not s.update(_scene(), True, 0.0)  # takes the reference
    assert not s.update(_scene(), True, 0.1)
    assert s.update(_scene(4), True, 0.2)  # 4 px down: slipped
    assert s.events == 1
    assert not s.update(_scene(4), True, 0.3)  # re-referenced after the slip


def _gone() -> np.ndarray:
    """The fingers' view once the object has left them: the world below, no object patch."""
    return (np.random.default_rng(11).random((128, 128, 3)) * 40).astype(np.uint8)


def test_the_held_object_stays_in_view_through_a_loss_of_contact_until_it_leaves_the_image() -> None:
    s = SlipDetector(SlipConfig(settle_s=0.0))
    s.update(_scene(), False, 0.0)
    assert s.in_view is None  # no settled grip yet: nothing to compare with
    s.update(_scene(), True, 0.1)  # the reference of the settled grip
    assert s.in_view is True
    s.update(_scene(1), False, 0.2)  # the estimate lost contact, the object hangs where it was (a pixel lower)
    assert s.in_view is True
    s.update(None, False, 0.25)  # no frame this tick: as it was
    assert s.in_view is True
    s.update(_gone(), False, 0.3)
    assert s.in_view is False
    s.update(_scene(), False, 0.35)  # a frame like the held one again: a lost object does not come back by itself
    assert s.in_view is False
    s.update(_gone(), True, 0.4)  # a false contact on the empty fingers: its reference is no object
    s.update(_gone(), False, 0.5)
    assert s.in_view is False  # the view check is spent for this grasp


def test_a_false_contact_before_the_grip_spends_the_view_check_for_the_grasp() -> None:
    """Its reference is the empty fingers'; once the object fills the view the check fails and stays failed, so the
    grasp's losses of contact are losses as before the check: the empty view is never taken for the object."""
    s = SlipDetector(SlipConfig(settle_s=0.0))
    s.update(_gone(), True, 0.0)  # a false contact as the fingers close: the empty fingers' view
    s.update(_gone(), False, 0.1)
    assert s.in_view is True
    s.update(_scene(), True, 0.2)  # the object between the fingers, gripped
    assert s.in_view is False
    s.update(_gone(), False, 0.3)  # the object gone: against the empty view it would read as still there
    assert s.in_view is False


def test_the_held_object_is_matched_against_the_first_settled_grip_not_a_reference_taken_again_at_a_slip() -> None:
    """A pulled object fell while the estimate still read it held: its fall read as a slip, and the slip's new reference
    was of the empty fingers. Matched against that, the empty view would pass for the object."""
    s = SlipDetector(SlipConfig(settle_s=0.0))
    s.update(_scene(), True, 0.0)  # the settled grip
    s.update(_scene(6), True, 0.1)  # the object drops through the view: a slip, the reference taken again
    assert s.events == 1
    s.update(_gone(), True, 0.2)  # ... and again, of the empty fingers, as the estimate lags the fall
    s.update(_gone(), True, 0.3)
    assert s.in_view is False


@pytest.mark.parametrize("shift_px", [1, 2])
def test_the_sink_is_the_held_objects_shift_down_the_image_since_the_first_grip(shift_px: int) -> None:
    """The object moves down over the still world behind it, which holds the match back: it reads a little less than
    the shift, never more; no shift reads none (OpenCV's own half-pixel reading for a patch against itself is taken
    off)."""
    s = SlipDetector(SlipConfig(settle_s=0.0))
    s.update(_scene(), True, 0.0)  # the reference
    assert s.sunk_px is not None and s.sunk_px == pytest.approx(0.0, abs=1e-6)
    s.update(_scene(), True, 0.1)
    assert s.sunk_px == pytest.approx(0.0, abs=1e-6)
    s.update(_scene(shift_px), True, 0.2)
    assert 0.7 * shift_px <= s.sunk_px <= shift_px


def test_a_patch_changed_past_measuring_leaves_the_sink_unknown_for_the_grasp() -> None:
    s = SlipDetector(SlipConfig(settle_s=0.0))
    assert s.sunk_px is None  # no grip yet
    s.update(_dented(0), True, 0.0)
    s.update(_dented(0), True, 0.1)
    s.update(_dented(1), True, 0.2)  # the face changed: its shift says nothing of a sink
    assert s.sunk_px is None
    s.update(_dented(0), True, 0.3)  # the same view again does not make what happened between known
    assert s.sunk_px is None


def test_a_later_contacts_reference_carries_on_from_the_sink_measured_before() -> None:
    """A light grip's contact dips out and back in the carry: the new contact's first reference is of the object
    already lower, and its sink adds to what the one before measured, not starting again from none."""
    s = SlipDetector(SlipConfig(settle_s=0.0))
    s.update(_scene(), True, 0.0)
    s.update(_scene(1), True, 0.1)
    before = s.sunk_px
    assert before is not None and before > 0.5
    s.update(_scene(1), False, 0.2)  # contact dips out
    s.update(_scene(1), True, 0.3)  # ... and back: the new reference
    assert s.sunk_px == pytest.approx(before)
    s.update(_scene(2), True, 0.4)
    assert s.sunk_px > before + 0.5


@pytest.mark.parametrize(("command_pa", "gripping"), [(0.0, False), (1e3, True)])
def test_a_contact_read_with_the_fingers_vented_takes_no_reference_of_the_held_object(command_pa: float,
                                                                                     gripping: bool) -> None:
    """A force read while the fingers come down vented (the lstm's reading drifting off zero above the object) is no
    grip: the empty fingers' view is not taken for the held object's, which would spend the view check and the sink
    for the grasp. Commanded, the same reading is a grip, and its view the reference."""
    from dataclasses import replace

    from perception.force.sources import OracleForceSource

    pipe = ForcePipeline(OracleForceSource(noise_n=0.0), GRIPPER, DT)
    for k in range(60):  # a second in contact, a frame every other tick
        obs = _obs(k * DT, _scene() if k % 2 == 0 else None, pressure=command_pa)
        est = pipe.update(replace(obs, load_cell_force_n=0.6), command_pa)  # truth: the oracle's load cell
    assert est.contact and est.fault is None
    assert pipe.slip.in_view is (True if gripping else None)
    assert (pipe.slip.sunk_px is not None) is gripping


def _dented(depth: int) -> np.ndarray:
    img = _scene()
    rng = np.random.default_rng(7 + depth)  # a deeper dent: a fresh shading across the object's face
    img[60:90, 50:78] = (rng.random((30, 28, 3)) * 255).astype(np.uint8) if depth else img[60:90, 50:78]
    return img


def test_a_squeeze_reshaping_the_face_is_no_slip_but_the_same_change_held_still_is() -> None:
    cfg = SlipConfig(settle_s=0.0, changed_by=0.2, squeeze_retake=0.15)
    held = SlipDetector(cfg)
    assert not held.update(_dented(0), True, 0.0, force_n=1.0)  # the reference
    assert not held.update(_dented(0), True, 0.1, force_n=1.0)  # the match's first strength
    assert held.update(_dented(1), True, 0.2, force_n=1.0)  # the face changed at the same force: slip
    squeezed = SlipDetector(cfg)
    assert not squeezed.update(_dented(0), True, 0.0, force_n=1.0)
    assert not squeezed.update(_dented(0), True, 0.1, force_n=1.0)
    assert not squeezed.update(_dented(1), True, 0.2, force_n=1.3)  # the squeeze rose 30 %: a deeper dent ...
    assert not squeezed.update(_dented(1), True, 0.3, force_n=1.3)  # ... the new reference
    assert squeezed.update(_dented(2), True, 0.4, force_n=1.3)  # a change at that force again: slip
    assert squeezed.events == 1


def test_after_a_slip_a_squeeze_is_measured_from_the_force_at_the_new_reference() -> None:
    """The reference taken again at a slip carries that moment's force: a rise of 9 % over it is no squeeze, though
    it is 20 % over the first reference's."""
    d = SlipDetector(SlipConfig(settle_s=0.0, changed_by=0.2, squeeze_retake=0.15))
    assert not d.update(_dented(0), True, 0.0, force_n=1.0)  # the reference, at 1.0 N
    assert not d.update(_dented(0), True, 0.1, force_n=1.0)
    assert d.update(_dented(1), True, 0.2, force_n=1.1)  # a slip: the reference again, at 1.1 N
    assert d.update(_dented(2), True, 0.3, force_n=1.2)  # the face changed again at 1.2 < 1.265 N: a slip
    assert d.events == 2


def test_monitor_names_missing_and_frozen_frames() -> None:
    m = SensorMonitor(MonitorConfig(), DT)
    assert m.check(_obs(0.0, _scene()), 0.0, None) is None
    assert "missing" in m.check(_obs(0.5), 0.0, None)
    m = SensorMonitor(MonitorConfig(), DT)
    faults = [m.check(_obs(k * 0.033, _scene(), arm_qd=0.2), 0.0, None) for k in range(6)]
    assert faults[0] is None and "frozen" in faults[-1]


def test_monitor_names_a_biased_and_a_noisy_pressure_sensor() -> None:
    m = SensorMonitor(MonitorConfig(), DT)
    faults = [m.check(_obs(k * DT, pressure=20e3 + 15e3), 20e3, None) for k in range(120)]
    window = round(MonitorConfig().pressure_window_s / DT)  # the check needs a full window of readings ...
    first = next(i for i, f in enumerate(faults) if f is not None)
    assert window - 2 <= first <= window  # ... and names the bias as soon as it has one
    assert all("biased" in f for f in faults[first:])
    m, rng = SensorMonitor(MonitorConfig(), DT), np.random.default_rng(1)
    faults = [m.check(_obs(k * DT, pressure=20e3 + rng.normal(0, 8e3)), 20e3, None) for k in range(120)]
    assert "noisy" in faults[-1]
    m, rng = SensorMonitor(MonitorConfig(), DT), np.random.default_rng(1)
    # a good sensor following a ramp and a vent raises nothing
    command = [min(k * 400.0, 40e3) if k < 200 else 0.0 for k in range(300)]
    expected, faults = 0.0, []
    for k, cmd in enumerate(command):
        expected += np.clip((cmd - expected) * min(DT / 0.08, 1.0), -150e3 * DT, 150e3 * DT)
        faults.append(m.check(_obs(k * DT, pressure=expected + rng.normal(0, 200.0)), cmd, None))
    assert all(f is None for f in faults)


class _Steady:
    name = "steady"

    def __init__(self, value: float) -> None:
        self.value = value

    def update(self, obs: Observation) -> ForceEstimate:
        return ForceEstimate(self.value, 0.01, False, obs.stamp_s)


def test_pipeline_gives_a_finite_estimate_and_names_a_nan_source() -> None:
    pipe = ForcePipeline(_Steady(float("nan")), GRIPPER, DT)
    est = pipe.update(_obs(0.0, _scene()), 0.0)
    assert np.isfinite(est.value_n) and est.fault == "force estimate is not a number"
    pipe = ForcePipeline(_Steady(0.8), GRIPPER, DT)
    for k in range(60):
        est = pipe.update(_obs(k * DT, _scene()), 0.0)
    assert est.fault is None and est.value_n == pytest.approx(0.8, abs=0.05) and est.raw_n == 0.8


def test_monitor_names_an_occluded_view_until_a_clear_frame() -> None:
    m = SensorMonitor(MonitorConfig(keypoint_spread_max=0.336, occluded_frames=3), DT)
    assert m.check(_obs(0.0, _scene()), 0.0, 0.30) is None
    assert m.check(_obs(0.033, _scene()), 0.0, 0.36) is None  # one wide frame of a clear view is noise ...
    assert m.check(_obs(0.066, _scene(1)), 0.0, 0.31) is None
    faults = [m.check(_obs(0.1 + k / 30, _scene(k % 2)), 0.0, 0.36) for k in range(3)]  # ... three in a row are an
    assert faults[:2] == [None, None] and "does not show the joints" in faults[2]  # occlusion
    assert "does not show the joints" in m.check(_obs(0.2), 0.0, None, fresh=False)  # between frames it holds
    assert m.check(_obs(0.233, _scene(1)), 0.0, 0.31) is None
    for k in range(2):
        m.check(_obs(0.266 + k / 30, _scene(k % 2)), 0.0, 0.36)
    m.check(_obs(0.333, _scene()), 0.0, None)  # a fresh frame without a spread (a NaN estimate) breaks the run
    assert m.check(_obs(0.366, _scene(1)), 0.0, 0.36) is None


class _Touch:
    """A network's reading of a touch, a frame every other tick: 0 N with a 0.025 N error, then 0.5 N from frame 10 on
    with a 0.15 N error (the shipped network's bins), of which a `jitter` share (N) changes from frame to frame."""

    name = "touch"

    def __init__(self, jitter: bool) -> None:
        self.jitter = jitter
        self.frame, self.stamp = 0, 0.0

    def update(self, obs: Observation) -> ForceEstimate:
        if obs.wrist is not None:
            self.frame, self.stamp = self.frame + 1, obs.stamp_s
        value, sigma, jitter = (0.5, 0.15, 0.04) if self.frame >= 10 else (0.0, 0.025, 0.01)
        return ForceEstimate(value, sigma**2, False, self.stamp, jitter_variance_n2=jitter**2 if self.jitter else None)


def _touch_trace(jitter: bool, config: ObserverConfig | None = None, frames: int = 14) -> list[ForceEstimate]:
    """The pipeline's estimates while the pressure command ramps at a touch's 6 kPa/s (read a regulator lag late)."""
    from perception.force.observer import PipelineConfig

    pipe, out = ForcePipeline(_Touch(jitter), GRIPPER, DT, PipelineConfig(observer=config or ObserverConfig())), []
    for k in range(2 * frames):
        command = 6e3 * k * DT
        out.append(pipe.update(_obs(k * DT, _scene() if k % 2 == 0 else None, max(command - 480.0, 0.0)), command))
    return out


def test_a_touch_is_followed_within_frames_and_the_estimate_keeps_its_whole_error_in_the_variance() -> None:
    """Five frames after the touch's first (0.5 N, the pressure rising), the estimate is within 0.1 N of it, and two
    frames after, past 60 % of it. Weighed by its whole error (mostly a bias that lasts the grasp, which no averaging
    removes) rather than its jitter, or with the prediction tight while the pressure rises out of contact, it is under
    30 % there. Each way the reported sigma is no less than the frames' whole error."""
    followed, whole = _touch_trace(True, frames=16), _touch_trace(False, frames=16)
    tight = _touch_trace(True, ObserverConfig(touch_sigma=0.0), frames=16)
    touch = 2 * 9  # the tick of the touch's first frame (the tenth, a frame every other tick)
    assert followed[touch + 2 * 5].value_n == pytest.approx(0.5, abs=0.1)
    assert followed[touch + 2 * 2].value_n > 0.3
    assert whole[touch + 2 * 2].value_n < 0.15 and tight[touch + 2 * 2].value_n < 0.15
    assert min(trace[-1].sigma_n for trace in (followed, whole, tight)) >= 0.15 - 1e-9


class _OneWideFrame:
    """0.5 N on clear frames (heat maps 0.30 wide), and one frame read 0.85 N through heat maps 0.36 wide: within the
    gate (0.1 N of whole error), weighed by a 0.02 N jitter."""

    name = "one-wide"

    def __init__(self, wide_frame: int) -> None:
        self.wide_frame, self.frame, self.stamp = wide_frame, 0, 0.0

    def update(self, obs: Observation) -> ForceEstimate:
        if obs.wrist is not None:
            self.frame, self.stamp = self.frame + 1, obs.stamp_s
        wide = self.frame == self.wide_frame
        return ForceEstimate(0.85 if wide else 0.5, 0.1**2, False, self.stamp, keypoint_spread=0.36 if wide else 0.30,
                             jitter_variance_n2=0.02**2)


def test_a_frame_that_may_be_occluded_is_left_out_and_the_grip_goes_on() -> None:
    pipe = ForcePipeline(_OneWideFrame(wide_frame=40), GRIPPER, DT)
    out = [pipe.update(_obs(k * DT, _scene(k % 4 == 0) if k % 2 == 0 else None), 0.0) for k in range(84)]
    wide_tick = 2 * 39  # the fortieth frame's tick
    assert all(e.fault is None for e in out)
    assert max(e.value_n for e in out[wide_tick:wide_tick + 6]) == pytest.approx(0.5, abs=0.03)
    assert out[-1].value_n == pytest.approx(0.5, abs=0.05)


def test_monitor_judges_the_view_by_the_markers_where_their_colours_are_known() -> None:
    # A joint network that spreads its heat maps as wide in a clear view as covered (the wide set's: 0.32 to 0.36)
    # names no occlusion while the markers show; with fewer than half of them seen for three frames, it does.
    m = SensorMonitor(MonitorConfig(keypoint_spread_max=0.336, occluded_frames=3), DT)
    for k in range(4):  # wide heat maps, 6 of 8 markers seen: a clear view
        assert m.check(_obs(k / 30, _scene(k % 2)), 0.0, 0.36, seen_fraction=0.75) is None
    faults = [m.check(_obs(0.2 + k / 30, _scene(k % 2)), 0.0, 0.30, seen_fraction=0.25) for k in range(3)]
    assert faults[:2] == [None, None] and "25% of its markers seen" in faults[2] and "does not show the joints" in faults[2]
    assert m.check(_obs(0.333, _scene(1)), 0.0, 0.36, seen_fraction=0.75) is None


def test_a_covered_marker_is_not_seen_where_its_keypoint_lands() -> None:
    from perception.force.keypoints import markers_seen

    rng = np.random.default_rng(0)
    palette = np.array([[1.0, 0.1, 0.1], [1.0, 0.85, 0.0], [0.1, 0.45, 1.0], [1.0, 0.0, 1.0]])
    uv = np.array([[0.2, 0.2], [0.5, 0.45], [0.55, 0.6], [0.8, 0.8]])
    image = np.full((128, 128, 3), (140, 120, 110), np.uint8)  # a dull table
    for (u, v), rgb in zip(uv, palette):
        x, y = int(u * 128), int(v * 128)
        image[y - 2:y + 3, x - 2:x + 3] = (rgb * 200).astype(np.uint8)
    assert markers_seen(image, uv, palette).all()
    darker = np.clip(image * 0.7 + rng.normal(0, 3, image.shape), 0, 255).astype(np.uint8)  # exposure, read noise
    assert markers_seen(darker, uv + 2 / 128, palette).all()  # and a keypoint 2 px off its marker
    covered = image.copy()
    covered[38:90, 38:90] = (96, 80, 70)  # the middle 40 % covered, in the occlusion fault's grey
    assert markers_seen(covered, uv, palette).tolist() == [True, False, False, True]
    assert not markers_seen(image, uv[[1, 0, 3, 2]], palette).any()  # another marker's colour is not this one's
    assert not markers_seen(image, np.full((4, 2), np.nan), palette).any()
