"""Twin of YCB-Video 0050 frame 629: native format, skipping, and agreement with the real depth.

The real-data test renders the twin through the CLI (``--clean-depth``) and compares, at pixels
the twin labels as cracker box / mustard bottle / power drill where the real sensor has depth, the
**noise-free** twin depth (``clean_depth/``) with ``real/0050/000629-depth.png``: median |diff|
<= 5 mm per object. The sensor-noised depth (``data/``) is checked against the same bound.
Skips when the YCB data is missing.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from render_scripts import noise_check, twin, ycb

OBJECTS = {"003_cracker_box": 2, "006_mustard_bottle": 5, "035_power_drill": 15}


@pytest.fixture(scope="module")
def twin_0050(ycb_root, tmp_path_factory):
    if not (ycb_root / "real" / "0050" / "000629-depth.png").is_file():
        pytest.skip(f"real frame missing: {ycb_root / 'real/0050/000629-depth.png'}")
    out = tmp_path_factory.mktemp("twin")
    argv = ["--video", "0050", "--frames", "629", "--out", str(out), "--clean-depth",
            "--max-texture", "256", "--quiet", "--ycb-root", str(ycb_root)]
    assert twin.main(argv) == 0
    return out, argv


def _png(path):
    from PIL import Image
    return np.asarray(Image.open(path))


@pytest.mark.parametrize("which", ["clean_depth", "data"])
def test_depth_agrees_with_real_frame_629(twin_0050, ycb_root, which):
    out, _ = twin_0050
    real = _png(ycb_root / "real/0050/000629-depth.png").astype(np.float64) / 10000
    d = _png(out / which / "0050/000629-depth.png").astype(np.float64) / 10000
    label = _png(out / "data/0050/000629-label.png")
    for obj, cls in OBJECTS.items():
        sel = (label == cls) & (real > 0) & (d > 0)
        assert sel.sum() > 2000, f"{obj}: only {sel.sum()} compared pixels"
        med = np.median(np.abs(d[sel] - real[sel]))
        assert med <= 0.005, f"{which}: {obj} median |twin - real| = {med * 1000:.2f} mm"


def test_native_format(twin_0050, ycb_root):
    import scipy.io as sio
    out, _ = twin_0050
    d = out / "data" / "0050"
    color = _png(d / "000629-color.png")
    depth = _png(d / "000629-depth.png")
    label = _png(d / "000629-label.png")
    assert color.shape == (480, 640, 3) and color.dtype == np.uint8
    assert depth.shape == (480, 640) and depth.dtype == np.uint16
    assert label.dtype == np.uint8
    objs = ycb.video_objects(ycb_root, "0050")
    ids = [ycb.class_index(ycb_root, o) for o in objs]
    assert set(np.unique(label)) <= {0, *ids} and set(OBJECTS.values()) <= set(np.unique(label))
    meta = sio.loadmat(d / "000629-meta.mat")
    N = len(objs)
    assert meta["poses"].shape == (3, 4, N) and meta["poses"].dtype == np.float64
    assert meta["cls_indexes"].reshape(-1).tolist() == ids
    assert int(meta["factor_depth"].squeeze()) == 10000
    K = meta["intrinsic_matrix"]
    np.testing.assert_allclose(K, ycb.K_matrix(*ycb.CAMERA_UW))
    gt = json.loads((ycb_root / "real/0050/gt.json").read_text())
    f629 = [f for f in gt["frames"] if f["frame"] == 629][0]
    for j, o in enumerate(objs):
        T = np.array(f629["objects"][o])
        np.testing.assert_allclose(meta["poses"][:, :, j], T[:3, :4], atol=2e-6)
        c = K @ T[:3, 3]
        np.testing.assert_allclose(meta["center"][j], c[:2] / c[2], atol=1e-6)
    boxes = (d / "000629-box.txt").read_text().split("\n")
    assert [b.split()[0] for b in boxes if b] == objs
    for b in boxes:
        if b:
            x1, y1, x2, y2 = map(float, b.split()[1:])
            assert 0 <= x1 < x2 <= 639 and 0 <= y1 < y2 <= 479
    assert (out / "image_sets" / "twin.txt").read_text().split() == ["0050/000629"]
    assert (out / "image_sets" / "classes.txt").read_text() == (ycb_root / "image_sets/classes.txt").read_text()
    for o in objs:
        assert (out / "models" / o / "points.xyz").is_file()
    cfg = json.loads((out / "twin_config" / "0050.json").read_text())
    assert cfg["angle_table_normal_vs_gravity_deg"] < 15


def test_rendered_frames_are_skipped(twin_0050, capsys):
    out, argv = twin_0050
    p = out / "data" / "0050" / "000629-color.png"
    before = p.stat().st_mtime_ns
    assert twin.main([a for a in argv if a != "--quiet"]) == 0
    assert p.stat().st_mtime_ns == before
    assert "1 already rendered" in capsys.readouterr().out


def test_twin_depth_noise_is_as_fine_as_the_real_sensors_on_629(twin_0050, ycb_root, tmp_path):
    # the twin's default sensor model was calibrated on this frame (sensor.py): same fine-scale noise, whole mm
    out, _ = twin_0050
    base = ["--real", str(ycb_root / "real/0050/000629-depth.png"), "--twin", str(out), "--video", "0050",
            "--frame", "629"]
    assert noise_check.main(base + ["--json", str(tmp_path / "now.json")]) == 0
    now = json.loads((tmp_path / "now.json").read_text())
    assert {r["object"] for r in now["rows"]} >= set(OBJECTS)
    assert 0.7 < now["median_ratio"] < 1.4, now["median_ratio"]
    assert now["real_step_m"] == pytest.approx(0.001) and now["twin_step_m"] == pytest.approx(0.001)
    # Nguyen's model as published (the twins before 15 Dec) is about twice as noisy as the real sensor here
    old = '{"sigma_scale": 1, "noise_block": 2, "quant_m": 0.0001}'
    assert noise_check.main(base + ["--sensor", old, "--draws", "1", "--json", str(tmp_path / "old.json")]) == 0
    assert json.loads((tmp_path / "old.json").read_text())["median_ratio"] > 1.6


def test_a_twin_of_another_sensor_model_is_refused(twin_0050, ycb_root, tmp_path, capsys):
    out, argv = twin_0050
    other = tmp_path / "other"
    (other / "twin_config").mkdir(parents=True)
    cfg = json.loads((out / "twin_config" / "0050.json").read_text())
    assert cfg["no_noise"] is False and cfg["sensor_model"]["sigma_scale"] == 0.5
    cfg["sensor_model"]["sigma_scale"] = 1.0
    (other / "twin_config" / "0050.json").write_text(json.dumps(cfg))
    argv2 = list(argv)
    argv2[argv2.index("--out") + 1] = str(other)
    assert twin.main(argv2) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "0050.json" in err and "sigma_scale 1.0 -> 0.5" in err
    assert not (other / "data").exists()
    # the same request with --no-noise does not care about the noise model, but a recorded no_noise does
    cfg["no_noise"] = True
    (other / "twin_config" / "0050.json").write_text(json.dumps(cfg))
    assert twin.main(argv2) == 2
    assert "no_noise True, asked False" in capsys.readouterr().err


def test_parse_frames():
    assert twin.parse_frames("1:5", 10) == [1, 2, 3, 4, 5]
    assert twin.parse_frames("8:", 10) == [8, 9, 10]
    assert twin.parse_frames("3,1,3", 10) == [1, 3]
    with pytest.raises(ValueError, match="outside 1..10"):
        twin.parse_frames("11", 10)
    with pytest.raises(ValueError, match="cannot parse"):
        twin.parse_frames("a:b", 10)


def test_gravity_from_rolled_free_camera_axes():
    """Camera x axes horizontal in every frame -> gravity is recovered exactly."""
    rng = np.random.default_rng(1)
    g_world = np.array([0.0, 0.0, -1.0])
    T = []
    for _ in range(40):
        yaw, pitch = rng.uniform(0, 2 * np.pi), rng.uniform(0.3, 1.2)
        x = np.array([np.cos(yaw), np.sin(yaw), 0.0])           # horizontal
        fwd = np.array([-np.sin(yaw) * np.cos(pitch), np.cos(yaw) * np.cos(pitch), -np.sin(pitch)])
        y = np.cross(fwd, x)
        R_world_cam = np.stack([x, y, fwd], 1)
        M = np.eye(4)
        M[:3, :3] = R_world_cam.T  # T_cam_obj with obj = world
        T.append(M)
    T = np.array(T)
    g = twin.estimate_gravity(T, 0)
    np.testing.assert_allclose(g, T[0, :3, :3] @ g_world, atol=1e-9)


def test_support_plane_touches_lowest_points():
    """Three boxes standing on the plane z = 0 ('down' = +z, objects at z < 0); gravity guess 10 deg off."""
    rng = np.random.default_rng(2)
    clouds = []
    for cx, cy, hx, hy, hz in ((0.0, 0.0, 0.05, 0.03, 0.1), (0.2, 0.05, 0.03, 0.03, 0.05),
                               (-0.1, 0.2, 0.04, 0.06, 0.08)):
        p = rng.uniform(-1, 1, (400, 3))
        ax = rng.integers(0, 3, 400)
        p[np.arange(400), ax] = np.sign(p[np.arange(400), ax])  # on the box surface
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
        p = np.concatenate([p, corners])
        clouds.append(p * [hx, hy, hz] + [cx, cy, -hz])
    pts = np.concatenate(clouds)
    g = np.array([np.sin(np.deg2rad(10)), 0.0, np.cos(np.deg2rad(10))])
    n, h = twin.support_plane(pts, g)
    np.testing.assert_allclose(n, [0, 0, 1], atol=1e-9)
    assert abs(h) < 1e-12 and (pts @ n <= h + 1e-12).all()


def test_overlay_writes_the_comparison_png(ycb_root, tmp_path, capsys):
    from PIL import Image
    from render_scripts import overlay
    if not (ycb_root / "real" / "0050" / "000629-color.png").is_file():
        pytest.skip("real frame 0050/000629 missing")
    out = tmp_path / "ov.png"
    assert overlay.main(["--video", "0050", "--frame", "629", "--out", str(out),
                         "--ycb-root", str(ycb_root)]) == 0
    assert Image.open(out).size == (1280, 960)
    text = capsys.readouterr().out
    for obj in OBJECTS:
        line = [ln for ln in text.splitlines() if obj in ln][0]
        assert float(line.split("depth ")[1].split(" mm")[0]) <= 5.0


def test_mitsuba_twin_matches_pyrender_twin(ycb_root, tmp_path):
    """Same frame, both renderers (160 x 120, scaled K): same labels, same depth."""
    outs = {}
    for r in ("pyrender", "mitsuba"):
        outs[r] = tmp_path / r
        assert twin.main(["--video", "0050", "--frames", "629", "--out", str(outs[r]), "--renderer", r,
                          "--width", "160", "--height", "120", "--spp", "2", "--no-noise",
                          "--max-texture", "128", "--quiet", "--ycb-root", str(ycb_root)]) == 0
    lp, lm = (_png(outs[r] / "data/0050/000629-label.png") for r in ("pyrender", "mitsuba"))
    dp, dm = (_png(outs[r] / "data/0050/000629-depth.png").astype(float) / 10 for r in ("pyrender", "mitsuba"))
    assert lp.shape == (120, 160) and (lp > 0).sum() > 1000
    assert (lp != lm).mean() < 0.002
    both = (lp == lm) & (lp > 0)
    assert np.percentile(np.abs(dp - dm)[both], 99) <= 0.2  # mm: both exact, 0.1 mm quantisation


def test_scale_K_keeps_pixel_centres():
    K = ycb.K_matrix(1066.778, 1067.487, 312.9869, 241.3109)
    K2 = twin.scale_K(K, 0.25, 0.25)
    X = np.array([0.1, -0.05, 1.0])
    u, u2 = K @ X, K2 @ X
    np.testing.assert_allclose((u2[:2] / u2[2] + 0.5), 0.25 * (u[:2] / u[2] + 0.5))


def test_ambient_lighting_keeps_the_scene_and_removes_the_shading(ycb_root, tmp_path):
    """``--lighting ambient``: same scene (labels, depth, table, wall), lighting written as the ambient preset,
    and the objects' colour changes (no directional light shades them)."""
    outs = {}
    for mode in ("random", "ambient"):
        outs[mode] = tmp_path / mode
        assert twin.main(["--video", "0050", "--frames", "629", "--out", str(outs[mode]), "--lighting", mode,
                          "--width", "160", "--height", "120", "--no-noise", "--max-texture", "128", "--quiet",
                          "--ycb-root", str(ycb_root)]) == 0
    cfg = {m: json.loads((outs[m] / "twin_config" / "0050.json").read_text()) for m in outs}
    assert cfg["ambient"]["lighting"]["directional"] == [] and cfg["ambient"]["lighting"]["ambient"] == 1.0
    assert cfg["random"]["lighting"]["directional"]
    for key in ("table_normal_in_ref_camera", "wall_distance_beyond_table_centre_m", "intrinsics_K"):
        assert cfg["ambient"][key] == cfg["random"][key]
    lab = {m: _png(outs[m] / "data/0050/000629-label.png") for m in outs}
    dep = {m: _png(outs[m] / "data/0050/000629-depth.png") for m in outs}
    assert (lab["random"] == lab["ambient"]).all() and (dep["random"] == dep["ambient"]).all()
    rgb = {m: _png(outs[m] / "data/0050/000629-color.png").astype(float) for m in outs}
    obj = lab["ambient"] > 0
    assert np.abs(rgb["random"] - rgb["ambient"])[obj].mean() > 5.0
