"""The planner's features against known answers (seed 001, sec. V)."""

from __future__ import annotations

import numpy as np
import pytest

from perception.grasp.features import (
    BINS,
    CONTEXT_SCALE_PX,
    EDGE_ANGLES_DEG,
    FEATURES,
    HIST_CHANNELS,
    IMAGE_CHANNELS,
    LOCAL_FEATURES,
    N_HIST,
    Fpfh,
    LinearScorer,
    ObjectMoments,
    PixelFeatures,
    RectangleFeatures,
    filter_bank,
    fpfh,
    fpfh_parts,
    fuzzy_histogram,
    fuzzy_memberships,
    image_channels,
    normals_and_curvature,
)
from perception.grasp.rect import GraspRect, angle_difference, cornell_match, iou, wrap_angle


def _fpfh(spfh: np.ndarray, weights: np.ndarray | None = None) -> Fpfh:
    """An FPFH of given SPFH (H, W, 33) over the whole frame, its neighbours' weights given (K, H, W) or none."""
    h, w = spfh.shape[:2]
    return Fpfh(spfh, np.zeros((24, h, w)) if weights is None else weights, (0, 0), (0, h, 0, w), (h, w))


def _grid(n: int = 41, spacing: float = 0.002) -> tuple[np.ndarray, np.ndarray]:
    r = (np.arange(n) - n // 2) * spacing
    return np.meshgrid(r, r)


def test_uniform_image_has_no_texture_and_one_bin():
    rgb = np.full((32, 32, 3), 120, np.uint8)
    chans = image_channels(rgb)
    assert chans.shape == (32, 32, 17)
    assert np.all(chans == 0.0)  # every filter responds the same everywhere: normalised to 0
    pixels = PixelFeatures(np.zeros((32, 32, HIST_CHANNELS), np.float32), _fpfh(np.zeros((32, 32, 33))),
                           np.zeros((32, 32, 3)))
    phi = RectangleFeatures(pixels).of([GraspRect(16, 16, 0.3, 12, 8)])[0]
    hist = phi[:3 * N_HIST].reshape(3, HIST_CHANNELS, BINS)
    assert np.allclose(hist[..., 0], 1.0) and np.allclose(hist[..., 1:], 0.0)


@pytest.mark.parametrize("angle_deg", [0.0, 30.0, 60.0, 90.0, 120.0, 150.0])
def test_step_edge_lights_the_filter_across_it(angle_deg):
    h = w = 64
    yy, xx = np.mgrid[:h, :w] - 31.5
    a = np.radians(angle_deg)
    y = ((xx * np.cos(a) + yy * np.sin(a)) > 0).astype(np.float32)  # the intensity steps along angle_deg
    edges = filter_bank(y)[..., 9:]
    on_edge = np.abs(xx * np.cos(a) + yy * np.sin(a)) < 1.0
    strongest = edges[on_edge].mean(axis=0)
    k = int(np.argmax(strongest))
    assert EDGE_ANGLES_DEG[k] == angle_deg
    assert strongest[(k + 2) % 6] < 0.5 * strongest[k] and strongest[(k - 2) % 6] < 0.5 * strongest[k]  # 60 deg off
    assert strongest[(k + 3) % 6] < 0.1 * strongest[k]  # along the edge: next to nothing (pixel steps)


def test_plane_normals_and_zero_curvature():
    x, y = _grid()
    z = 0.3 * x - 0.2 * y + 0.1
    normal, curvature = normals_and_curvature(np.stack([x, y, z], axis=-1))
    expected = np.array([-0.3, 0.2, 1.0]) / np.linalg.norm([-0.3, 0.2, 1.0])
    inner = (slice(5, -5), slice(5, -5))
    assert np.allclose(normal[inner], expected, atol=1e-6)
    assert np.all(curvature[inner] < 1e-8)


def test_sphere_normals_are_radial_and_curvature_matches_the_patch():
    x, y = _grid(spacing=0.001)
    radius = 0.05
    z = np.sqrt(radius**2 - x**2 - y**2)
    points = np.stack([x, y, z], axis=-1)
    normal, curvature = normals_and_curvature(points)
    inner = (slice(5, -5), slice(5, -5))
    radial = points / radius
    cos = np.sum(normal[inner] * radial[inner], axis=-1)
    assert np.degrees(np.arccos(np.clip(cos.min(), -1, 1))) < 1.0
    # at the pole the 7 x 7 patch is nearly a paraboloid: variance along the normal over the total
    s = (np.arange(7) - 3) * 0.001
    px, py = np.meshgrid(s, s)
    dz = (px**2 + py**2) / (2 * radius)
    expected = dz.var() / (px.var() + py.var() + dz.var())
    assert curvature[20, 20] == pytest.approx(expected, rel=0.05)
    assert curvature[20, 20] > 1e3 * 1e-9


def test_fpfh_histograms_are_normalised_and_flat_on_a_plane():
    x, y = _grid(21)
    points = np.stack([x, y, np.zeros_like(x)], axis=-1)
    normal, _ = normals_and_curvature(points)
    h = fpfh(points, normal)
    assert h.shape == (21, 21, 33)
    assert np.allclose(h[..., :11].sum(-1), 1.0) and np.allclose(h[..., 11:22].sum(-1), 1.0)
    # on a plane every pair has alpha = phi = theta = 0: one bin per histogram
    assert np.allclose(h[10, 10].max(), 1.0) and (h[10, 10] > 0).sum() == 3


def test_a_linear_map_of_the_fpfh_is_made_without_its_33_maps():
    """On a bumpy surface, inside a box: `Fpfh.dot` gives the maps' product with the weights, and zero outside."""
    x, y = _grid(41)
    points = np.stack([x, y, 0.01 * np.sin(x * 300) * np.cos(y * 200)], axis=-1)
    normal, _ = normals_and_curvature(points)
    parts = fpfh_parts(points, normal, (5, 30, 0, 41))
    v = np.random.default_rng(2).normal(size=33)
    assert np.allclose(parts.dot(v), parts.maps @ v.astype(np.float32), rtol=0.0, atol=1e-5)
    assert parts.maps[5:30].any() and not parts.dot(v)[30:].any() and not parts.maps[:5].any()


def test_fuzzy_histogram_conserves_mass_and_splits_linearly():
    values = np.random.default_rng(0).uniform(0, 1, 1000)
    assert fuzzy_histogram(values).sum() == pytest.approx(1.0)
    assert np.allclose(fuzzy_memberships(np.array([3 / 14]))[0], np.eye(BINS)[3])
    half = fuzzy_memberships(np.array([3.5 / 14]))[0]
    assert half[3] == pytest.approx(0.5) and half[4] == pytest.approx(0.5) and half.sum() == pytest.approx(1.0)
    shifted = fuzzy_histogram(values + 1e-4) - fuzzy_histogram(values)
    assert np.abs(shifted).sum() < 0.01  # a small change in the input makes a small change


def test_linear_scorer_equals_the_explicit_dot_product():
    rng = np.random.default_rng(1)
    fp = _fpfh(rng.uniform(0, 1, (40, 48, 33)), rng.uniform(0, 50, (24, 40, 48)))
    pixels = PixelFeatures(rng.uniform(0, 1, (40, 48, HIST_CHANNELS)).astype(np.float32), fp, np.zeros((40, 48, 3)))
    rects = [GraspRect(rng.uniform(10, 38), rng.uniform(10, 30), a, rng.uniform(6, 20), rng.uniform(4, 12))
             for a in np.radians([-90, -45, 0, 22.5, 67.5]) for _ in range(6)]
    w = rng.normal(size=FEATURES)
    explicit = RectangleFeatures(pixels).of(rects) @ w + 0.3
    fast = LinearScorer(RectangleFeatures(pixels), w, 0.3).score(rects)
    assert np.allclose(explicit, fast, atol=1e-3)


def test_rectangle_angles_wrap_at_ninety_degrees():
    assert wrap_angle(np.radians(100)) == pytest.approx(np.radians(-80))
    assert np.degrees(angle_difference(np.radians(89), np.radians(-89))) == pytest.approx(2.0)
    a = GraspRect(50, 50, np.radians(89), 30, 10)
    b = GraspRect(50, 50, np.radians(-89), 30, 10)
    assert iou(a, b) > 0.8 and cornell_match(a, [b])
    assert iou(a, a) == pytest.approx(1.0)
    assert not cornell_match(GraspRect(50, 50, np.radians(45), 30, 10), [GraspRect(50, 50, 0.0, 30, 10)])
    assert not cornell_match(GraspRect(90, 90, 0.0, 30, 10), [GraspRect(50, 50, 0.0, 30, 10)])


def test_context_features_of_a_bar_against_its_moments():
    """A uniform 40 x 10 px bar: at its middle the distance is 0 and the radius of gyration is
    sqrt((40^2 + 10^2) / 12) px; 12 px along it the offset is 12 px along a rectangle at 0 deg and across one at 90."""
    hist = np.zeros((64, 64, HIST_CHANNELS), np.float32)
    hist[27:37, 12:52, IMAGE_CHANNELS] = 0.2  # the height channel: 3 cm of a 15 cm range
    pixels = PixelFeatures(hist, _fpfh(np.zeros((64, 64, 33))), np.zeros((64, 64, 3)))
    moments = ObjectMoments(pixels)
    assert moments.centre == pytest.approx([31.5, 31.5])
    u = CONTEXT_SCALE_PX
    mid, off0, off90 = moments.of([GraspRect(31.5, 31.5, 0.0, 20, 8), GraspRect(43.5, 31.5, 0.0, 20, 8),
                                   GraspRect(43.5, 31.5, np.pi / 2, 20, 8)])
    # the discrete bar's second moment: (n^2 - 1) / 12 per axis
    assert mid == pytest.approx([0.0, 0.0, np.sqrt((40**2 - 1 + 10**2 - 1) / 12) / u, 0.0, 0.0], abs=1e-6)
    assert off0[0] == pytest.approx(12 / u) and off0[1] == pytest.approx((12 / u) ** 2)
    assert off0[3] == pytest.approx(12 / u) and off0[4] == pytest.approx(0.0, abs=1e-9)
    assert off90[3] == pytest.approx(0.0, abs=1e-9) and off90[4] == pytest.approx(12 / u)
    assert off0[2] > mid[2]  # gripped off its middle, the bar's weight has a longer arm
    phi = RectangleFeatures(pixels).of([GraspRect(43.5, 31.5, 0.0, 20, 8)])[0]
    assert phi.shape == (FEATURES,) and np.allclose(phi[LOCAL_FEATURES:], off0)
    empty = PixelFeatures(np.zeros((16, 16, HIST_CHANNELS), np.float32), _fpfh(np.zeros((16, 16, 33))),
                          np.zeros((16, 16, 3)))
    assert np.all(ObjectMoments(empty).of([GraspRect(8, 8, 0.0, 6, 4)]) == 0.0)  # no object: no context
