"""The force observer: a Kalman filter over a force source, contact and slip detection, sensor checks.

One `ForcePipeline` per run turns each observation into a `ForceEstimate`:

    raw estimate (camera rate) -> sensor checks -> Kalman filter (control rate) -> contact -> slip
         `-> keypoints -> joint angles (fitted, camera rate) -> deflection from phi(P) ------'
                                          `-> physics estimate (spring law, statics) -'  (fused when `Fusion` says)

The filter's state is the grip force and its rate. Between camera frames, and when a frame is
missing, it only predicts; in contact the prediction follows the measured pressure through the
grip's force-per-pressure gain, with that gain's own uncertainty. Each measurement stream (the
network's, the physics estimate's) is gated on its own: one far outside the filter's innovation (a
gate in sigmas) or a NaN is not used; several in a row of one stream re-initialise the filter on it,
unless the other stream's last measurement fitted.

The fingers have no joint encoders: their angles are fitted to the joint network's keypoints
(`JointAngleEstimator`), once per wrist frame, and held between frames. A source that gives no
keypoints (the load cell) leaves the angles unknown, and contact is then judged on the force alone.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from perception.force.joint_angles import JointAngleEstimator, measured_palm
from perception.force.kalman import KalmanFilter, white_noise_q
from perception.force.keypoints import markers_seen, sink_rate_px_m
from perception.force.physics import NO_PHYSICS, GripStatics, PhysicsNoise, RestAngles
from perception.force.sources import HISTORY_TICKS, ForceEstimate, ForceSource, Recent
from sim_cell.bounds import Count, Fraction, NonNegative, Positive, PositiveFraction, Seconds, SecondsOrZero
from sim_cell.interface import GripperSpec, Observation


@dataclass(frozen=True)
class ObserverConfig:
    """The Kalman filter over the raw force estimate."""

    accel_noise_n_s2: Positive = 2.0  # white-noise force acceleration of the motion model (N/s^2)
    gain_n_per_pa: Positive = 1.5e-4  # grip force per pressure once in contact (N/Pa); measured 0.15 N/kPa in the cell
    gain_sigma: NonNegative = 0.0  # the gain's uncertainty, as a share of it: a pressure change in contact widens the
    # prediction by this share of what the gain adds, so that measurements that disagree with it are fused, not gated
    # out. 0 in the loop: at 0.5 the clean fragile bench lost two light grips (81.5 -> 74.1 %); the force data's
    # replay, whose profiles step the pressure at once, needs 0.5 (`app/force/estimators.py`)
    touch_sigma: NonNegative = 1.0  # out of contact a pressure rise may be the touch: the prediction widens by this
    # share of what the gain would add, so that the first frames of a touch are taken up, not averaged with the open
    # gripper's zeros; a steady pressure (the fingers waiting, carried) leaves the prediction tight
    gate_sigma: Positive = 4.0  # a measurement this many innovation sigmas off is an outlier (not used)
    max_rejects: Count = 4  # this many outliers in a row re-initialise the filter on the measurement
    initial_sigma_n: Positive = 0.05  # force uncertainty at the start, gripper open (N)
    floor_at_measurement: bool = True  # the reported variance never drops below the last measurement's own:
    # a learned estimator's error is mostly a bias that lasts a whole grasp, which averaging frames cannot remove
    weigh_by_jitter: bool = True  # a measurement that names its frame-to-frame share of the error (the network's) is
    # weighed by that share alone, the bias left to the floor above: weighed by its whole error, the filter took a
    # touch as noise and lagged it by 0.2 to 0.3 s, while the true force rose past 0.5 N (a strawberry, 0.8 N limit)


@dataclass(frozen=True)
class ContactConfig:
    """Contact from the filtered force and the joints' deflection from their free rest angles.

    With the joint angles unknown (a source without keypoints: the load cell) contact is on above
    `force_on_n` and off below `force_off_n`: the deflection test is there to stop a learned estimate's
    false contacts, and a force measured directly has none to stop (the load cell's noise, 0.01 N, is an
    eighth of `force_on_n`). Waiting for `force_strong_n` instead would let the ramp run up to 0.3 N first,
    which is the weakest fragile object's break force."""

    force_on_n: NonNegative = 0.08  # filtered force above this ... (N)
    deflection_on_rad: NonNegative = 0.018  # ... with the joints held this far from phi(P) on average: contact (rad)
    force_strong_n: NonNegative = 0.3  # filtered force above this is contact whatever the joints say (N)
    force_off_n: NonNegative = 0.04  # contact ends below this force ... (N)
    deflection_off_rad: NonNegative = 0.012  # ... and this deflection (rad)
    # The deflection thresholds are set on the angles fitted to the joint network's keypoints, whose error
    # dwarfs the true angles' (0.012 / 0.014 / 0.006 rad were set on those). Measured on the fragile suite with
    # the fingers free: 5.9 % of the frames read above 0.018 rad, 0.3 % above 0.04 (the true angles: 1.7 %,
    # 0.3 %); in 0.3-1 N grips 76 % read above 0.018 and 49 % above 0.04. The joints alone never start contact
    # (once on, the deflection still holds it, with the force, until both fall): a rule that took 0.04 rad alone as
    # contact fired on fits thrown off by an object hiding markers, most of the loop's false contacts on the unseen
    # objects (`calibrate force`: 9.5 % of no-contact frames, 2.1 % without it), and the fragile bench did not need it
    # (every outcome the same without it; README). The `physics` source, which reads low, leaned on it: its recall
    # fell without it (97.6 / 98.2 to 70.7 / 75.7 %)


@dataclass(frozen=True)
class SlipConfig:
    """Slip: the object moving against the fingers, seen as a shift of the object's patch in the wrist image."""

    patch: tuple[Fraction, Fraction, Fraction, Fraction] = (0.39, 0.72, 0.33, 0.67)  # rows, cols as fractions: between the fingers
    settle_s: SecondsOrZero = 0.4  # the reference patch is taken once contact has lasted this long (s)
    shift_px: Positive = 1.5  # the patch moved this far (px) since the reference: slip. As read by OpenCV 5.1's phase
    # correlation, which reads half a pixel each way for no shift at all (`sunk_px` takes it off; this does not): met by
    # 0.9 px of true motion down or right, 1.9 px up or left; the thresholds were chosen on the slip bench so
    down_only: bool = False  # count only the patch's shift down the image (the object sliding out under its weight),
    # for a camera that sees the held object hang below the head: a two-plate grip lets it swing sideways about the
    # plates' axis, which is no slip
    min_response: Fraction = 0.0  # a phase correlation weaker than this (0..1) matched nothing: no evidence either way;
    # 0 takes every match
    changed_by: Fraction = 0.0  # the match weakening by this share of its first one since the reference: the patch
    # changed, a slip the shift misses (a plain object sliding between the fingers shows its edges, not its face, and
    # the fingers' own edges hold the shift near zero); 0: off
    squeeze_retake: Fraction = 0.0  # the grip force risen this share over the reference's: the squeeze reshaped the
    # object's face (a soft object dents deeper), and the reference is taken again, no slip; 0: off
    in_view_response: Fraction = 0.5  # a frame whose phase correlation with the contact's first reference is at least
    # this strong still shows the held object between the fingers, in contact or not (`SlipDetector.in_view`).
    # Measured with OriGripNet: held 0.96 to 1.07 (the wafer in the clean cell, the meringue in the real world's noisy
    # camera), 0.02 to 0.24 within 0.2 s of the object leaving the fingers
    sink_response: Fraction = 0.8  # the view's match at least this share of its first one: the patch is the held one,
    # shifted, and its shift down the image is how far the object sank in the fingers (`SlipDetector.sunk_px`); weaker,
    # the patch changed (a large or fast slip) and its shift says little. Measured: quiet carries and a false slip read
    # -0.5 to +0.1 mm of a -0.1 to 0.6 mm sink; `bench slip`'s pulls (12 to 20 mm) fell under it in the first frame


@dataclass(frozen=True)
class MonitorConfig:
    """Checks on the sensors behind the estimate: camera frames and the pressure sensor."""

    frame_stale_s: Seconds = 0.25  # no new wrist frame for this long: the camera is lost (s)
    frozen_frames: Count = 3  # this many identical wrist frames while the pressure or the arm moves: frozen image
    pressure_bias_pa: Positive = 6e3  # measured pressure this far from the regulator's expected response, on median (Pa)
    pressure_noise_pa: Positive = 2.5e3  # sensor noise estimated from the reading's second differences above this (Pa)
    pressure_window_s: Seconds = 0.3  # window of the pressure checks (s)
    regulator_tau_s: Seconds = 0.08  # the pressure regulator's datasheet lag (s) ...
    regulator_rate_pa_s: Positive = 150e3  # ... and slew rate (Pa/s): what the reading should follow
    keypoint_spread_max: PositiveFraction = 0.336  # the joint network's heat maps more diffuse than this (fraction of the image),
    # or than the design's measured clear-view level where that is higher (`gripcell calibrate force` records it):
    # it cannot see the joints. Measured on the fragile scenario: 0.28-0.32 in clear views, 0.35-0.37 with the
    # middle 60 % of the image covered
    markers_seen_min: Fraction = 0.5  # where the design's markers have colours, a fresh frame in which fewer than this
    # fraction of them show where the joint network puts them (`keypoints.markers_seen`) looks occluded, and the heat
    # maps' spread is not judged: a joint network trained on many shapes spreads its heat maps as wide in a clear view
    # (0.32 to 0.36) as with the middle 60 % covered (0.34 to 0.36). Seen in a clear view: origami3 6 of 8 in every
    # frame, origami2 4 of 6 (3 in 3 % of the real world's frames); covered, 2 of 8 and 2 to 4 of 6
    # (tests/e2e/test_fragile_loop.py, test_the_wrist_view_is_judged_by_the_markers_the_joint_network_finds)
    occluded_frames: Count = 3  # ... in this many fresh frames in a row: a level set at a clear view's 99.5th
    # percentile is crossed by one frame in 200 of a clear view, several times a grasp at 30 frames a second (the
    # real-world fragile bench aborted 3 of 27 grips on single frames at 0.336-0.337, their estimates within 0.07 N)


@dataclass(frozen=True)
class PipelineConfig:
    """Everything between the raw force source and the controller."""

    observer: ObserverConfig = field(default_factory=ObserverConfig)
    contact: ContactConfig = field(default_factory=ContactConfig)
    slip: SlipConfig = field(default_factory=lambda: SlipConfig(changed_by=0.2, squeeze_retake=0.15))  # quiet
    # carries hold the match at 0.90 to 0.95; a 6 mm slip of a plain box between the fingers dropped it to 0.6 with its
    # shift under a pixel. A soft object's dent deepening as the hold squeezed on from 1.3 to 2.5 N dropped it to 0.80
    # twice (soft-sponge, seed 0): each a false slip raising the target, from 1.5 to 2.7 N of a 3 N limit
    monitor: MonitorConfig = field(default_factory=MonitorConfig)


@dataclass
class _Tick:
    """One control tick of the observer: its stamp (s), the model's input (N/Pa times Pa), the pressure rise out of
    contact (Pa), its estimate then."""

    stamp_s: float
    u: float
    rise: float
    x: np.ndarray
    P: np.ndarray


class ForceObserver:
    """Kalman filter on [force (N), force rate (N/s)], predicted every tick, updated on fresh frames."""

    def __init__(self, config: ObserverConfig, dt_s: float) -> None:
        self.config = config
        self.dt_s = dt_s
        self.kf = KalmanFilter(F=np.array([[1.0, dt_s], [0.0, 1.0]]), H=np.array([[1.0, 0.0]]),
                               B=np.array([[config.gain_n_per_pa], [0.0]]),
                               Q=white_noise_q(dt_s, config.accel_noise_n_s2**2), x=np.zeros((2, 1)),
                               P=np.diag([config.initial_sigma_n**2, 1.0]))
        self.rejects = [0, 0]  # outliers in a row, per measurement stream (the network's, the physics')
        self._accepted = [False, False]  # whether each stream's last measurement was fused
        self.rejected_total = 0
        self._ticks: deque[_Tick] = deque(maxlen=HISTORY_TICKS)  # the last ticks' inputs and estimates, for late
        # measurements

    @property
    def value_n(self) -> float:
        return float(self.kf.x[0, 0])

    @property
    def variance_n2(self) -> float:
        return float(self.kf.P[0, 0])

    def predict(self, pressure_step_pa: float, in_contact: bool, stamp_s: float | None = None) -> None:
        """One control tick of the motion model; in contact the force follows the pressure change (Pa), out of it a
        pressure rise may be the touch (`touch_sigma`). With the tick's stamp (s), the tick is kept for a measurement
        of it that arrives later (`update`)."""
        u, rise = (pressure_step_pa, 0.0) if in_contact else (0.0, max(pressure_step_pa, 0.0))
        self._step(u, rise)
        if stamp_s is not None:
            self._ticks.append(_Tick(stamp_s, u, rise, self.kf.x.copy(), self.kf.P.copy()))

    def update(self, z_n: float, variance_n2: float, stamp_s: float | None = None, stream: int = 0,
               jitter_n2: float | None = None) -> bool:
        """Fuse one measurement (N) of the given variance (N^2); False if it was gated out.

        jitter_n2: the share of the variance that changes from frame to frame (N^2), which the update weighs the
        measurement by; the gate judges it on its whole variance. None: all of it.

        stream: which measurement it is (0 the network's, 1 the physics'): each is gated on its own outliers, so a
        stream that fails (reads far off for a while) is left out and re-initialises nothing while the other fits.

        stamp_s: when it was measured (s). A measurement of a tick kept by `predict` before the last (a camera frame
        is a period old when it arrives) is fused into the estimate of that tick, and the ticks since are predicted
        again from it, with the pressure steps they had: the delay does not lag the estimate."""
        ticks = self._ticks
        back = next((i for i in range(len(ticks) - 2, -1, -1) if abs(ticks[i].stamp_s - stamp_s) < 1e-9), None) \
            if stamp_s is not None and ticks and stamp_s < ticks[-1].stamp_s else None
        if back is None:
            fused = self._fuse(z_n, variance_n2, stream, jitter_n2)
            if ticks:
                ticks[-1].x, ticks[-1].P = self.kf.x.copy(), self.kf.P.copy()
            return fused
        self.kf.x, self.kf.P = ticks[back].x.copy(), ticks[back].P.copy()
        fused = self._fuse(z_n, variance_n2, stream, jitter_n2)
        ticks[back].x, ticks[back].P = self.kf.x.copy(), self.kf.P.copy()
        for tick in list(ticks)[back + 1:]:
            self._step(tick.u, tick.rise)
            tick.x, tick.P = self.kf.x.copy(), self.kf.P.copy()
        return fused

    def _step(self, u: float, rise_pa: float = 0.0) -> None:
        """One tick of the motion model with the force-per-pressure input u (Pa), the gain's own uncertainty in it, and
        out of contact a pressure rise (Pa) that the force may follow (a touch)."""
        self.kf.predict(u=np.array([[u]]))
        c = self.config
        self.kf.P[0, 0] += (c.gain_sigma * c.gain_n_per_pa * u) ** 2 + (c.touch_sigma * c.gain_n_per_pa * rise_pa) ** 2
        self._clamp()

    def _fuse(self, z_n: float, variance_n2: float, stream: int, jitter_n2: float | None = None) -> bool:
        if not (np.isfinite(z_n) and np.isfinite(variance_n2)):
            self._reject(stream)
            return False
        r = max(variance_n2, 1e-6)
        by_jitter = self.config.weigh_by_jitter and jitter_n2 is not None and np.isfinite(jitter_n2)
        weigh = max(min(jitter_n2, r), 1e-6) if by_jitter else r
        innovation = z_n - self.value_n
        if innovation**2 > self.config.gate_sigma**2 * (self.variance_n2 + r):
            if self._reject(stream) and not self._accepted[1 - stream]:  # no other stream agrees with the filter
                self.kf.x = np.array([[z_n], [0.0]])
                self.kf.P = np.diag([r, 1.0])
                self._accepted[stream] = True  # the filter now stands on it
            return False
        self.rejects[stream] = 0
        self._accepted[stream] = True
        self.kf.update(np.array([[z_n]]), R=np.array([[weigh]]))
        self._clamp()
        return True

    def _reject(self, stream: int) -> bool:
        self._accepted[stream] = False
        self.rejects[stream] += 1
        self.rejected_total += 1
        if self.rejects[stream] >= self.config.max_rejects:
            self.rejects[stream] = 0
            return True
        return False

    def _clamp(self) -> None:
        if self.kf.x[0, 0] < 0.0:  # grip force is a compression
            self.kf.x[0, 0] = 0.0
            self.kf.x[1, 0] = max(self.kf.x[1, 0], 0.0)


class ContactDetector:
    """Contact with hysteresis: on from the force and the joints together (or a strong force), off when both fall."""

    def __init__(self, config: ContactConfig) -> None:
        self.config = config
        self.contact = False

    def update(self, force_n: float, deflection_rad: float | None) -> bool:
        """Contact now, from the filtered force (N) and the mean deflection (rad); None: joint angles unknown."""
        c = self.config
        if deflection_rad is None:
            self.contact = force_n > (c.force_off_n if self.contact else c.force_on_n)
        elif self.contact:
            self.contact = force_n > c.force_off_n or deflection_rad > c.deflection_off_rad
        else:
            self.contact = (force_n > c.force_on_n and deflection_rad > c.deflection_on_rad) or force_n > c.force_strong_n
        return self.contact


class SlipDetector:
    """The object's patch in the wrist image, tracked by phase correlation against a reference taken in a settled grip.

    The camera rides on the palm, so a held object stays put in its image: a shift is the object
    moving against the fingers. After each slip the reference is taken again."""

    def __init__(self, config: SlipConfig) -> None:
        self.config = config
        self._reference: np.ndarray | None = None
        self._window: np.ndarray | None = None  # Hanning window of the patch's size
        self._contact_since: float | None = None
        self._first_response: float | None = None  # the first match's strength against the reference
        self._reference_n = 0.0  # the grip force when the reference was taken (N)
        self._held: np.ndarray | None = None  # the first reference of the last contact, kept through its loss: what
        # `in_view` matches
        self.in_view: bool | None = None  # the object is still in view; None: no reference yet. Once False, False for
        # the grasp (the pipeline's life): an object that left the fingers does not come back by itself, a noisy frame
        # near the threshold must not stand in for it, and a false contact on the empty fingers after a fall must not
        # take their view for the object's (the view check is then spent, and a loss of contact is a loss as before)
        self.events = 0
        self._held_first: float | None = None  # the view's first match strength against `_held`
        self.sunk_px: float | None = None  # how far the held object hangs lower in the image than in the contact's
        # first reference (px, down the image), by the view's match; None: cannot tell (no reference yet, or a match
        # too weak to measure it by: `sink_response`). Once None after a reference, None for the grasp; a later
        # contact's first reference carries on from what the one before measured
        self._sunk_before_px = 0.0  # what the references before the newest measured (px)
        self._zero_dy_px = 0.0  # what the phase correlation reads down the image for no shift at all at the patch's size
        # (px): OpenCV 5.1's reads half a pixel either way for a patch against itself, whatever it shows

    def update(self, rgb: np.ndarray | None, contact: bool, now_s: float, force_n: float | None = None) -> bool:
        """True when this frame shows a slip; force_n: the grip force estimate (N), for `squeeze_retake`. Sets `in_view`
        from the frame too."""
        patch = self._patch(rgb) if rgb is not None and (contact or self._held is not None) else None
        match = self._view(patch)
        if not contact:
            self._reference, self._contact_since, self._first_response = None, None, None
            return False
        self._contact_since = now_s if self._contact_since is None else self._contact_since
        if patch is None or now_s - self._contact_since < self.config.settle_s:
            return False
        if self._reference is None or self._squeezed_on(force_n):
            self._take_reference(patch, force_n)
            return False
        held = match is not None and self._reference is self._held  # the view's match is this one: made once
        (dx, dy), response = match if held else cv2.phaseCorrelate(self._reference, patch, self._window)
        first = self._first_response = response if self._first_response is None else self._first_response
        changed = self.config.changed_by > 0 and response < (1.0 - self.config.changed_by) * first
        if not changed and self.config.min_response > 0 and response < self.config.min_response:
            return False
        shift = dy if self.config.down_only else np.hypot(dx, dy)
        if shift > self.config.shift_px or changed:
            self._take_reference(patch, force_n)
            self.events += 1
            return True
        return False

    def _view(self, patch: np.ndarray | None) -> tuple[tuple[float, float], float] | None:
        """Whether this frame's patch still shows the last contact's first reference (`in_view`), and the phase
        correlation that says so (shift (px), response); no frame leaves it as it was (None). The camera rides on the
        palm, so a held object stays where its reference saw it, in contact or not, and one that is gone shows the
        world below instead."""
        if patch is None or self._held is None or self.in_view is False:
            return None
        match = cv2.phaseCorrelate(self._held, patch, self._window)
        self.in_view = match[1] >= self.config.in_view_response
        first = self._held_first = match[1] if self._held_first is None else self._held_first
        measured = self.in_view and self.sunk_px is not None and match[1] >= self.config.sink_response * first
        self.sunk_px = self._sunk_before_px + float(match[0][1]) - self._zero_dy_px if measured else None
        return match

    def _take_reference(self, patch: np.ndarray, force_n: float | None) -> None:
        """This patch and the grip force now as what later frames are matched and squeezes are measured against."""
        if self._reference is None:  # this contact's first: one taken again at a slip may already be of the empty
            # fingers (a pulled object fell while the estimate still read it held, and its fall read as slips); a later
            # contact's replaces it while the view has not failed (one before the grip saw no object)
            self._held, self._held_first = patch, None
            self.sunk_px = 0.0 if self.in_view is None else self.sunk_px  # the grasp's first: nothing sunk yet
            self._sunk_before_px = self.sunk_px or 0.0
            self.in_view = True if self.in_view is None else self.in_view
        self._reference, self._first_response = patch, None
        self._reference_n = force_n if force_n is not None else 0.0

    def _squeezed_on(self, force_n: float | None) -> bool:
        share = self.config.squeeze_retake
        return share > 0 and force_n is not None and force_n > (1.0 + share) * self._reference_n

    def _patch(self, rgb: np.ndarray) -> np.ndarray:
        h, w = rgb.shape[:2]
        r0, r1, c0, c1 = self.config.patch
        gray = cv2.cvtColor(rgb[int(r0 * h):int(r1 * h), int(c0 * w):int(c1 * w)], cv2.COLOR_RGB2GRAY).astype(np.float64)
        if self._window is None or self._window.shape != gray.shape:
            self._window = cv2.createHanningWindow(gray.shape[::-1], cv2.CV_64F)
            self._zero_dy_px = cv2.phaseCorrelate(self._window, self._window, self._window)[0][1]
        return gray


class SensorMonitor:
    """Names a sensing fault when one shows: the camera lost or frozen, the pressure sensor biased or noisy,
    or a wrist image in which the joint network cannot find the joints (occluded)."""

    def __init__(self, config: MonitorConfig, dt_s: float) -> None:
        self.config = config
        window = max(2, int(round(config.pressure_window_s / dt_s)))
        self._dt_s = dt_s
        self._residuals: deque[float] = deque(maxlen=window)  # reading less the expected response (Pa)
        self._readings: deque[float] = deque(maxlen=window)
        self.expected_pa = 0.0  # the regulator's response to the commands, by its datasheet (Pa)
        self._last_frame_s: float | None = None
        self._last_rgb: np.ndarray | None = None
        self._frame_pressure_pa = 0.0  # the pressure reading at the last wrist frame (Pa)
        self._same = 0
        self._blind: str | None = None  # what the last fresh frame showed, when it looked occluded ...
        self._blind_run = 0  # ... and how many fresh frames in a row did

    @property
    def doubtful(self) -> bool:
        """The last fresh frame looked occluded (too few markers seen, or heat maps too wide), not yet for
        `occluded_frames`. Its force and its image are left out (not fused, no slip judged on it), the grip goes on."""
        return self._blind is not None

    def check(self, obs: Observation, command_pa: float, keypoint_spread: float | None,
              spread_max: float | None = None, fresh: bool = True, seen_fraction: float | None = None) -> str | None:
        """The first fault that shows, or None; keypoint_spread: this frame's median heat-map spread (None: the source
        gives none); fresh: whether the frame is new (a held one is not judged again); spread_max: the design's own
        clear-view level, measured, which raises the configured one where it is higher (origami2's network spreads
        its heat maps wider than origami3's); seen_fraction: the fraction of the markers that showed where the joint
        network put them (None: no marker colours to look for), which judges the view in the spread's place. Every
        check sees every tick, whichever fault shows first."""
        level = max(spread_max or 0.0, self.config.keypoint_spread_max)
        faults = (self._camera(obs), self._pressure(obs, command_pa),
                  self._occluded(keypoint_spread, level, fresh, seen_fraction))
        return next((f for f in faults if f is not None), None)

    def _camera(self, obs: Observation) -> str | None:
        c = self.config
        if obs.wrist is not None:
            pressure_moved = abs(self.expected_pa - self._frame_pressure_pa) > 500.0
            moving = self._last_rgb is not None and (np.abs(obs.arm_qd).max() > 0.01 or pressure_moved)
            self._frame_pressure_pa = obs.pressure_measured_pa
            same = self._last_rgb is not None and np.array_equal(obs.wrist.rgb, self._last_rgb)
            self._same = self._same + 1 if same and moving else 0
            self._last_rgb, self._last_frame_s = obs.wrist.rgb, obs.stamp_s
        if self._last_frame_s is not None and obs.stamp_s - self._last_frame_s > c.frame_stale_s:
            return f"camera frames missing for {obs.stamp_s - self._last_frame_s:.2f} s"
        if self._same >= c.frozen_frames:
            return f"wrist image frozen ({self._same + 1} identical frames while the cell moved)"
        return None

    def _pressure(self, obs: Observation, command_pa: float) -> str | None:
        c = self.config
        step = (command_pa - self.expected_pa) * min(self._dt_s / c.regulator_tau_s, 1.0)
        limit = c.regulator_rate_pa_s * self._dt_s
        self.expected_pa += float(np.clip(step, -limit, limit))
        self._residuals.append(obs.pressure_measured_pa - self.expected_pa)
        self._readings.append(obs.pressure_measured_pa)
        if len(self._residuals) < self._residuals.maxlen:
            return None
        bias = float(np.median(self._residuals))
        if abs(bias) > c.pressure_bias_pa:
            return f"pressure sensor off the regulator's response by {bias / 1000:+.1f} kPa (biased)"
        noise = float(np.std(np.diff(self._readings, 2)) / np.sqrt(6.0))  # the delivered pressure itself is smooth
        if noise > c.pressure_noise_pa:
            return f"pressure sensor noisy ({noise / 1000:.1f} kPa)"
        return None

    def _occluded(self, spread: float | None, spread_max: float, fresh: bool, seen: float | None) -> str | None:
        """Judged on each fresh frame, over the last `occluded_frames`, and kept until the next one; a fresh frame
        without keypoints (a NaN estimate) breaks the run."""
        if fresh:
            blind = None
            if seen is not None:  # the markers judge the view where their colours are known ...
                if seen < self.config.markers_seen_min:
                    blind = f"{seen:.0%} of its markers seen where the joint network puts them"
            elif spread is not None and spread > spread_max:  # ... else the heat maps' spread
                blind = f"heat maps {spread:.2f} of the image wide"
            self._blind = blind
            self._blind_run = self._blind_run + 1 if blind is not None else 0
        if not self.doubtful or self._blind_run < self.config.occluded_frames:
            return None
        return f"wrist image does not show the joints ({self._blind}: occluded?)"


@dataclass(frozen=True)
class Fusion:
    """Which measurements of a source's frame the Kalman filter fuses: the network's force, the physics estimate's
    (the joints' deflection through the spring law, `perception.force.physics`), or both."""

    network: bool = True  # the source's own value (OriGripNet's, the load cell's)
    physics: bool = False  # the grip force the fitted joint angles give (needs a source that gives keypoints)
    noise: PhysicsNoise | None = None  # the physics estimate's error model (the shipped joint network's)


class ForcePipeline:
    """A force source behind the monitor, the Kalman filter, contact and slip detection: one estimate per tick.

    The physics estimate is made on every frame with keypoints (for the record, `physics_n`), and fused only when
    `fusion.physics` says so; each measurement is gated on its own, so one failing leaves the other in."""

    def __init__(self, source: ForceSource, gripper: GripperSpec, dt_s: float, config: PipelineConfig | None = None,
                 fusion: Fusion | None = None) -> None:
        self.source = source
        self.name = source.name
        self.fusion = fusion or Fusion()
        self.rest = RestAngles(gripper)
        self.config = config or PipelineConfig()
        self.observer = ForceObserver(self.config.observer, dt_s)
        self.contact = ContactDetector(self.config.contact)
        self.slip = SlipDetector(self.config.slip)
        self.monitor = SensorMonitor(self.config.monitor, dt_s)
        self._marker_rgb = np.asarray(gripper.marker_rgb, float).reshape(-1, 3)  # what the view check looks for
        self.joints = JointAngleEstimator(gripper) if gripper.chain is not None else None
        self.statics = GripStatics(gripper, self.fusion.noise) if gripper.spring is not None and gripper.chain else None
        self.physics = NO_PHYSICS  # the last frame's physics estimate
        self.finger_q: np.ndarray | None = None  # joint angles last fitted to a wrist frame's keypoints (rad)
        self.fit_residual_px = float("nan")  # that fit's RMS reprojection residual (px)
        self._fit_stamp: float | None = None  # the stamp of the keypoints behind finger_q (s)
        self._last_stamp: float | None = None
        self._last_pressure: float | None = None
        self.command_pa = 0.0  # the pressure command last sent, for the sensor checks (Pa)
        self._recent = Recent()  # the last ticks' readings, for the frame a camera period old
        self._dt_s = dt_s
        self._sink_rate_px_m = 0.0  # how far down the wrist image the fingers' middle moves per metre it sinks (px/m)

    def _markers_seen(self, raw: ForceEstimate, obs: Observation) -> np.ndarray | None:
        """Which of the design's markers (K,) bool show their colour where this frame's keypoints are; None without
        marker colours, keypoints or the frame."""
        if not len(self._marker_rgb) or raw.keypoints_uv is None or obs.wrist is None or \
                obs.wrist.stamp_s != raw.stamp_s or len(raw.keypoints_uv) != len(self._marker_rgb):
            return None
        return markers_seen(obs.wrist.rgb, raw.keypoints_uv, self._marker_rgb)

    def _marker_weight(self, raw: ForceEstimate, seen: np.ndarray | None) -> np.ndarray | None:
        """1 for each keypoint the fit may use, 0 for one whose marker was not seen (K,); None: all. The markers'
        colours decide where the design has them (the view check's own answer, marker by marker), else the heat
        maps' spread (`PhysicsNoise.marker_weight`)."""
        if seen is not None:
            return seen.astype(float)
        return self.statics.noise.marker_weight(raw.keypoint_spreads) if self.statics is not None else None

    def update(self, obs: Observation, command_pa: float) -> ForceEstimate:
        """This tick's estimate; command_pa: the pressure command last sent (Pa), for the sensor checks."""
        self.command_pa = command_pa
        self._recent.add(obs)
        raw = self.source.update(obs)
        if raw.pressure_pa is not None:  # an open-loop source: nothing to filter
            return raw
        fresh = self._last_stamp is None or raw.stamp_s > self._last_stamp
        marks = self._markers_seen(raw, obs) if fresh else None
        fault = self.monitor.check(obs, self.command_pa, raw.keypoint_spread, raw.keypoint_spread_max, fresh,
                                   None if marks is None else float(marks.mean()))
        if self.fusion.network and not np.isfinite(raw.value_n):
            fault = fault or "force estimate is not a number"
        # The regulator's expected response to the commands drives the model: the sensor's noise would
        # enter the prediction every tick, and a faulty sensor would steer it.
        pressure = self.monitor.expected_pa
        step = 0.0 if self._last_pressure is None else pressure - self._last_pressure
        self._last_pressure = pressure
        self.observer.predict(step, self.contact.contact, obs.stamp_s)
        doubtful = self.monitor.doubtful  # a frame that may be occluded is not used: its keypoints leave the angles
        # as they were, its force is not fused, no slip is judged on its image
        fitted = not doubtful and self._fit(raw, obs, step / self._dt_s, marks)
        seen = fault is None and not doubtful
        if fresh and seen and self.fusion.network:
            self.observer.update(raw.value_n, raw.variance_n2, raw.stamp_s, stream=0, jitter_n2=raw.jitter_variance_n2)
        if fitted and seen and self.fusion.physics and np.isfinite(self.physics.value_n):
            self.observer.update(self.physics.value_n, self.physics.variance_n2, raw.stamp_s, stream=1)
        self._last_stamp = raw.stamp_s
        return self._estimate(raw, obs, pressure, fault, seen)

    def _estimate(self, raw: ForceEstimate, obs: Observation, pressure_pa: float, fault: str | None,
                  seen: bool) -> ForceEstimate:
        """This tick's estimate from the filter, the variance floors, contact and slip (judged on the frame if seen:
        no fault, not doubtful)."""
        value, variance = self.observer.value_n, self.observer.variance_n2
        if self.config.observer.floor_at_measurement:
            variance = max(variance, self._floor(raw.variance_n2, self.physics.variance_n2))
        deflection = None if self.finger_q is None else self.rest.deflection(self.finger_q, pressure_pa)
        contact = self.contact.update(value, 0.0 if not self.rest.tabulated else deflection)
        if contact and raw.contact_variance_n2 is not None:
            variance = max(variance, self._floor(raw.contact_variance_n2, self.physics.variance_n2))
        gripping = contact and self.command_pa > 0.0  # vented fingers hold nothing: a contact read while they come
        # down open (the lstm's reading drifting off zero above the object) took the empty fingers' view for the
        # held object's, and the view check and the sink were spent for the grasp (the bottle, real world, seed 0)
        slip = self.slip.update(obs.wrist.rgb if obs.wrist is not None and seen else None, gripping, obs.stamp_s,
                                value)
        sunk = self._sunk_m(obs)  # none told through a fault or a doubtful frame: the object may sink unseen there
        return replace(raw, value_n=value, variance_n2=variance, contact=contact, in_view=self.slip.in_view if seen else None,
                       raw_n=raw.value_n if self.fusion.network else float("nan"), slip=slip, fault=fault,
                       physics_n=self.physics.value_n, sunk_m=sunk if seen else None,
                       jitter_variance_n2=None)  # the frame's jitter is not the filter's

    def _sunk_m(self, obs: Observation) -> float | None:
        """The slip detector's sink (px) as metres at the fingers' middle, where the held object sits (m); None where
        it cannot tell. The object's face is nearer the camera than the middle, so this reads a little more than it
        sank."""
        if obs.wrist is not None:  # the fingers' middle where the frame was taken
            then = self._recent.at_frame(obs)
            self._sink_rate_px_m = sink_rate_px_m(obs.wrist, np.array(then.tcp_pose.position))
        if self.slip.sunk_px is None or self._sink_rate_px_m <= 0.0:
            return None
        return self.slip.sunk_px / self._sink_rate_px_m

    def _floor(self, network_n2: float, physics_n2: float) -> float:
        """The variance (N^2) the estimate never drops under: what the measurements fused give together, each known
        only to its own error (a learned estimate's error is mostly a bias that lasts a grasp)."""
        parts = [v for v, used in ((network_n2, self.fusion.network), (physics_n2, self.fusion.physics))
                 if used and np.isfinite(v) and v > 0]
        return 1.0 / sum(1.0 / v for v in parts) if parts else 0.0

    def _fit(self, raw: ForceEstimate, obs: Observation, pressure_rate_pa_s: float, marks: np.ndarray | None) -> bool:
        """Fit the joint angles (fingers, joints) (rad) to the source's keypoints, once per wrist frame, and make the
        physics estimate from them; True when this tick did. Held between frames. Never the cell's own joint
        readings: the fluidic fingers have no encoders. marks: which markers this frame shows (`_markers_seen`); a
        keypoint whose marker it does not show leaves the fit."""
        fresh = raw.keypoints_uv is not None and raw.stamp_s != self._fit_stamp
        if self.joints is None or not fresh or obs.wrist is None or obs.wrist.stamp_s != raw.stamp_s:
            return False
        self._fit_stamp = raw.stamp_s
        then = self._recent.at_frame(obs)  # the arm's encoders (through its kinematics) and the pressure at the frame
        palm = measured_palm(then, self.joints.chain)
        seen = self._marker_weight(raw, marks)
        q, residual_px = self.joints.estimate(raw.keypoints_uv, obs.wrist, palm, self.finger_q, seen)
        if not np.isfinite(q).all():  # a frame the network found nothing in keeps the last angles
            self.physics = NO_PHYSICS
            return False
        self.finger_q, self.fit_residual_px = q, residual_px
        if self.statics is not None:
            cov = self.joints.covariance(q, obs.wrist, palm, self.statics.noise.keypoint_sigma_px, seen)
            self.physics = self.statics.estimate(q, cov, then.pressure_measured_pa, pressure_rate_pa_s)
        return True
