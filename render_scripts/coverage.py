"""How well an object's NeRF training views cover the viewpoints of the videos it is tracked in.

For every GT pose ``T_cam_obj`` of the object (every ``--every``-th frame of each video), the viewing direction in
the object frame is ``d = −Rᵀt / |t|`` (object centre → camera). The angle from ``d`` to the nearest training
view's direction (from ``transforms.json``, same object frame) is what the NeRF has to extrapolate: the held-out
test views of ``render_scripts.views`` sit between the training views, so they never measure this. Measured: the
cracker box in 0050 is 33–42° from every view of the default ring layout, and its NeRF's RGB error along the
viewing ray was ten times that on the held-out views (``results/basin_notes.md``).

    python -m render_scripts.coverage --views work/objects/003_cracker_box/views --object 003_cracker_box \\
        [--videos 0050,0054] [--every 10] [--json out.json]

Prints one line per video (median / p90 / max angle in degrees and the fraction of frames beyond
``--far`` degrees) and one for all of them.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from . import ycb


def view_directions(transforms: Path) -> np.ndarray:
    """Unit directions (object centre -> camera) of the views in a ``transforms.json`` (field ``T_cam_obj``)."""
    try:
        meta = json.loads(transforms.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ycb.DataError(f"{transforms}: cannot read ({e})") from None
    frames = meta.get("frames")
    if not isinstance(frames, list) or not frames:
        raise ycb.DataError(f"{transforms}: no 'frames' list")
    out = []
    for i, f in enumerate(frames):
        T = np.asarray(f.get("T_cam_obj"), dtype=np.float64) if "T_cam_obj" in f else None
        if T is None or T.shape != (4, 4):
            raise ycb.DataError(f"{transforms}: frames[{i}].T_cam_obj is not a 4x4 matrix")
        out.append(camera_direction(T))
    return np.array(out)


def camera_direction(T_cam_obj: np.ndarray) -> np.ndarray:
    """The unit direction from the object's origin to the camera, in the object frame."""
    R, t = T_cam_obj[:3, :3], T_cam_obj[:3, 3]
    n = np.linalg.norm(t)
    if n == 0:
        raise ValueError("camera at the object's origin")
    return -R.T @ t / n


def nearest_direction_deg(dirs: np.ndarray, view_dirs: np.ndarray) -> np.ndarray:
    """For each unit direction (n, 3), the angle in degrees to the nearest of ``view_dirs`` (m, 3)."""
    cos = np.clip(dirs @ view_dirs.T, -1.0, 1.0).max(axis=1)
    return np.degrees(np.arccos(cos))


def nearest_angles_deg(view_dirs: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """For each pose (n, 4, 4), the angle in degrees between its viewing direction and the nearest view's."""
    return nearest_direction_deg(np.array([camera_direction(T) for T in poses]), view_dirs)


def summary(angles: np.ndarray, far: float) -> dict:
    return {
        "frames": int(len(angles)),
        "median_deg": float(np.median(angles)),
        "p90_deg": float(np.quantile(angles, 0.9)),
        "max_deg": float(angles.max()),
        "far_fraction": float((angles > far).mean()),
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m render_scripts.coverage",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--views", required=True, type=Path, help="views folder of the object (transforms.json)")
    p.add_argument("--object", required=True, help="YCB object name, e.g. 003_cracker_box")
    p.add_argument("--videos", default="", help="comma list of videos (default: every video with the object)")
    p.add_argument("--every", type=int, default=10, help="use every N-th frame (default 10)")
    p.add_argument("--far", type=float, default=15.0, help="report the fraction of frames beyond this many degrees")
    p.add_argument("--ycb-root", default=None, help="YCB root (default: $YCB_ROOT, else ../shared/ycb)")
    p.add_argument("--json", type=Path, default=None, help="also write the summaries here")
    a = p.parse_args(argv)
    try:
        if a.every < 1:
            raise ycb.DataError("--every must be >= 1")
        root = ycb.find_ycb_root(a.ycb_root)
        dirs = view_directions(a.views / "transforms.json")
        if a.videos:
            videos = [v.strip() for v in a.videos.split(",") if v.strip()]
        else:
            idx = ycb.pose_index(root)
            videos = sorted({s[0] for s in idx["segments"].get(a.object, [])})
            if not videos:
                raise ycb.DataError(f"{root / 'poses/index.json'}: no video with {a.object}")
        out, every = {}, []
        for v in videos:
            ang = nearest_angles_deg(dirs, ycb.object_video_poses(root, a.object, v)[:: a.every])
            every.append(ang)
            out[v] = summary(ang, a.far)
        out["all"] = summary(np.concatenate(every), a.far)
    except (ycb.DataError, ValueError) as e:
        print(f"coverage: {e}", file=sys.stderr)
        return 2
    print(f"{a.object}: angle from each GT viewpoint to the nearest of {len(dirs)} training views ({a.views})")
    for k, s in out.items():
        print(f"  {k:>5}: {s['frames']:5d} frames, median {s['median_deg']:5.1f}°, p90 {s['p90_deg']:5.1f}°, "
              f"max {s['max_deg']:5.1f}°, beyond {a.far:g}°: {100 * s['far_fraction']:.0f} %")
    if a.json:
        a.json.write_text(json.dumps({"object": a.object, "views": str(a.views), "far_deg": a.far, **out}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
