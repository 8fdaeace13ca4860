"""depth_floor: the least-squares rotation that a depth map pulls toward, on a plane with a known rotation."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from render_scripts import depth_floor, ycb

K = ycb.K_matrix(520.0, 530.0, 81.3, 58.7)


def plane_depth(n, d, w=160, h=120):
    """z-depth of the plane n·p = d (camera frame) at every pixel."""
    u = (np.arange(w) - K[0, 2]) / K[0, 0]
    v = (np.arange(h) - K[1, 2]) / K[1, 1]
    ray = np.stack([np.broadcast_to(u[None, :], (h, w)), np.broadcast_to(v[:, None], (h, w)), np.ones((h, w))], -1)
    return d / (ray @ n)


def facets(normals, rot=np.eye(3), w=180, h=120):
    """Three vertical stripes, each a plane through (0, 0, 0.8) with its own normal (a rigid rotation of all of
    them with ``rot``): unlike a single plane, every rotation changes this depth map."""
    out = np.zeros((h, w))
    for i, n in enumerate(normals):
        n = rot @ (np.asarray(n, float) / np.linalg.norm(n))
        d = plane_depth(n, n @ (rot @ np.array([0.0, 0.0, 0.8])), w, h)
        out[:, i * w // 3:(i + 1) * w // 3] = d[:, i * w // 3:(i + 1) * w // 3]
    return out


NORMALS = [(0.5, 0.1, -1.0), (0.0, -0.4, -1.0), (-0.5, 0.2, -1.0)]


def test_recovers_a_small_rotation_of_a_rigid_surface_and_zero_without_one():
    clean = facets(NORMALS)
    label = np.ones(clean.shape, np.uint8)
    w0 = np.radians([0.05, -0.03, 0.04])
    moved = facets(NORMALS, Rotation.from_rotvec(w0).as_matrix())
    out = depth_floor.floor(clean, moved, label, 1, K, draws=0)
    got = np.radians(out["frame_rotation_deg"])
    assert np.allclose(got, w0, rtol=0.03, atol=2e-6), (np.degrees(got), np.degrees(w0))
    assert out["pixels"] > 0.7 * clean.size
    # with all six degrees of freedom free the same rotation comes out, and no translation
    assert np.allclose(np.radians(out["full_rotation_deg"]), w0, rtol=0.05, atol=3e-6), out["full_rotation_deg"]
    assert np.allclose(out["full_translation_mm"], 0.0, atol=0.02), out["full_translation_mm"]
    still = depth_floor.floor(clean, clean, label, 1, K, draws=0)
    assert np.allclose(still["frame_rotation_deg"], 0.0, atol=1e-9)


def test_fresh_draws_and_the_iid_prediction_are_reported_and_bad_input_is_named(tmp_path):
    clean = facets(NORMALS)
    label = np.ones(clean.shape, np.uint8)
    out = depth_floor.floor(clean, clean + 0.002 * np.random.default_rng(1).standard_normal(clean.shape),
                            label, 1, K, draws=3)
    assert out["draws"] == 3 and len(out["draws_rms_deg"]) == 3
    assert all(v > 0 for v in out["iid_std_deg"])
    with pytest.raises(ValueError, match="interior pixels"):
        depth_floor.floor(clean, clean, np.zeros_like(label), 1, K, draws=0)
    assert depth_floor.main(["--twin", str(tmp_path), "--video", "0050", "--frame", "1",
                             "--object", "003_cracker_box"]) == 2
