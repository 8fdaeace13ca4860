"""The silhouette-vs-edge measures of :mod:`render_scripts.edge_fit` on synthetic images.

A bright disc on a dark background: its outline scored against its own edges is within a pixel, a
disc drawn 3 px smaller scores worse, and the normal-offset profile of a disc whose image edge lies
2 px inside the outline reads about -2 px (the sign convention: + = outside the outline).
"""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("cv2")
pytest.importorskip("scipy")

from render_scripts import edge_fit  # noqa: E402

H, W = 120, 160


def disc(r: float) -> np.ndarray:
    y, x = np.mgrid[0:H, 0:W]
    return (x - 80.0) ** 2 + (y - 60.0) ** 2 <= r * r


def image_of(mask: np.ndarray) -> np.ndarray:
    img = np.full((H, W, 3), 30, np.uint8)
    img[mask] = 200
    return img


def test_outline_of_own_edges_scores_best():
    label = disc(30).astype(np.uint8)
    depth = np.where(label > 0, 1.0, 0.0).astype(np.float32)
    outline = edge_fit.own_outline(label, depth, 1)
    assert outline.sum() > 100
    dist = edge_fit.edge_distance(image_of(disc(30)), (30, 80))
    own = edge_fit.score(dist, outline, 8.0)
    small = edge_fit.score(dist, edge_fit.own_outline(disc(27).astype(np.uint8), depth, 1), 8.0)
    assert own["mean_trunc_px"] < 1.0
    assert small["mean_trunc_px"] > own["mean_trunc_px"] + 1.5


def test_occluded_outline_is_left_out():
    label = disc(30).astype(np.uint8)
    depth = np.where(label > 0, 1.0, 0.0).astype(np.float32)
    occ = np.zeros_like(label, bool)
    occ[:, 80:] = True
    label2 = np.where(occ, 2, label).astype(np.uint8)
    depth2 = np.where(occ, 0.5, depth).astype(np.float32)  # a nearer object covers the right half
    n_all = edge_fit.own_outline(label, depth, 1).sum()
    n_vis = edge_fit.own_outline(label2, depth2, 1).sum()
    assert n_vis < 0.6 * n_all


def test_normal_offsets_sign_and_size():
    mask = disc(30)
    outline = edge_fit.own_outline(mask.astype(np.uint8), mask.astype(np.float32), 1)
    grey_same = image_of(mask).astype(np.float32).mean(axis=2)
    grey_inside = image_of(disc(28)).astype(np.float32).mean(axis=2)
    same = edge_fit.normal_offsets(grey_same, mask, outline)
    inside = edge_fit.normal_offsets(grey_inside, mask, outline)
    assert abs(np.mean(inside) - np.mean(same) + 2.0) < 0.6, (np.mean(same), np.mean(inside))
