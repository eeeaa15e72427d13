"""The RankSVM and its calibration on problems with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from perception.grasp.ranker import RankModel, fit_platt, fit_ranker, pairs, pairwise_accuracy, score_auc


def _ranking_problem(seed: int, images: int = 40, per_image: int = 8, dims: int = 20):
    w_true = np.random.default_rng(99).normal(size=dims)  # the same utility for every draw of images
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(images * per_image, dims))
    groups = np.repeat(np.arange(images), per_image)
    x += rng.normal(size=(images, dims))[groups] * 3.0  # each image shifts every rectangle: only order within counts
    utility = x @ w_true
    labels = np.zeros(len(x))
    for g in range(images):
        idx = np.flatnonzero(groups == g)
        labels[idx[np.argsort(-utility[idx])[:3]]] = 1.0  # the 3 best of each image are good
    return x, labels, groups, w_true


def test_pairs_stay_inside_an_image_and_go_good_before_bad():
    labels = np.array([1, 0, 0, 1, 0])
    groups = np.array([0, 0, 0, 1, 1])
    assert sorted(map(tuple, pairs(labels, groups))) == [(0, 1), (0, 2), (3, 4)]


def test_ranker_learns_the_order_and_generalises_to_new_images():
    x, y, g, w_true = _ranking_problem(0)
    model = fit_ranker(x, y, g, c=0.1)
    assert pairwise_accuracy(model, x, y, g) > 0.95
    cos = model.weights @ w_true / np.linalg.norm(model.weights) / np.linalg.norm(w_true)
    assert cos > 0.7  # it found the direction of the true utility
    xt, yt, gt, _ = _ranking_problem(1)  # images it never saw
    assert pairwise_accuracy(model, xt, yt, gt) > 0.85


def test_platt_calibration_is_monotone_and_matches_rates():
    rng = np.random.default_rng(2)
    s = rng.normal(size=4000)
    p_true = 1 / (1 + np.exp(-(2.0 * s - 0.5)))
    y = rng.uniform(size=s.size) < p_true
    a, b = fit_platt(s, y)
    assert a == pytest.approx(2.0, rel=0.15) and b == pytest.approx(-0.5, abs=0.15)
    model = RankModel(np.zeros(3), 0.0, (a, b))
    assert model.confidence(1.0) > model.confidence(0.0)


def test_saved_model_round_trips_and_rejects_garbage(tmp_path):
    model = RankModel(np.arange(5.0), 0.5, (1.5, -0.2))
    model.save(tmp_path / "m.npz")
    back = RankModel.load(tmp_path / "m.npz")
    assert np.array_equal(back.weights, model.weights) and back.platt == model.platt
    np.savez(tmp_path / "bad.npz", weights=np.array([np.nan, 1.0]), bias=0.0, platt=np.array([1.0, 0.0]))
    with pytest.raises(ValueError, match="finite"):
        RankModel.load(tmp_path / "bad.npz")


def test_pointwise_term_learns_what_differs_between_images():
    """Feature 0 is the same for every rectangle of an image (as the object's size is) and sets how many of
    the image's rectangles hold; the other features order them within it. Pairs alone cannot see feature 0;
    the pointwise term weighs it, and scores then compare across images."""
    rng = np.random.default_rng(4)
    images, per_image, dims = 60, 8, 6
    groups = np.repeat(np.arange(images), per_image)
    x = rng.normal(size=(images * per_image, dims))
    x[:, 0] = rng.normal(size=images)[groups]
    utility = 2.0 * x[:, 0] + x[:, 1] + 0.5 * x[:, 2]
    y = (utility > 0).astype(float)
    pairs_only = fit_ranker(x, y, groups, c=0.1)
    both = fit_ranker(x, y, groups, c=0.1, pointwise=1.0)
    assert abs(pairs_only.weights[0]) < 1e-6  # it cancels in every within-image difference
    assert both.weights[0] > 0.5 * both.weights[1]
    assert score_auc(both.score(x), y) > score_auc(pairs_only.score(x), y) + 0.1
    assert pairwise_accuracy(both, x, y, groups) > 0.9  # and it still orders within images
    assert np.mean((both.score(x) > 0) == (y > 0)) > 0.85  # the common threshold sits at score 0
