"""The planner's shortcuts change nothing it ranks: FPFH and normals made only where rectangles reach, the spread of
the best rectangles in one pass per pick, and the shipped ranking on the held-out images."""

from __future__ import annotations

import json

import numpy as np

from app.planner.data import held_out_images
from app.planner.speed import differences, rank_images, reference_path
from perception.grasp.features import fpfh, fpfh_within, normals_and_curvature
from perception.grasp.planner import _spread, candidate_reach


def _surface(seed: int, h: int = 40, w: int = 48) -> tuple[np.ndarray, np.ndarray]:
    """A bumpy surface's points (H, W, 3) (m) and unit normals."""
    rng = np.random.default_rng(seed)
    ys, xs = np.mgrid[:h, :w] * 0.003
    z = 0.02 * np.sin(xs * 40) * np.cos(ys * 30) + rng.normal(0, 0.0005, (h, w))
    points = np.stack([xs, ys, z], axis=-1)
    normals = rng.normal(0, 0.2, (h, w, 3)) + [0, 0, 1]
    return points, normals / np.linalg.norm(normals, axis=-1, keepdims=True)


def test_fpfh_inside_a_box_is_the_whole_maps_there_and_zero_elsewhere() -> None:
    points, normals = _surface(0)
    whole = fpfh(points, normals)
    for box in ((10, 30, 12, 40), (0, 17, 0, 48), (25, 40, 30, 48), (0, 40, 0, 48)):  # inside, at the edges, all
        part = fpfh_within(points, normals, box)
        r0, r1, c0, c1 = box
        assert np.array_equal(part[r0:r1, c0:c1], whole[r0:r1, c0:c1]), box
        outside = np.ones(points.shape[:2], bool)
        outside[r0:r1, c0:c1] = False
        assert not part[outside].any(), box


def test_the_spread_keeps_what_the_one_by_one_loop_kept() -> None:
    """Against the loop it replaced: in ranking order, keep a rectangle more than 4 px from every one kept."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        centres = rng.integers(0, 30, (300, 2)).astype(float)
        ranking = rng.normal(size=300)
        kept: list[int] = []
        for i in np.argsort(-ranking):
            if all(np.hypot(*(centres[i] - centres[k])) > 4.0 for k in kept):
                kept.append(int(i))
            if len(kept) == 7:
                break
        assert _spread(centres, ranking, 7) == kept


def test_the_reach_holds_every_candidate_of_an_object_at_the_frames_edge() -> None:
    mask = np.zeros((128, 128), bool)
    mask[2:10, 100:126] = True
    r0, r1, c0, c1 = candidate_reach(mask)
    assert (r0, r1) == (0, 10 + 21) and (c0, c1) == (100 - 21, 128)


def test_every_candidate_scores_the_same_with_the_fpfh_made_everywhere() -> None:
    """On held-out images, both heads' candidates: the FPFH and the normals made only where they reach give the
    scores of the two made over the whole frame, to the bit."""
    from app.planner.data import label_frame
    from perception.grasp import planner
    from perception.grasp.features import LinearScorer
    from perception.grasp.weights import load_weights

    models = load_weights(("jamming", "parallel"))
    for d in held_out_images(None)[:3]:
        near, whole = (planner.prepare(label_frame(d), planner.TABLE_RGB, anywhere=a) for a in (False, True))
        for name, model in models.items():
            rects = planner.candidates(near.mask, name) + [planner.centroid_rect(near.mask, name)]
            a = LinearScorer(near.features, model.weights, model.bias).score(rects)
            b = LinearScorer(whole.features, model.weights, model.bias).score(rects)
            assert len(rects) > 50 and np.array_equal(a, b), (name, np.abs(a - b).max())


def test_the_planner_ranks_the_held_out_images_as_the_reference_does() -> None:
    """The first four of the shipped held-out images (`gripcell bench planner` checks all 38): every rectangle of
    both heads' rankings, in order, with its score."""
    reference = json.loads(reference_path().read_text())[:4]
    ranked = rank_images(held_out_images(None)[:4])
    assert sum(len(r["top"]["parallel"]) for r in ranked) > 4, "no rankings: the test would prove nothing"
    assert differences(ranked, reference) == []


def test_normals_inside_a_box_are_the_whole_images_there_and_the_tables_elsewhere() -> None:
    points, _ = _surface(1)
    whole_n, whole_c = normals_and_curvature(points)
    for box in ((10, 30, 12, 40), (0, 17, 0, 48), (0, 40, 0, 48)):
        n, c = normals_and_curvature(points, within=box)
        r0, r1, c0, c1 = box
        assert np.array_equal(n[r0:r1, c0:c1], whole_n[r0:r1, c0:c1]) and np.array_equal(c[r0:r1, c0:c1], whole_c[r0:r1, c0:c1])
        outside = np.ones(points.shape[:2], bool)
        outside[r0:r1, c0:c1] = False
        assert np.all(n[outside] == (0.0, 0.0, 1.0)) and not c[outside].any(), box
