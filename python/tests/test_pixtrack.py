"""The `pixtrack` Python package against the `pixtrack` command line on the real YCB-Video clip 0001.

Data: the YCB root ($YCB_ROOT, else ../shared/ycb beside the repository) and the release binary
($PIXTRACK_BIN, else target/release/pixtrack; `make test` builds it). A test whose data is missing skips with a
message, and fails under CI=true. The NeRF-template comparison also needs a NeRF asset of the mustard bottle
(work/objects/006_mustard_bottle, from `make nerf OBJ=006_mustard_bottle`), which only a machine that built it
has: CI compares the mesh template (the YCB mesh, in the data), and the NeRF case skips there with a message.
"""

import csv
import functools
import os
import pathlib
import subprocess

import numpy as np
import pytest

import pixtrack

REPO = pathlib.Path(__file__).resolve().parents[2]
OBJ = "006_mustard_bottle"
VIDEO = "0001"
FRAMES = 6


def missing(what):
    if os.environ.get("CI") == "true":
        pytest.fail(f"CI=true and the test's data is missing: {what}")
    pytest.skip(what)


def ycb_root():
    """$YCB_ROOT, else the first ../shared/ycb from the repository upwards (as the command line looks)."""
    if os.environ.get("YCB_ROOT"):
        return pathlib.Path(os.environ["YCB_ROOT"])
    for d in [REPO, *REPO.parents]:
        if (d.parent / "shared" / "ycb" / "models").is_dir():
            return d.parent / "shared" / "ycb"
    return REPO.parent / "shared" / "ycb"


@pytest.fixture(scope="module")
def root():
    p = ycb_root()
    if not (p / "data" / VIDEO).is_dir():
        missing(f"no YCB-Video clip {VIDEO} at {p}/data (set YCB_ROOT)")
    return p


@pytest.fixture(scope="module")
def cli():
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR") or REPO / "target")
    p = pathlib.Path(os.environ.get("PIXTRACK_BIN") or target / "release" / "pixtrack")
    if not p.is_file():
        missing(f"no pixtrack binary at {p} (make build-release)")
    return p


@pytest.fixture(scope="module")
def cli_rows(cli, root, tmp_path_factory):
    """The command line's per-frame rows of the mustard bottle in frames 1..FRAMES of 0001 (no relocalisation),
    by (template, mode), each run once."""
    tmp = tmp_path_factory.mktemp("runs")
    return functools.cache(lambda template, mode: cli_run(cli, root, tmp, template, mode))


def cli_run(cli, root, tmp, template, mode):
    out = tmp / f"{template}_{mode}"
    args = [str(cli), "eval", "--method", "pixtrack", "--template", template, "--dataset", str(root),
            "--ycb-root", str(root), "--assets", str(REPO / "work" / "objects"), "--objects", OBJ,
            "--videos", VIDEO, "--frames", f"1:{FRAMES}", "--mode", mode, "--reloc", "none", "--out", str(out)]
    r = subprocess.run(args, capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0, r.stderr
    with open(out / "frames.csv", newline="") as f:
        return list(csv.DictReader(f))


def pose_of(field):
    v = np.array([float(x) for x in field.split()]).reshape(3, 4)
    return np.vstack([v, [0, 0, 0, 1]])


def python_run(root, asset_dir, mode, **config):
    frames = [pixtrack.ycb.load_frame(root, VIDEO, n) for n in range(1, FRAMES + 1)]
    tracker = pixtrack.Tracker(asset_dir, frames[0]["K"], mode=mode, **config)
    tracker.reset(frames[0]["poses"][OBJ])
    out = []
    for f in frames:
        T, info = tracker.track(f["rgb"], f["depth"] if mode == "rgbd" else None)
        out.append((T, info, f))
    return out


def assert_same_poses(rows, ours):
    assert len(rows) == len(ours) == FRAMES
    for row, (T, info, f) in zip(rows, ours):
        diff = np.abs(T - pose_of(row["est_T_cam_obj"])).max()
        assert diff <= 1e-9, f"frame {row['frame']}: |T_py - T_cli| = {diff:.3g}"
        assert info["iterations"] == int(row["iterations"])
        assert np.abs(f["poses"][OBJ] - pose_of(row["gt_T_cam_obj"])).max() <= 1e-12


@pytest.mark.parametrize("mode", ["rgbd", "rgb"])
def test_mesh_template_poses_equal_the_command_line(root, cli_rows, mode):
    rows = cli_rows("mesh", mode)
    ours = python_run(root, root / "models" / OBJ, mode)
    assert_same_poses(rows, ours)
    # and the tracker moved: its poses are not its start
    assert any(np.abs(T - ours[0][2]["poses"][OBJ]).max() > 1e-6 for T, _, _ in ours)


def test_nerf_template_poses_equal_the_command_line(root, cli_rows):
    asset = REPO / "work" / "objects" / OBJ
    if not (asset / "manifest.json").is_file():
        pytest.skip(f"no NeRF asset at {asset} (make nerf OBJ={OBJ}); CI compares the mesh template only")
    rows = cli_rows("nerf", "rgbd")
    assert_same_poses(rows, python_run(root, asset, "rgbd"))
    f = pixtrack.ycb.load_frame(root, VIDEO, 1)
    drawn = pixtrack.render(asset, f["K"], f["poses"][OBJ], (640, 480))["alpha"] > 0.5
    label = f["label"] == 5
    assert (drawn & label).sum() / label.sum() > 0.98


def test_metrics_equal_the_command_lines_columns(root, cli_rows):
    rows = cli_rows("mesh", "rgbd")
    points = pixtrack.ycb.read_points(root, OBJ)
    K = pixtrack.ycb.load_frame(root, VIDEO, 1)["K"]
    for row in rows:
        est, gt = pose_of(row["est_T_cam_obj"]), pose_of(row["gt_T_cam_obj"])
        assert abs(pixtrack.metrics.add(est, gt, points) * 1000 - float(row["add_mm"])) < 1e-9
        assert abs(pixtrack.metrics.adds(est, gt, points) * 1000 - float(row["adds_mm"])) < 1e-9
        assert abs(pixtrack.metrics.prj(est, gt, points, K) - float(row["prj_px"])) < 1e-9
        assert abs(pixtrack.metrics.rotation_error_deg(est, gt) - float(row["rot_err_deg"])) < 1e-9
        assert abs(pixtrack.metrics.translation_error(est, gt) * 1000 - float(row["trans_err_mm"])) < 1e-9


def test_metrics_on_known_poses():
    pts = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]])
    gt = np.eye(4)
    gt[2, 3] = 1.0
    est = gt.copy()
    est[0, 3] += 0.01
    assert pixtrack.metrics.add(est, gt, pts) == pytest.approx(0.01, abs=1e-15)
    assert pixtrack.metrics.adds(gt, gt, pts) == 0.0
    K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
    # 1 cm sideways at 1 m depth with f = 500 px: 5 px for every point
    assert pixtrack.metrics.prj(est, gt, pts, K) == pytest.approx(5.0, abs=1e-9)


def test_a_perturbed_start_is_pulled_back_to_the_ground_truth(root):
    """Accuracy: from 1 cm off the GT of frame 1, one RGB-D step lands within 5 mm ADD (the mesh template)."""
    f = pixtrack.ycb.load_frame(root, VIDEO, 1)
    gt = f["poses"][OBJ]
    start = gt.copy()
    start[:3, 3] += [0.006, -0.006, 0.005]
    points = pixtrack.ycb.read_points(root, OBJ)
    tracker = pixtrack.Tracker(root / "models" / OBJ, f["K"], mode="rgbd")
    tracker.reset(start)
    T, info = tracker.track(f["rgb"], f["depth"])
    before, after = pixtrack.metrics.add(start, gt, points), pixtrack.metrics.add(T, gt, points)
    assert before > 0.009
    assert after < 0.005, f"ADD {before * 1000:.1f} -> {after * 1000:.1f} mm"
    assert info["status"] == "ok" and info["iterations"] > 0
    assert info["cost"] is not None and info["cost"] <= info["initial_cost"]
    assert set(info["timings"]) == {"render_ms", "features_ms", "optimize_ms", "total_ms"}
    assert info["levels"] and all("final_cost" in level for level in info["levels"])


def test_load_frame_reads_the_clip(root):
    f = pixtrack.ycb.load_frame(root, VIDEO, 1)
    assert f["rgb"].shape == (480, 640, 3) and f["rgb"].dtype == np.uint8
    assert f["depth"].shape == (480, 640) and f["depth"].dtype == np.float32
    assert f["label"].shape == (480, 640) and f["label"].dtype == np.uint8
    np.testing.assert_allclose(f["K"][[0, 1, 0, 1], [0, 1, 2, 2]], [1066.778, 1067.487, 312.9869, 241.3109])
    assert OBJ in f["poses"] and f["poses"][OBJ].shape == (4, 4)
    # depth in metres: the objects are 0.5-2 m away
    valid = f["depth"][f["depth"] > 0]
    assert 0.3 < np.median(valid) < 3.0


def test_render_covers_the_objects_label(root):
    """At the GT the render covers every visible pixel of the object (the label; occluded parts are drawn too) at
    the sensor's depth; 1 cm off it leaves 15 % uncovered."""
    f = pixtrack.ycb.load_frame(root, VIDEO, 1)
    label = f["label"] == 5  # 006_mustard_bottle's class index
    for dx, covered in [(0.0, lambda c: c > 0.98), (0.01, lambda c: c < 0.9)]:
        T = f["poses"][OBJ].copy()
        T[0, 3] += dx
        r = pixtrack.render(root / "models" / OBJ, f["K"], T, (640, 480))
        assert r["rgb"].shape == (480, 640, 3) and r["depth"].shape == (480, 640) and r["alpha"].shape == (480, 640)
        assert r["rgb"].dtype == r["depth"].dtype == r["alpha"].dtype == np.float32
        drawn = r["alpha"] > 0.5
        c = (drawn & label).sum() / label.sum()
        assert covered(c), f"{dx * 100:.0f} cm off: {c:.3f} of the label covered"
        if dx == 0.0:
            both = drawn & label & (f["depth"] > 0)
            assert abs(np.median(r["depth"][both] - f["depth"][both])) < 0.005
            assert np.all(r["depth"][~drawn & (r["alpha"] == 0)] == 0)


def test_bad_arrays_raise_value_errors(root):
    f = pixtrack.ycb.load_frame(root, VIDEO, 1)
    t = pixtrack.Tracker(root / "models" / OBJ, f["K"], mode="rgbd")
    with pytest.raises(RuntimeError, match="reset"):
        t.track(f["rgb"], f["depth"])
    t.reset(f["poses"][OBJ])
    cases = [
        ((f["rgb"].astype(np.float32), f["depth"]), "rgb: expected a uint8 array of shape \\(H, W, 3\\), got a float32 array of shape \\(480, 640, 3\\)"),
        ((f["rgb"][:, :, 0], f["depth"]), "rgb: expected a uint8 array of shape \\(H, W, 3\\), got a uint8 array of shape \\(480, 640\\)"),
        ((f["rgb"][:, ::2], f["depth"]), "rgb: the array is not C-contiguous"),
        ((f["rgb"], f["depth"].astype(np.float64)), "depth: expected a float32 array of shape \\(480, 640\\)"),
        ((f["rgb"], f["depth"][:240]), "depth: expected a float32 array of shape \\(480, 640\\)"),
        ((f["rgb"], f["depth"].T), "depth: expected a float32 array of shape \\(480, 640\\)"),
        ((f["rgb"], None), "depth: mode rgbd needs a depth image"),
        ((f["rgb"].tolist(), f["depth"]), "rgb: expected a numpy array"),
    ]
    for args, msg in cases:
        with pytest.raises(ValueError, match=msg):
            t.track(*args)
    with pytest.raises(ValueError, match="not C-contiguous"):
        t.track(f["rgb"], np.asfortranarray(f["depth"]))
    with pytest.raises(ValueError, match="T_init: expected a float64 array of shape \\(4, 4\\)"):
        t.reset(f["poses"][OBJ][:3])
    bad = f["poses"][OBJ].copy()
    bad[:3, :3] *= 2
    with pytest.raises(ValueError, match="not a rotation"):
        t.reset(bad)
    with pytest.raises(ValueError, match="K: expected a float64 array of shape \\(3, 3\\)"):
        pixtrack.Tracker(root / "models" / OBJ, f["K"].astype(np.float32))
    with pytest.raises(ValueError, match="mode: 'rgb' or 'rgbd'"):
        pixtrack.Tracker(root / "models" / OBJ, f["K"], mode="depth")
    with pytest.raises(ValueError, match="points: expected a float64 array of shape \\(N, 3\\)"):
        pixtrack.metrics.add(np.eye(4), np.eye(4), np.zeros((5, 2)))
    with pytest.raises(ValueError, match="unknown field `no_such_field`"):
        pixtrack.Tracker(root / "models" / OBJ, f["K"], no_such_field=1)
    with pytest.raises(ValueError, match="neither a NeRF asset"):
        pixtrack.Tracker(REPO / "no_such_asset", f["K"])


def test_library_errors_carry_the_command_lines_message(root, cli):
    r = subprocess.run([str(cli), "inspect", str(root), "--video", VIDEO, "--frame", "999"],
                       capture_output=True, text=True)
    assert r.returncode == 1
    cli_msg = r.stderr.strip().removeprefix("error: ")
    with pytest.raises(pixtrack.PixTrackError) as e:
        pixtrack.ycb.load_frame(root, VIDEO, 999)
    assert str(e.value) == cli_msg
    assert "frame 999" in cli_msg


def test_config_keywords_merge_into_the_defaults(root):
    f = pixtrack.ycb.load_frame(root, VIDEO, 1)
    t = pixtrack.Tracker(root / "models" / OBJ, f["K"], mode="rgb", velocity_factor=0.25, align={"passes": 1})
    cfg = t.config
    assert cfg["velocity_factor"] == 0.25 and cfg["align"]["passes"] == 1 and cfg["template"] == "mesh"
    # the rest of align kept its defaults
    assert len(cfg["align"]) > 3
