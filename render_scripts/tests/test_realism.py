"""The realism ladder's pieces (:mod:`render_scripts.realism`) on synthetic data: the registration's warp, the
colour response and noise fits, the refined poses' YCB root, and the ladder table."""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest

pytest.importorskip("cv2")

from render_scripts import gt_refine, realism  # noqa: E402

K = np.array([[1066.8, 0, 313.0], [0, 1067.5, 241.3], [0, 0, 1]])


def test_registration_maps_invert_the_colour_camera():
    reg = [-5.4, 1.2, -0.02, np.radians(0.25)]
    mx, my = realism.registration_maps(K, reg, (480, 640))
    ys, xs = np.array([0, 100, 240, 479]), np.array([0, 320, 77, 639])
    src = np.stack([mx[ys, xs], my[ys, xs]], 1).astype(float)
    np.testing.assert_allclose(gt_refine.colour_pixels(K, reg, src), np.stack([xs, ys], 1), atol=2e-3)
    # near the centre the warp is the offset: the colour pixel (cx + du, cy + dv) shows the GT pixel (cx, cy)
    u, v = int(round(313.0 - 5.4)), int(round(241.3 + 1.2))
    assert abs(mx[v, u] - (u + 5.4)) < 0.1 and abs(my[v, u] - (v - 1.2)) < 0.1


def test_colour_lut_recovers_a_gamma_and_white_balance():
    rng = np.random.default_rng(0)
    twin = rng.integers(0, 256, (5000, 3)).astype(np.uint8)
    real = np.clip(255 * (twin / 255.0) ** [0.7, 1.0, 1.4] * [1.0, 0.9, 1.0], 0, 255).astype(np.uint8)
    luts = realism.fit_luts(twin, real)
    mapped = np.stack([luts[c][twin[:, c]] for c in range(3)], 1).astype(int)
    assert np.abs(mapped - real.astype(int)).mean() < 1.0
    assert all(np.all(np.diff(luts[c].astype(int)) >= 0) for c in range(3))


def test_noise_estimate_ignores_texture_and_finds_added_noise():
    rng = np.random.default_rng(1)
    y, x = np.mgrid[0:200, 0:200]
    img = np.stack([(60 + 100 * ((x // 25 + y // 25) % 2))] * 3, -1).astype(np.uint8)   # a checkerboard
    mask = np.ones((200, 200), bool)
    assert realism.flat_noise(img, mask) < 0.2
    noisy = realism.add_noise(img, rng.standard_normal(img.shape).astype(np.float32), 3.0)
    assert abs(realism.flat_noise(noisy, mask) - 3.0) < 0.6


def test_refined_root_replaces_the_refined_frames_lines_only(tmp_path):
    root = tmp_path / "ycb"
    (root / "poses").mkdir(parents=True)
    (root / "models").mkdir()
    (root / "poses" / "index.json").write_text(json.dumps(
        {"segments": {"obj": [["0007", 0, 2], ["0009", 2, 5]]}, "objects_per_video": {}}))
    lines = [f"1 0 0 0 0 0 {i}" for i in range(5)]
    (root / "poses" / "obj.txt").write_text("\n".join(lines) + "\n")
    (root / "poses" / "other.txt").write_text("x\n")
    T = np.eye(4)
    T[:3, :3] = gt_refine.exp_so3(np.array([0.0, 0.0, np.pi / 2]))
    T[:3, 3] = [0.1, 0.2, 0.3]
    refined = tmp_path / "refined"
    (refined / "0009").mkdir(parents=True)
    (refined / "0009" / "000002-gt.json").write_text(json.dumps({"objects": {"obj": {"T_cam_obj": T.tolist()}}}))
    out = realism.refined_root(root, refined, ["0009"], [2], tmp_path / "fake")
    new = (out / "poses" / "obj.txt").read_text().splitlines()
    assert new[:3] == lines[:3] and new[4] == lines[4]
    q = np.array(new[3].split(), float)
    np.testing.assert_allclose(q, [np.sqrt(0.5), 0, 0, np.sqrt(0.5), 0.1, 0.2, 0.3], atol=1e-8)
    assert (out / "models").is_symlink() and (out / "poses" / "other.txt").is_symlink()


def _run(path, rows):
    path.mkdir(parents=True)
    fields = ["method", "mode", "video", "frame", "object", "status", "add_mm", "adds_mm", "rot_err_deg", "prj_px"]
    with open(path / "frames.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fields)
        w.writeheader()
        for frame, add in enumerate(rows, 1):
            w.writerow({"method": "pixtrack", "mode": "rgb", "video": "0001", "frame": frame,
                        "object": "003_cracker_box", "status": "failed" if add is None else "ok",
                        "add_mm": add or 500, "adds_mm": add or 500, "rot_err_deg": 1.0, "prj_px": 2.0})


def test_ladder_report_ratios_and_gap_closed(tmp_path):
    runs = tmp_path / "runs"
    _run(runs / "real" / "pixtrack_rgb", [0, 10, 20, 30])
    _run(runs / "ideal" / "pixtrack_rgb", [0, 1, 1, 1])
    _run(runs / "better" / "pixtrack_rgb", [0, 8, 10, 12])
    _run(runs / "lost" / "pixtrack_rgb", [0, None, None, None])
    text = realism.report(runs, [("ideal", "the twin"), ("better", "+ one effect"), ("lost", "+ another")],
                          [("pixtrack", "rgb")], {2, 3, 4}, tmp_path / "realism.md", "# ladder", {})
    summary = text[:text.index("## Summary: twin / real agreement per rung, median rot")]
    rows = {line.split("|")[1].strip(): line for line in summary.splitlines() if line.startswith("| ")}
    # real median 20; ideal 1 (ratio 20); better 10 (ratio 2); lost: every frame failed (infinite, ratio 0)
    assert "| 0001 | 003_cracker_box | pixtrack | rgb | 20.0 | 1.00 (20) | 10.0 (2.00) | ∞ (0, 3 failed) |" in text
    assert "20, 0/1, +0% (+0)" in rows["ideal"]
    assert "2.00, 1/1, +77% (+77)" in rows["better"]                      # 1 - log 2 / log 20
    assert "| lost | –, 0/1, – |" in text
