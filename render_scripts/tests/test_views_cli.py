"""The views CLI end to end (tiny images, both renderers), fetch_ycb offline, data-root errors."""
from __future__ import annotations

import json

import numpy as np
import pytest

from render_scripts import cameras, coverage, fetch_ycb, views, ycb
from render_scripts.exr import read_depth_exr


@pytest.mark.parametrize("renderer", ["pyrender", "mitsuba"])
def test_views_layout_and_geometry(renderer, ycb_root, tmp_path):
    from PIL import Image
    out = tmp_path / "views"
    argv = ["--object", "006_mustard_bottle", "--renderer", renderer, "--out", str(out),
            "--n-views", "4", "--width", "48", "--height", "40", "--fx", "60", "--fy", "52",
            "--max-texture", "256", "--spp", "4", "--ycb-root", str(ycb_root)]
    assert views.main(argv) == 0
    meta = json.loads((out / "transforms.json").read_text())
    for key in ("fl_x", "fl_y", "cx", "cy", "w", "h", "camera_angle_x", "aabb_scale", "object",
                "model_frame", "renderer", "split", "background", "aabb_obj", "lighting", "mesh_sha256"):
        assert key in meta, key
    assert meta["renderer"] == renderer and meta["model_frame"] == "Y" and meta["split"] == "train"
    assert (meta["fl_x"], meta["fl_y"]) == (60.0, 52.0)
    assert meta["mesh_sha256"] == ycb.sha256_file(ycb_root / "models/006_mustard_bottle/textured.obj")
    assert len(meta["frames"]) == 4
    lo, hi = np.array(meta["aabb_obj"])
    for f in meta["frames"]:
        K = np.array(f["K"])
        T = np.array(f["T_cam_obj"])
        assert meta["cx"] == K[0, 2] + 0.5 and meta["cy"] == K[1, 2] + 0.5
        np.testing.assert_allclose(np.array(f["transform_matrix"]), cameras.invert(T) @ cameras.CV_TO_GL,
                                   atol=1e-12)
        rgb = np.asarray(Image.open(out / f["file_path"]))
        mask = np.asarray(Image.open(out / f["mask_file_path"]))
        depth = read_depth_exr(out / f["depth_file_path"])
        assert rgb.shape == (40, 48, 3) and mask.dtype == np.uint8 and depth.dtype == np.float32
        assert set(np.unique(mask)) <= {0, 255} and (mask > 0).sum() > 50
        assert ((depth > 0) == (mask > 0)).all()
        if renderer == "pyrender":
            assert (rgb[mask == 0] == 0).all()
        # every depth pixel back-projects into the object's AABB (frame Y)
        v, u = np.nonzero(depth > 0)
        z = depth[v, u].astype(np.float64)
        p_cam = np.stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z], 1)
        p_obj = (p_cam - T[:3, 3]) @ T[:3, :3]
        assert (p_obj > lo - 1e-4).all() and (p_obj < hi + 1e-4).all()
    # a second run skips the complete output
    mtime = (out / "transforms.json").stat().st_mtime_ns
    assert views.main(argv) == 0
    assert (out / "transforms.json").stat().st_mtime_ns == mtime
    # a request for another size re-renders instead of reusing the folder
    if renderer == "pyrender":
        argv2 = [a for a in argv]
        argv2[argv2.index("--width") + 1] = "32"
        assert views.main(argv2) == 0
        meta2 = json.loads((out / "transforms.json").read_text())
        assert meta2["w"] == 32
        assert np.asarray(Image.open(out / meta2["frames"][0]["file_path"])).shape == (40, 32, 3)


def test_test_split_is_interleaved_with_train():
    for layout in ("rings", "icosphere"):
        if layout == "rings":
            tr = cameras.ring_directions(30, [-20, 20, 55], "train")
            te = cameras.ring_directions(30, [-20, 20, 55], "test")
        else:
            tr = cameras.icosphere_directions(30, "train")
            te = cameras.icosphere_directions(30, "test")
        np.testing.assert_allclose(np.linalg.norm(te, axis=1), 1.0)
        # no test view coincides with a train view
        d = np.linalg.norm(te[:, None] - tr[None], axis=2).min(1)
        assert d.min() > 0.05, layout


def _view_dirs(argv):
    """Unit directions (object centre -> camera) of the views the CLI would render for argv."""
    args = views.parse_args(["--object", "x", "--out", "x"] + argv)
    return np.array([coverage.camera_direction(T) for T in views.view_poses(args, np.zeros(3), 1.0)])


def test_default_layout_covers_the_whole_sphere_and_test_views_are_off_the_lattice():
    # The default training views must leave no viewing direction far from a training view: the old ring default
    # left 21-43 % of the YCB-Video frames more than 15 deg away (render_scripts.coverage).
    train = _view_dirs([])
    test = _view_dirs(["--split", "test"])
    assert len(train) == 150 and len(test) == 30
    rng = np.random.default_rng(1)
    probe = rng.normal(size=(4000, 3))
    probe /= np.linalg.norm(probe, axis=1, keepdims=True)
    nearest_deg = coverage.nearest_direction_deg
    assert nearest_deg(probe, train).max() < 13.0
    rings = _view_dirs(["--layout", "rings"])
    assert nearest_deg(probe, rings).max() > 30.0
    # held-out views test more than interpolation between neighbours: median >= 5 deg from the train lattice
    assert np.median(nearest_deg(test, train)) > 5.0


def test_missing_object_is_a_one_line_error(ycb_root, tmp_path, capsys):
    rc = views.main(["--object", "999_nothing", "--out", str(tmp_path / "v"), "--ycb-root", str(ycb_root)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "\n" not in err and "999_nothing" in err and "model_frames.json" in err


def test_missing_data_root_says_how_to_get_it(tmp_path):
    with pytest.raises(ycb.DataError, match="YCB_ROOT.*fetch-ycb"):
        ycb.find_ycb_root(str(tmp_path / "nowhere"))


def test_fetch_ycb_offline_is_one_clean_line(tmp_path, capsys):
    # port 9 (discard) on localhost: refused at once, whatever the machine's network
    rc = fetch_ycb.main(["--dest", str(tmp_path), "--objects", "006_mustard_bottle",
                         "--base-url", "http://127.0.0.1:9/data/google", "--timeout", "5"])
    err = capsys.readouterr().err.strip()
    assert rc == 1 and "\n" not in err and err.startswith("fetch_ycb: cannot download 006_mustard_bottle")
