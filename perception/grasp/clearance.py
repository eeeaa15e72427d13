"""Where the open jaws can go down: the plates' and the palm's footprints checked on the overhead depth image.

The ranker scores how a rectangle looks; this checks the jaws' geometry under it. Along the squeeze axis, the
object's profile in the plates' strip (the band as wide as a plate) must fit between the open plates with room
on both sides, and nothing under the palm may reach it. The grasp is re-centred on that profile (the jaws close
symmetrically about the tool, so they would push the object there anyway) and set as low as it allows:

    depth points -> the strip under the plates -> for each plate height, lowest first:
                    what a plate would hit (higher than its edge) -> fits the opening with room?
                    -> its faces there near vertical (not leaning in above the plates' edge)?
                    -> the palm clears everything under it? -> the grasp: centre, edge height, span

Without it the jaws came down on the object in 12 of 60 picks of the evaluation set: the wrist read up to
230 N, the drive stalled on nothing and the grip timed out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_cell.interface import GripperSpec

GRIP_DEPTH = 0.8  # the plates reach this fraction of their height below the top between them
FLOOR_CLEARANCE_M = 0.0015  # the plates' lower edge stays this far above the table (m)
PALM_GAP_M = 0.01  # from the tool frame (the palm's lower face) to the plates' top (m)
SIDE_ROOM_M = 0.006  # each plate passes the object's profile with this much room (m): the arm's and the camera's error
EDGE_ROOM_M = 0.002  # a point this far below a plate's edge passes under it (m)
PALM_ROOM_M = 0.004  # ... and this far below the palm, under the palm (m)
MIN_OVERLAP_M = 0.012  # the plates overlap the object's top by at least this much (m) ...
EDGE_STEP_M = 0.003  # ... trying higher plate edges in these steps (m) when a lower one collides
SLOPE_DZ_M = 0.01  # the profile is compared at the plates' edge and this much higher (m) ...
MAX_LEAN = 0.6  # ... and may narrow by at most this much per unit height on each side (about 30 degrees from vertical)
PALM_MARGIN_M = 0.01  # the palm reaches this far past the plates' outer faces (m) and ...
PALM_SIDE_M = 0.005  # ... this far past their sides (m)


@dataclass(frozen=True)
class JawFit:
    """Where the open jaws go down on the object (world frame, m)."""

    x_m: float
    y_m: float  # the grasp centre, re-centred on the object's profile between the plates
    edge_z_m: float  # the plates' lower edge at the grasp
    span_m: float  # the object's profile between the plates, along the squeeze axis
    top_z_m: float  # the highest point between the plates


def jaw_fit(points: np.ndarray, solid: np.ndarray, centre_xy: tuple[float, float], yaw_rad: float,
            spec: GripperSpec, pixel_m: float) -> JawFit | None:
    """The collision-free jaw grasp at a centre and squeeze yaw, or None when the open jaws cannot straddle it.

    points: (H, W, 3) world points of the overhead depth image (m); solid: (H, W) bool, what rises above the
    table (the object and anything else); spec: the jaws (opening, plates, depth); pixel_m: a pixel's size (m)."""
    thick, wide = spec.plate_m
    u = np.array([np.cos(yaw_rad), np.sin(yaw_rad)])
    v = np.array([-u[1], u[0]])
    rel = points[..., :2] - np.asarray(centre_xy)
    along, across, z = rel @ u, rel @ v, points[..., 2]
    reach = spec.opening_m / 2 + thick + 2 * pixel_m
    strip = solid & (np.abs(across) <= wide / 2 + pixel_m) & (np.abs(along) <= reach)
    if not strip.any():
        return None
    top = float(z[strip].max())
    jaw_height = spec.head_depth_m - PALM_GAP_M
    lowest = max(FLOOR_CLEARANCE_M, top - GRIP_DEPTH * jaw_height)
    levels = [lowest] + list(np.arange(lowest + EDGE_STEP_M, top - MIN_OVERLAP_M + 1e-9, EDGE_STEP_M))
    for edge in levels:  # a flat object is held at its foot or not at all
        fit = _fit_at(along, across, z, solid, float(edge), spec, pixel_m)
        if fit is not None:
            shift, span = fit
            x, y = np.asarray(centre_xy) + shift * u
            return JawFit(float(x), float(y), float(edge), span, top)
    return None


def _fit_at(along: np.ndarray, across: np.ndarray, z: np.ndarray, solid: np.ndarray, edge: float, spec: GripperSpec,
            pixel_m: float) -> tuple[float, float] | None:
    """(shift along the squeeze axis, span) of the jaws with their edge at `edge`, or None when they collide."""
    thick, wide = spec.plate_m
    half = spec.opening_m / 2
    band = solid & (np.abs(across) <= wide / 2 + pixel_m) & (z > edge - EDGE_ROOM_M)
    near = band & (np.abs(along) <= half + thick + 2 * pixel_m)
    if not near.any():
        return None
    lo, hi = float(along[near].min()), float(along[near].max())
    span = hi - lo + pixel_m
    if span + 2 * SIDE_ROOM_M > spec.opening_m:
        return None
    if _sloped(along, across, z, solid, edge, span, spec, pixel_m):
        return None
    shift = (lo + hi) / 2
    moved = along - shift
    plates = band & (np.abs(moved) > span / 2 + pixel_m) & (np.abs(moved) <= half + thick + pixel_m)
    if plates.any():  # the re-centred plates' footprints meet another part of the object
        return None
    palm = solid & (np.abs(moved) <= half + thick + PALM_MARGIN_M) & (np.abs(across) <= wide / 2 + PALM_SIDE_M)
    if palm.any() and float(z[palm].max()) > edge + spec.head_depth_m - PALM_ROOM_M:
        return None
    return shift, span


def _sloped(along: np.ndarray, across: np.ndarray, z: np.ndarray, solid: np.ndarray, edge: float, span: float,
            spec: GripperSpec, pixel_m: float) -> bool:
    """The profile narrows fast above the plates' lower edge: they would meet it there on a face that leans in, and
    the squeeze would drive the object down into the table and, once lifted, out of the jaws."""
    thick, wide = spec.plate_m
    above = solid & (np.abs(across) <= wide / 2 + pixel_m) & (z > edge + SLOPE_DZ_M - EDGE_ROOM_M) & (
        np.abs(along) <= spec.opening_m / 2 + thick + 2 * pixel_m)
    if not above.any():
        return False  # a low object: the plates hold it by its foot
    narrower = span - (float(along[above].max() - along[above].min()) + pixel_m)
    return narrower > 2 * MAX_LEAN * SLOPE_DZ_M
