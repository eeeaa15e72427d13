"""Rectangle features of seed 001, sec. V: image and point-cloud histograms over three strips.

Per pixel: 17 image channels (nine Laws' masks and six oriented edge filters on the Y of YCbCr,
and the local average of Cb and Cr), and 3 depth channels (height z, the z component of the
normal, the curvature from a plane fit over a 7 x 7 neighbourhood: the point and 48 neighbours),
each normalised to 0..1; and a 33-bin FPFH. A rectangle is cut into three equal strips along its
width; each strip gets a normalised fuzzy histogram of 15 bins per channel:
3 x 15 x 17 = 765 image and 3 x 15 x 3 = 135 depth features. The FPFH of the rectangle is the
sum over its pixels (33): 933, the seed's features.

The seed's features only see what lies inside the rectangle, so they cannot tell a grasp at the
middle of a long bar from one at its end, where the bar's weight peels a jamming bed off or turns in
the jaws. Five context features add where the rectangle sits on the whole object (`ObjectMoments`):
its distance from the object's centre (height-weighted, as a stand-in for the centre of mass), that
distance squared, the object's radius of gyration about the rectangle's centre (the torque arm), and
the offset along and across the rectangle. 938 in all.

Every histogram is linear in the per-pixel fuzzy memberships, so a rectangle's feature is a box
sum of membership maps turned to the rectangle's angle: integral images give any rectangle in
O(1). A linear score w . phi folds further into one weighted map per strip (`LinearScorer`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from perception.force.keypoints import quat_matrix
from perception.grasp.rect import GraspRect, rect_table
from sim_cell.interface import CameraFrame

BINS = 15  # fuzzy histogram bins on 0..1
STRIPS = 3  # strips along the rectangle's width
IMAGE_CHANNELS = 17
DEPTH_CHANNELS = 3
FPFH_BINS = 33
HIST_CHANNELS = IMAGE_CHANNELS + DEPTH_CHANNELS
CONTEXT = 5  # where the rectangle sits on the whole object (see `ObjectMoments`)
LOCAL_FEATURES = STRIPS * BINS * HIST_CHANNELS + FPFH_BINS  # 933: the seed's
FEATURES = LOCAL_FEATURES + CONTEXT  # 938
CONTEXT_SCALE_PX = 30.0  # context distances are in units of this many pixels: the jamming head is 27 px wide,
# the parallel jaws open to 30 px
HEIGHT_RANGE_M = 0.15  # heights above the table map 0..1 over this range (m)
OBJECT_MIN_HEIGHT_M = 0.003  # a pixel this far above the table is the object's (m): background subtraction, moments
FPFH_SCALE = 100.0  # the FPFH sum is divided by this many pixels, to sit near the histograms' range
NORMAL_WINDOW = 7  # plane-fit window (px): 49 points
FPFH_WINDOW = 5  # FPFH neighbourhood (px): 24 neighbours

_L3, _E3, _S3 = np.array([1.0, 2.0, 1.0]), np.array([-1.0, 0.0, 1.0]), np.array([-1.0, 2.0, -1.0])
LAWS_MASKS = [np.outer(a, b) for a in (_L3, _E3, _S3) for b in (_L3, _E3, _S3)]  # nine 3x3 masks, L3L3 first
EDGE_ANGLES_DEG = (0.0, 30.0, 60.0, 90.0, 120.0, 150.0)


def _edge_kernel(angle_deg: float, size: int = 7, sigma_across: float = 0.8, sigma_along: float = 2.2) -> np.ndarray:
    """An elongated first derivative of a Gaussian across `angle_deg`: it answers to intensity changing along
    angle_deg, i.e. to edges running at angle_deg + 90 deg, and falls to a third 60 deg away."""
    r = np.arange(size) - size // 2
    x, y = np.meshgrid(r, r)
    a = np.radians(angle_deg)
    across = x * np.cos(a) + y * np.sin(a)
    along = -x * np.sin(a) + y * np.cos(a)
    k = -across * np.exp(-across**2 / (2 * sigma_across**2) - along**2 / (2 * sigma_along**2))
    return k / np.abs(k).sum()


EDGE_KERNELS = [_edge_kernel(a) for a in EDGE_ANGLES_DEG]


def normalise(channel: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """Min-max to 0..1 over the image (a constant channel becomes 0)."""
    values = channel[valid] if valid is not None and valid.any() else channel
    lo, hi = float(values.min()), float(values.max())
    if hi - lo < 1e-9:
        return np.zeros_like(channel, dtype=np.float32)
    return np.clip((channel - lo) / (hi - lo), 0.0, 1.0).astype(np.float32)


def filter_bank(y: np.ndarray) -> np.ndarray:
    """Raw |responses| (H, W, 15) of the nine Laws' masks, then the six oriented edge filters, on intensity y."""
    kernels = [*LAWS_MASKS, *EDGE_KERNELS]
    return np.stack([np.abs(cv2.filter2D(y, -1, k.astype(np.float32), borderType=cv2.BORDER_REFLECT)) for k in kernels],
                    axis=-1)


def image_channels(rgb: np.ndarray) -> np.ndarray:
    """The 17 per-pixel image features (H, W, 17) in 0..1 of an (H, W, 3) uint8 RGB image."""
    ycrcb = cv2.cvtColor(rgb, cv2.COLOR_RGB2YCrCb).astype(np.float32) / 255.0
    y, cr, cb = ycrcb[..., 0], ycrcb[..., 1], ycrcb[..., 2]
    bank = filter_bank(y)
    average = LAWS_MASKS[0].astype(np.float32) / 16.0
    colour = [cv2.filter2D(c, -1, average, borderType=cv2.BORDER_REFLECT) for c in (cb, cr)]
    return np.stack([normalise(bank[..., i]) for i in range(bank.shape[-1])] + [normalise(c) for c in colour], axis=-1)


def point_cloud(frame: CameraFrame) -> np.ndarray:
    """World points (H, W, 3) (m) of a depth frame (camera +z along the view, +y down the image)."""
    depth = frame.depth
    h, w = depth.shape
    k = frame.intrinsics
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    cam = np.stack([(u - k[0, 2]) * depth / k[0, 0], (v - k[1, 2]) * depth / k[1, 1], depth], axis=-1)
    return cam @ quat_matrix(frame.pose.orientation).T + np.array(frame.pose.position)


def normals_and_curvature(points: np.ndarray, window: int = NORMAL_WINDOW, within: tuple[int, int, int, int] | None = None
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals (H, W, 3), turned up (+z), and curvature lambda_min / sum(lambda) (H, W) in 0..1/3.

    A plane fit (PCA) over the window around each pixel; box filters give the covariances. within: (row0, row1,
    col0, col1): the fit (an eigen-decomposition per pixel, the costly part) only inside it, each value there the
    whole image's; outside, the table's: normal +z, no curvature."""
    box = lambda a: cv2.boxFilter(a.astype(np.float64), -1, (window, window), borderType=cv2.BORDER_REFLECT)  # noqa: E731
    mean = np.stack([box(points[..., i]) for i in range(3)], axis=-1)
    cov = np.empty(points.shape[:2] + (3, 3))
    for i in range(3):
        for j in range(i, 3):
            cov[..., i, j] = cov[..., j, i] = box(points[..., i] * points[..., j]) - mean[..., i] * mean[..., j]
    r0, r1, c0, c1 = within or (0, points.shape[0], 0, points.shape[1])
    normal = np.zeros(points.shape[:2] + (3,))
    normal[..., 2] = 1.0
    curvature = np.zeros(points.shape[:2])
    if r1 > r0 and c1 > c0:
        values, vectors = np.linalg.eigh(cov[r0:r1, c0:c1])  # ascending eigenvalues
        part = vectors[..., :, 0]
        normal[r0:r1, c0:c1] = part * np.where(part[..., 2:3] < 0, -1.0, 1.0)
        total = np.maximum(values.sum(axis=-1), 1e-18)
        curvature[r0:r1, c0:c1] = np.clip(values[..., 0], 0.0, None) / total
    return normal, curvature


def depth_channels(points: np.ndarray, table_z_m: float = 0.0, within: tuple[int, int, int, int] | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The 3 per-pixel depth features (H, W, 3) in 0..1 (height, normal z, curvature), and the normals (within: see
    `normals_and_curvature`)."""
    normal, curvature = normals_and_curvature(points, within=within)
    height = np.clip((points[..., 2] - table_z_m) / HEIGHT_RANGE_M, 0.0, 1.0)
    chans = np.stack([height, np.abs(normal[..., 2]), np.clip(3.0 * curvature, 0.0, 1.0)], axis=-1)
    return chans.astype(np.float32), normal


def fpfh(points: np.ndarray, normals: np.ndarray, window: int = FPFH_WINDOW) -> np.ndarray:
    """Fast Point Feature Histograms (Rusu et al. 2009), 33 bins per pixel (H, W, 33) (`fpfh_parts` on the whole
    frame)."""
    return fpfh_parts(points, normals, None, window).maps


def fpfh_parts(points: np.ndarray, normals: np.ndarray, box: tuple[int, int, int, int] | None = None,
               window: int = FPFH_WINDOW) -> Fpfh:
    """The FPFH of a frame's points (H, W, 3) and unit normals, in its parts (`Fpfh`).

    SPFH: for each neighbour, the Darboux-frame angles alpha, phi, theta in 11 bins each,
    normalised per point; FPFH(p) = SPFH(p) + mean over neighbours of SPFH(k) / distance(p, k).
    box: (row0, row1, col0, col1), the FPFH there alone, zero outside (None: the whole frame). A pixel's FPFH reads
    its neighbours' SPFH, each of which reads its own neighbours: computed on the box widened by twice the window's
    reach, the widened part's values (wrong where the widening stops short of the image's edge) are dropped, and
    each pixel's value in the box is the whole frame's."""
    shape = points.shape[:2]
    box = box or (0, shape[0], 0, shape[1])
    if box[1] <= box[0] or box[3] <= box[2]:
        return Fpfh(np.zeros((0, 0, FPFH_BINS)), np.zeros((0, 0, 0)), (0, 0), box, shape, window)
    a0, a1, b0, b1 = _fpfh_reads(box, points.shape, window)
    spfh, weights = _spfh(points[a0:a1, b0:b1], normals[a0:a1, b0:b1], window)
    return Fpfh(spfh, weights, (a0, b0), box, shape, window)


def _window_offsets(window: int) -> list[tuple[int, int]]:
    """(dy, dx) of a pixel's neighbours in a window x window square, row by row."""
    r = window // 2
    return [(dy, dx) for dy in range(-r, r + 1) for dx in range(-r, r + 1) if (dy, dx) != (0, 0)]


def _spfh(points: np.ndarray, normals: np.ndarray, window: int) -> tuple[np.ndarray, np.ndarray]:
    """Each pixel's SPFH (h, w, 33) and its neighbours' FPFH weights (K, h, w): 1 / distance, 0 for a neighbour at
    the pixel's own point (the frame's edge, padded)."""
    h, w = points.shape[:2]
    r = window // 2
    # Components first, (3, h, w), one neighbour at a time: each product and sum below is numpy's own over a last
    # axis of 3, term for term, on arrays that stay in the cache
    p = np.pad(points, ((r, r), (r, r), (0, 0)), mode="edge").transpose(2, 0, 1)
    n = np.pad(normals, ((r, r), (r, r), (0, 0)), mode="edge").transpose(2, 0, 1)
    u, here = normals.transpose(2, 0, 1), points.transpose(2, 0, 1)
    base = np.arange(h * w).reshape(h, w) * FPFH_BINS
    hits, weights = [], []
    for dy, dx in _window_offsets(window):
        nt = n[:, r + dy:r + dy + h, r + dx:r + dx + w]
        d = p[:, r + dy:r + dy + h, r + dx:r + dx + w] - here
        dist = _norm(d)
        dn = d / np.maximum(dist, 1e-9)
        v = _cross(u, dn)
        v = v / np.maximum(_norm(v), 1e-9)
        alpha, phi = _dot(v, nt), _dot(u, dn)
        theta = np.arctan2(_dot(_cross(u, v), nt), _dot(u, nt))
        ok = dist > 1e-6
        for k, (value, lo, hi) in enumerate(((alpha, -1.0, 1.0), (phi, -1.0, 1.0), (theta, -np.pi, np.pi))):
            b = np.clip(((value - lo) / (hi - lo) * 11).astype(int), 0, 10)
            hits.append((base + 11 * k + b)[ok])
        weights.append(np.where(ok, 1.0 / np.maximum(dist, 1e-6), 0.0))
    spfh = np.bincount(np.concatenate(hits), minlength=h * w * FPFH_BINS).astype(np.float64).reshape(h * w, FPFH_BINS)
    spfh /= np.maximum(spfh[:, :11].sum(axis=1, keepdims=True), 1.0)
    return spfh.reshape(h, w, FPFH_BINS), np.stack(weights)


@dataclass(frozen=True, eq=False)
class Fpfh:
    """A frame's FPFH (H, W, 33), kept as its two parts: each pixel's SPFH and its neighbours' weights.

    FPFH(p) is SPFH(p) plus its neighbours' SPFH weighted, so it is linear in the SPFH: any linear map of the 33
    maps (a ranker's weights) is the same mean of the SPFH's own map (`dot`), a 33rd of the work, and the 33 maps
    are made only where a feature vector needs them (`maps`)."""

    spfh: np.ndarray  # (h, w, 33) of the frame's region from `at`
    weights: np.ndarray  # (K, h, w) each neighbour's weight, in `_window_offsets` order
    at: tuple[int, int]  # the region's first row and column in the frame
    box: tuple[int, int, int, int]  # (row0, row1, col0, col1): where the maps are the whole frame's; zero outside
    shape: tuple[int, int]  # the frame's (H, W)
    window: int = FPFH_WINDOW

    @functools.cached_property
    def maps(self) -> np.ndarray:
        """The 33 maps (H, W, 33) float32: each of the three histograms sums to 1 in the box."""
        return self._framed(self.spfh, FPFH_BINS)

    def dot(self, v: np.ndarray) -> np.ndarray:
        """maps @ v (H, W) float32 for v (33,), to rounding, without the maps."""
        return self._framed(self.spfh @ v, None)

    def _mean_over_neighbours(self, values: np.ndarray) -> np.ndarray:
        """(values + the neighbours' values weighted, over the weights' sum) / 2 of per-pixel values (h, w[, C])."""
        per_pixel = values.ndim == 2
        values = values[..., None] if per_pixel else values
        h, w = values.shape[:2]
        r = self.window // 2
        padded = np.pad(values, ((r, r), (r, r), (0, 0)), mode="edge")
        out = values.copy()
        weight_sum = np.zeros((h, w))
        neighbour = np.zeros_like(values)
        for (dy, dx), weight in zip(_window_offsets(self.window), self.weights):
            neighbour += weight[..., None] * padded[r + dy:r + dy + h, r + dx:r + dx + w]
            weight_sum += weight
        out += neighbour / np.maximum(weight_sum, 1e-9)[..., None]
        return (out[..., 0] if per_pixel else out) / 2.0

    def _framed(self, values: np.ndarray, channels: int | None) -> np.ndarray:
        """The neighbour mean of the region's per-pixel values (h, w[, C]) in a frame of zeros, in the box alone,
        float32."""
        out = np.zeros(self.shape + ((channels,) if channels else ()), dtype=np.float32)
        r0, r1, c0, c1 = self.box
        if values.size:
            a0, b0 = self.at
            out[r0:r1, c0:c1] = self._mean_over_neighbours(values)[r0 - a0:r1 - a0, c0 - b0:c1 - b0]
        return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of vectors stored components first (3, ...): numpy's own formula."""
    return np.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a . b of vectors stored components first (3, ...), summed in numpy's order over a last axis of 3."""
    return (a[0] * b[0] + a[1] * b[1]) + a[2] * b[2]


def _norm(a: np.ndarray) -> np.ndarray:
    """|a| of vectors stored components first (3, ...), as np.linalg.norm sums them."""
    return np.sqrt(_dot(a, a))


def fuzzy_bins(values: np.ndarray, bins: int = BINS) -> tuple[np.ndarray, np.ndarray]:
    """Where values in 0..1 fall in the fuzzy partition (`fuzzy_memberships`): each one's lower bin i (int) and the
    share of bin i + 1 (float32), of values' shape."""
    t = np.clip(values, 0.0, 1.0) * (bins - 1)
    i = np.clip(np.floor(t).astype(int), 0, bins - 2)
    return i, (t - i).astype(np.float32)


def fuzzy_memberships(values: np.ndarray, bins: int = BINS) -> np.ndarray:
    """Linear fuzzy partition of values in 0..1 over `bins` equally spaced centres, shape values.shape + (bins,).

    A value between centres c_i and c_i+1 gives bin i 1 - (x - c_i)/(c_i+1 - c_i) and bin i+1 the rest."""
    i, frac = fuzzy_bins(values, bins)
    out = np.zeros(values.shape + (bins,), dtype=np.float32)
    np.put_along_axis(out, i[..., None], (1.0 - frac)[..., None], axis=-1)
    np.put_along_axis(out, (i + 1)[..., None], frac[..., None], axis=-1)
    return out


def fuzzy_histogram(values: np.ndarray, bins: int = BINS) -> np.ndarray:
    """Normalised fuzzy histogram (bins,) of values in 0..1: it sums to 1."""
    return fuzzy_memberships(np.asarray(values, dtype=np.float64).ravel(), bins).sum(axis=0) / max(values.size, 1)


@dataclass(frozen=True)
class PixelFeatures:
    """Per-pixel features of one overhead frame."""

    hist: np.ndarray  # (H, W, 20) channels in 0..1 to histogram: 17 image, then height, normal z, curvature
    fpfh: Fpfh  # the 33-bin FPFH, in its parts
    points: np.ndarray  # (H, W, 3) world points (m)


def pixel_features(frame: CameraFrame, table_z_m: float = 0.0, fpfh_box: tuple[int, int, int, int] | None = None,
                   points: np.ndarray | None = None) -> PixelFeatures:
    """All per-pixel features of an RGB-D frame (points: its point cloud, when already made).

    fpfh_box: (row0, row1, col0, col1): the FPFH (the costliest map) only inside it, zero outside; sums over
    rectangles that lie inside the box are the same as with the whole map."""
    points = point_cloud(frame) if points is None else points
    depth, normals = depth_channels(points, table_z_m, None if fpfh_box is None else _fpfh_reads(fpfh_box, points.shape))
    hist = np.concatenate([image_channels(frame.rgb), depth], axis=-1)
    return PixelFeatures(hist, fpfh_parts(points, normals, fpfh_box), points)


def _fpfh_reads(box: tuple[int, int, int, int], shape: tuple[int, ...], window: int = FPFH_WINDOW
                ) -> tuple[int, int, int, int]:
    """The box whose normals `fpfh_parts(box)` reads: box widened by twice the window's reach, within the image."""
    reach = 2 * (window // 2)
    r0, r1, c0, c1 = box
    return max(r0 - reach, 0), min(r1 + reach, shape[0]), max(c0 - reach, 0), min(c1 + reach, shape[1])


def fpfh_within(points: np.ndarray, normals: np.ndarray, box: tuple[int, int, int, int],
                window: int = FPFH_WINDOW) -> np.ndarray:
    """`fpfh` inside box (row0, row1, col0, col1), zero outside (H, W, 33): each pixel's value there is the whole map's."""
    return fpfh_parts(points, normals, box, window).maps


def _by_channels(op, maps: np.ndarray, dtype: type | None = None) -> np.ndarray:  # noqa: ANN001 - an OpenCV call
    """An OpenCV image operation on (H, W, C) maps of any C: on 100 channels at a time (OpenCV's limit is 512), the
    parts stacked again, a one-channel answer kept 3-D."""
    parts = [op(np.ascontiguousarray(maps[..., i:i + 100], dtype=dtype)) for i in range(0, maps.shape[2], 100)]
    return np.concatenate([p[..., None] if p.ndim == 2 else p for p in parts], axis=-1)


def _integral(maps: np.ndarray) -> np.ndarray:
    """Integral image (H+1, W+1, C) of (H, W, C) maps, in float64: float32 running sums rounded each box's sum by
    what lay far from it."""
    return _by_channels(lambda part: cv2.integral(part, sdepth=cv2.CV_64F), maps, np.float64)


def _rotate(maps: np.ndarray, centre: tuple[float, float], angle_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """Maps turned so that direction angle_rad lies along +x, and the 2x3 transform of pixel coordinates."""
    m = cv2.getRotationMatrix2D(centre, float(np.degrees(angle_rad)), 1.0)
    h, w = maps.shape[:2]
    return _by_channels(lambda part: cv2.warpAffine(part, m, (w, h), flags=cv2.INTER_LINEAR,
                                                    borderMode=cv2.BORDER_CONSTANT, borderValue=0), maps), m


def _boxes(rects_xy: np.ndarray, w: np.ndarray, h: np.ndarray, size: tuple[int, int]) -> list[tuple[np.ndarray, ...]]:
    """Integer box corners (x0, x1, y0, y1) of each of the three strips of axis-aligned rectangles."""
    x0 = rects_xy[:, 0] - w / 2
    y0 = np.clip(np.round(rects_xy[:, 1] - h / 2), 0, size[0]).astype(int)
    y1 = np.clip(np.round(rects_xy[:, 1] + h / 2), 0, size[0]).astype(int)
    out = []
    for s in range(STRIPS):
        a = np.clip(np.round(x0 + s * w / STRIPS), 0, size[1]).astype(int)
        b = np.clip(np.round(x0 + (s + 1) * w / STRIPS), 0, size[1]).astype(int)
        out.append((a, b, y0, y1))
    return out


def _box_sum(integral: np.ndarray, box: tuple[np.ndarray, ...]) -> np.ndarray:
    x0, x1, y0, y1 = box
    return integral[y1, x1] - integral[y0, x1] - integral[y1, x0] + integral[y0, x0]


class StripSums:
    """Sums of per-pixel maps over the three strips of any rectangles, by integral images per angle."""

    def __init__(self, maps: np.ndarray) -> None:
        self.maps = maps  # (H, W, C)
        self.size = maps.shape[:2]
        self.centre = (self.size[1] / 2.0, self.size[0] / 2.0)
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def _at(self, angle_rad: float) -> tuple[np.ndarray, np.ndarray]:
        key = round(angle_rad, 6)
        if key not in self._cache:
            rotated, m = _rotate(self.maps, self.centre, angle_rad)
            self._cache[key] = (_integral(rotated), m)
        return self._cache[key]

    def of(self, rects: list[GraspRect] | np.ndarray) -> np.ndarray:
        """Sums (N, 3, C) of every map over each strip of each rectangle (or of their table, `rect_table`)."""
        rects = rect_table(rects)
        out = np.zeros((len(rects), STRIPS, self.maps.shape[2]))
        keys = np.round(rects[:, 2], 6)
        for angle in np.unique(keys):
            idx = np.flatnonzero(keys == angle)
            integral, m = self._at(float(angle))
            centres = np.column_stack([rects[idx, :2], np.ones(len(idx))]) @ m.T
            for s, box in enumerate(_boxes(centres, rects[idx, 3], rects[idx, 4], self.size)):
                out[idx, s] = _box_sum(integral, box)
        return out


N_HIST = HIST_CHANNELS * BINS  # 300 histogram features per strip


def feature_maps(pixels: PixelFeatures) -> np.ndarray:
    """The maps whose strip sums give phi: fuzzy memberships (300), FPFH (33), valid pixels (1): (H, W, 334)."""
    h, w = pixels.hist.shape[:2]
    memb = fuzzy_memberships(pixels.hist).reshape(h, w, N_HIST)
    return np.concatenate([memb, pixels.fpfh.maps, np.ones((h, w, 1), dtype=np.float32)], axis=-1)


def features_from_sums(sums: np.ndarray) -> np.ndarray:
    """Feature matrix (N, 933) from strip sums (N, 3, 334): normalised strip histograms, then the FPFH sum."""
    count = np.maximum(sums[:, :, -1:], 1e-9)
    hist = (sums[:, :, :N_HIST] / count).reshape(len(sums), STRIPS * N_HIST)
    return np.concatenate([hist, sums[:, :, N_HIST:N_HIST + FPFH_BINS].sum(axis=1) / FPFH_SCALE], axis=1)


class ObjectMoments:
    """The height-weighted moments of the object's pixels, for the context features of any rectangle.

    Weights are the pixels' height channel where it is above OBJECT_MIN_HEIGHT_M (the table weighs nothing):
    the height-weighted centre stands in for the centre of mass seen from above."""

    def __init__(self, pixels: PixelFeatures) -> None:
        height = pixels.hist[..., IMAGE_CHANNELS].astype(np.float64)
        v = np.where(height > OBJECT_MIN_HEIGHT_M / HEIGHT_RANGE_M, height, 0.0)
        self.total = float(v.sum())
        ys, xs = np.mgrid[:v.shape[0], :v.shape[1]]
        t = max(self.total, 1e-12)
        self.centre = np.array([(v * xs).sum() / t, (v * ys).sum() / t])
        self.spread = float((v * ((xs - self.centre[0]) ** 2 + (ys - self.centre[1]) ** 2)).sum() / t)

    def of(self, rects: list[GraspRect] | np.ndarray) -> np.ndarray:
        """Context features (N, 5) of rectangles (or their table, `rect_table`): distance to the centre, its square,
        radius of gyration about the rectangle's centre, and the offset along and across the rectangle, in
        CONTEXT_SCALE_PX units."""
        if not len(rects) or self.total <= 0:
            return np.zeros((len(rects), CONTEXT))
        r = rect_table(rects)[:, :3]
        d = r[:, :2] - self.centre
        dist = np.hypot(d[:, 0], d[:, 1])
        gyration = np.sqrt(self.spread + dist**2)  # parallel axis theorem
        along = np.abs(d[:, 0] * np.cos(r[:, 2]) + d[:, 1] * np.sin(r[:, 2]))
        across = np.abs(-d[:, 0] * np.sin(r[:, 2]) + d[:, 1] * np.cos(r[:, 2]))
        u = CONTEXT_SCALE_PX
        return np.stack([dist / u, (dist / u) ** 2, gyration / u, along / u, across / u], axis=1)


class RectangleFeatures:
    """Feature vectors phi(G) (938,) of any rectangles in one frame.

    within: (row0, row1, col0, col1), the box every rectangle to score lies in (`planner.candidate_reach`): the
    linear score's maps are made there alone. None: anywhere in the frame."""

    def __init__(self, pixels: PixelFeatures, within: tuple[int, int, int, int] | None = None) -> None:
        self.pixels = pixels
        self.within = within or (0, pixels.hist.shape[0], 0, pixels.hist.shape[1])
        self.moments = ObjectMoments(pixels)

    @functools.cached_property
    def bins_within(self) -> tuple[np.ndarray, np.ndarray]:
        """The histogram channels' `fuzzy_bins` in the box (h, w, 20), for every ranker's scorer."""
        r0, r1, c0, c1 = self.within
        return fuzzy_bins(self.pixels.hist[r0:r1, c0:c1])

    @functools.cached_property
    def sums(self) -> StripSums:
        """Strip sums of the 334 feature maps (made on first use: scoring does not need them)."""
        return StripSums(feature_maps(self.pixels))

    def of(self, rects: list[GraspRect] | np.ndarray) -> np.ndarray:
        """Feature matrix (N, 938) of rectangles (or their table, `rect_table`): the seed's 933, then the 5 context
        features."""
        table = rect_table(rects)
        return np.concatenate([features_from_sums(self.sums.of(table)), self.moments.of(table)], axis=1)


def fuzzy_dot(at: tuple[np.ndarray, np.ndarray], weights: np.ndarray) -> np.ndarray:
    """The fuzzy memberships of values dotted with weights, the memberships never made: at, the values' `fuzzy_bins`
    (H, W, C), and weights (K, C, BINS) give (H, W, K), fuzzy_memberships(values).reshape(H, W, C * BINS) @
    weights.reshape(K, -1).T to float32's rounding. Each value is in two bins, so each pixel reads 2 C weights per
    map where the product reads C * BINS."""
    i, frac = at
    k, channels, bins = weights.shape
    flat = i + np.arange(channels) * bins  # each value's lower bin among the C * BINS
    maps = [((1.0 - frac) * w[flat] + frac * w[flat + 1]).sum(axis=-1) for w in weights.reshape(k, -1).astype(np.float32)]
    return np.stack(maps, axis=-1)


class LinearScorer:
    """w . phi(G) + b for many rectangles at once: the weights fold into one map per strip and one FPFH map;
    the context features are a few numbers per rectangle. Built on a frame's RectangleFeatures, whose
    pixel features, box and object moments it reuses; the maps are made inside the box alone, zero outside.
    Its maps: one per strip (that strip's histogram weights), then the FPFH's, then the pixel count."""

    FPFH, COUNT = STRIPS, STRIPS + 1

    def __init__(self, features: RectangleFeatures, weights: np.ndarray, bias: float) -> None:
        pixels = features.pixels
        r0, r1, c0, c1 = features.within
        maps = np.zeros(pixels.hist.shape[:2] + (self.COUNT + 1,), dtype=np.float32)
        strip_w = weights[:STRIPS * N_HIST].reshape(STRIPS, HIST_CHANNELS, BINS)
        maps[r0:r1, c0:c1, :STRIPS] = fuzzy_dot(features.bins_within, strip_w)
        maps[r0:r1, c0:c1, self.FPFH] = pixels.fpfh.dot(weights[STRIPS * N_HIST:LOCAL_FEATURES] / FPFH_SCALE)[r0:r1, c0:c1]
        maps[..., self.COUNT] = 1.0  # the pixel count: a strip's histograms are normalised by it
        self._sums = StripSums(maps)
        self._moments = features.moments
        self._context = weights[LOCAL_FEATURES:]
        self.bias = bias

    def score(self, rects: list[GraspRect] | np.ndarray) -> np.ndarray:
        """Scores (N,) of rectangles (or their table, `rect_table`)."""
        table = rect_table(rects)
        s = self._sums.of(table)
        count = np.maximum(s[:, :, self.COUNT], 1e-9)
        strip = sum(s[:, k, k] / count[:, k] for k in range(STRIPS))
        return strip + s[:, :, self.FPFH].sum(axis=1) + self._moments.of(table) @ self._context + self.bias


def feature_layout() -> list[str]:
    """Names of the 938 features, in order (strip, channel, bin), then fpfh bins, then the context."""
    names = [f"s{s}_c{c}_b{b}" for s in range(STRIPS) for c in range(HIST_CHANNELS) for b in range(BINS)]
    context = ["centre_dist", "centre_dist_sq", "gyration", "centre_along", "centre_across"]
    return names + [f"fpfh{k}" for k in range(FPFH_BINS)] + context
