"""render_scripts.coverage: angles from GT viewpoints to the nearest training view, and its errors."""
from __future__ import annotations

import json

import numpy as np
import pytest

from render_scripts import cameras, coverage, ycb


def pose_looking_from(direction, distance=0.8):
    """T_cam_obj of a camera at ``distance`` along ``direction`` (object frame) looking at the origin."""
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    return cameras.look_at_T_cam_obj(distance * d, np.zeros(3), [0.0, 0.0, 1.0])


def test_angles_to_the_nearest_view():
    # training views on the equator every 90 degrees
    views = np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], float)
    elev = np.radians([0.0, 30.0, -60.0, 90.0])
    poses = np.array([pose_looking_from([np.cos(e), 0.0, np.sin(e)]) for e in elev])
    for T, e in zip(poses, elev):
        np.testing.assert_allclose(coverage.camera_direction(T), [np.cos(e), 0.0, np.sin(e)], atol=1e-12)
    np.testing.assert_allclose(coverage.nearest_angles_deg(views, poses), [0.0, 30.0, 60.0, 90.0], atol=1e-9)
    # an azimuth half-way between two views
    mid = pose_looking_from([1.0, 1.0, 0.0])[None]
    np.testing.assert_allclose(coverage.nearest_angles_deg(views, mid), [45.0], atol=1e-9)
    s = coverage.summary(np.array([0.0, 30.0, 60.0, 90.0]), far=45.0)
    assert s["frames"] == 4 and s["max_deg"] == 90.0 and s["far_fraction"] == 0.5


def test_reads_views_and_refuses_bad_files(tmp_path):
    dirs = cameras.ring_directions(8, [0.0], "train")
    frames = [{"T_cam_obj": pose_looking_from(d).tolist()} for d in dirs]
    (tmp_path / "transforms.json").write_text(json.dumps({"frames": frames}))
    np.testing.assert_allclose(coverage.view_directions(tmp_path / "transforms.json"), dirs, atol=1e-12)
    (tmp_path / "bad.json").write_text(json.dumps({"frames": [{"T_cam_obj": [[1, 0], [0, 1]]}]}))
    with pytest.raises(ycb.DataError, match=r"frames\[0\]\.T_cam_obj"):
        coverage.view_directions(tmp_path / "bad.json")
    with pytest.raises(ycb.DataError, match="no 'frames'"):
        (tmp_path / "empty.json").write_text("{}")
        coverage.view_directions(tmp_path / "empty.json")


def test_cli_on_the_real_poses(ycb_root, tmp_path, capsys):
    # views on the equator of the cracker box's z axis only: its 0050 viewpoints lie far below it
    dirs = cameras.ring_directions(36, [0.0], "train")
    (tmp_path / "transforms.json").write_text(
        json.dumps({"frames": [{"T_cam_obj": pose_looking_from(d).tolist()} for d in dirs]}))
    out = tmp_path / "cov.json"
    assert coverage.main(["--views", str(tmp_path), "--object", "003_cracker_box", "--videos", "0050",
                          "--every", "50", "--ycb-root", str(ycb_root), "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["0050"]["frames"] >= 30 and res["0050"]["median_deg"] > 40.0
    assert "0050" in capsys.readouterr().out
    assert coverage.main(["--views", str(tmp_path / "missing"), "--object", "003_cracker_box",
                          "--ycb-root", str(ycb_root)]) == 2
    assert "transforms.json" in capsys.readouterr().err
