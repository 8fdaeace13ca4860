"""The GT refinement (:mod:`render_scripts.gt_refine`): its pieces on synthetic data, and its check on a twin.

The twin test renders a 4-frame twin of YCB-Video 0001 (small textures), injects the kinds of GT error seen on the
real clips (a colour-depth offset of (-3.4, +2.6) px, every object turned 3 deg and moved 3 mm, every camera
jittered 0.1 deg / 0.7 mm per axis), refines, and asks for every object within 1 mm and 0.3 deg of its true pose
in every frame and the offset within 0.5 px; the injected errors are several times those bounds, so a refinement
that returns its start fails. It also writes the refined GT of two frames with the CLI and reads the files back.
It needs the YCB data (skips without it; fails with CI=true).
"""
from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("cv2")

from render_scripts import gt_observe, gt_refine, gt_report  # noqa: E402

from render_scripts.testing import missing_data  # noqa: E402


def test_colour_projection_jacobians_match_finite_differences():
    K = np.array([[1066.8, 0, 313.0], [0, 1067.5, 241.3], [0, 0, 1]])
    rng = np.random.default_rng(0)
    Z = rng.uniform([-0.2, -0.2, 0.7], [0.2, 0.2, 1.2], (5, 3))
    reg = np.array([-3.0, 2.0, -0.02, np.radians(0.5)])
    u, D, Jr = gt_refine.colour_project(K, Z, reg)
    for j in range(3):
        dZ = np.zeros(3)
        dZ[j] = 1e-6
        num = (gt_refine.colour_project(K, Z + dZ, reg)[0] - gt_refine.colour_project(K, Z - dZ, reg)[0]) / 2e-6
        np.testing.assert_allclose(D[:, :, j], num, rtol=1e-5, atol=1e-3)
    for j in range(4):
        dr = np.zeros(4)
        dr[j] = 1e-7
        num = (gt_refine.colour_project(K, Z, reg + dr)[0] - gt_refine.colour_project(K, Z, reg - dr)[0]) / 2e-7
        np.testing.assert_allclose(Jr[:, :, j], num, rtol=1e-5, atol=1e-3)
    # the registration as a camera: K_colour R_colour_cam X lands on the same pixels
    Kc, Rc = gt_refine.colour_camera(K, reg)
    p = (Z @ Rc.T) @ Kc.T
    np.testing.assert_allclose(p[:, :2] / p[:, 2:], u, atol=1e-9)
    # and a pixel of the depth / GT image maps to its colour pixel the same way
    uv = Z[:, :2] / Z[:, 2:] * [K[0, 0], K[1, 1]] + K[:2, 2]
    np.testing.assert_allclose(gt_refine.colour_pixels(K, reg, uv), u, atol=1e-9)


def test_static_decomposition_recovers_a_static_scene():
    rng = np.random.default_rng(1)
    W = np.tile(np.eye(4), (3, 1, 1))
    C = np.tile(np.eye(4), (5, 1, 1))
    for T in list(W) + list(C[1:]):
        T[:3, :3] = gt_refine.exp_so3(rng.normal(0, 0.3, 3))
        T[:3, 3] = rng.normal(0, 0.2, 3)
    W[:, 2, 3] += 1.0
    T = np.einsum("fij,ojk->foik", C, W)
    C2, W2, res_mm, res_deg = gt_refine.static_decomposition(T)
    assert res_mm < 1e-9 and res_deg < 1e-9
    np.testing.assert_allclose(np.einsum("fij,ojk->foik", C2, W2), T, atol=1e-12)


@pytest.mark.parametrize("edge", [30.0, 30.3, 30.5, 30.8])
def test_colour_edges_are_sub_pixel_and_found_between_equal_greys(edge):
    h, w = 40, 60
    x = np.arange(w)
    frac = np.clip(edge - (x - 0.5), 0, 1)          # area of each pixel left of the edge
    left, right = np.array([200.0, 60.0, 40.0]), np.array([60.0, 140.0, 40.0])   # red | green, equal-ish grey
    img = np.broadcast_to((frac[:, None] * left + (1 - frac[:, None]) * right)[None], (h, w, 3))
    em = gt_observe.EdgeMap(np.rint(img).astype(np.uint8))
    sel = np.abs(em.pos[:, 0] - edge) < 3
    assert sel.sum() >= h - 4
    assert abs(em.pos[sel, 0].mean() - edge) < 0.05
    ok, e, d, dist, _ = em.associate(np.array([[edge + 2.0, 20.0]]))
    assert ok[0] and abs(e[0, 0] - edge) < 0.1 and abs(abs(d[0, 0]) - 1) < 1e-3


def test_depth_edges_lie_half_a_pixel_out_of_the_near_surface():
    depth = np.full((30, 40), 2.0, np.float32)
    depth[10:20, 12:25] = 1.0
    de = gt_observe.DepthEdgeMap(depth)
    xs = de.pos[np.abs(de.dir[:, 0]) > 0.5, 0]
    assert set(np.round(xs, 2)) == {11.5, 24.5}
    assert set(np.round(de.pos[np.abs(de.dir[:, 1]) > 0.5, 1], 2)) == {9.5, 19.5}


@pytest.fixture(scope="module")
def twin_0001(ycb_root, tmp_path_factory):
    if not (ycb_root / "poses" / "index.json").is_file():
        missing_data(f"YCB-Video poses missing: {ycb_root / 'poses/index.json'}")
    return tmp_path_factory.mktemp("gt_twin")


def test_twin_check_recovers_injected_errors(twin_0001, ycb_root):
    res = gt_report.twin_check(ycb_root, "0001", "1:4", twin_0001, offset=(-3.4, 2.6), rot_deg_=3.0, trans_mm=3.0,
                               frame_deg=0.1, frame_mm=0.7, seed=0, max_texture=256)
    before, after = res["before"], res["after"]
    # the start is far outside the bounds: returning it fails
    assert max(b["trans_mm_max"] for b in before.values()) > 3
    assert max(b["rot_deg_max"] for b in before.values()) > 1.5
    worst = {name: (a["trans_mm_max"], a["rot_deg_max"]) for name, a in after.items()}
    assert res["offset_error_px"] <= 0.5, res["registration_found"]
    assert all(t <= 1.0 and r <= 0.3 for t, r in worst.values()), worst
    rg = res["registration_found"]
    assert abs(rg["scale"]) < 0.002 and abs(rg["roll_deg"]) < 0.1, rg


def test_refine_cli_writes_the_documented_files(twin_0001, ycb_root, tmp_path):
    out = tmp_path / "refined"
    argv = ["refine", "--data", str(twin_0001 / "data"), "--videos", "0001", "--frames", "1:2", "--out", str(out),
            "--report", str(tmp_path / "audit.md"), "--ycb-root", str(ycb_root), "--outer", "2", "--max-texture",
            "64", "--quiet"]
    assert gt_refine.main(argv) == 0
    rec = json.loads((out / "0001" / "000002-gt.json").read_text())
    assert {"video", "frame", "K", "K_colour", "R_colour_cam", "colour_registration", "T_cam_world",
            "objects"} <= set(rec)
    assert rec["frame"] == 2 and set(rec["objects"]) == {"002_master_chef_can", "003_cracker_box", "004_sugar_box",
                                                         "006_mustard_bottle"}
    T = np.array(rec["objects"]["003_cracker_box"]["T_cam_obj"])
    assert T.shape == (4, 4) and np.allclose(T[3], [0, 0, 0, 1]) and np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3))
    summary = json.loads((out / "0001" / "refine.json").read_text())
    assert summary["frames"] == [1, 2] and "003_cracker_box" in summary["objects"]
    assert (tmp_path / "audit.md").read_text().startswith("# GT audit")


def test_refine_cli_errors_name_the_file(ycb_root, tmp_path, capsys):
    assert gt_refine.main(["refine", "--data", str(tmp_path), "--videos", "0001", "--out", str(tmp_path / "o"),
                           "--ycb-root", str(ycb_root), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gt_refine: ") and str(tmp_path / "0001") in err and len(err.strip().splitlines()) == 1
