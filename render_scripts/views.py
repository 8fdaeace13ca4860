"""Exact training / test views of one YCB object for its NeRF (the paper's 150-still capture, virtual).

    python -m render_scripts.views --object 006_mustard_bottle --renderer pyrender \\
        --out work/objects/006_mustard_bottle/views [--split train|test] [--n-views 150]

The object (YCB-Video model frame Y) sits at the world origin; cameras look at its AABB centre from
``--distance-factor`` x its bounding-sphere radius, on a near-uniform sphere lattice (``--layout
icosphere``, the default since 15 Dec) or 3 elevation rings (``--layout rings``; they leave 21-43 % of
the YCB-Video frames more than 15 deg from every training view). Output (``--out``)::

    rgb/NNNNNN.png     8-bit RGB, object on black (0, 0, 0)
    mask/NNNNNN.png    uint8 0/255, 255 where the ray through the pixel centre hits the object
    depth/NNNNNN.exr   float32 channel 'Z': z-depth in metres (not ray length), 0 = no surface
    transforms.json    instant-ngp / nerfstudio fields + explicit OpenCV K and T_cam_obj per frame

``transforms.json``: ``fl_x, fl_y, cx, cy, w, h`` use the nerfstudio convention (pixel centres at
i + 0.5, so ``cx = K[0][2] + 0.5``); ``transform_matrix`` is camera-to-world in OpenGL axes (x right,
y up, z back; world = frame Y); per frame ``K`` is OpenCV (pixel centres at integers) and
``T_cam_obj`` maps frame-Y points into the OpenCV camera (4x4 row-major, metres).
Existing complete outputs are skipped (``--force`` re-renders).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from . import cameras, lighting, ycb


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="python -m render_scripts.views", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--object", required=True, help="YCB object name, e.g. 006_mustard_bottle")
    p.add_argument("--renderer", choices=["pyrender", "mitsuba"], default="pyrender",
                   help="pyrender (OpenGL raster, fast) or mitsuba (path traced); default pyrender")
    p.add_argument("--out", required=True, help="output folder (rgb/ mask/ depth/ transforms.json)")
    p.add_argument("--split", choices=["train", "test"], default="train",
                   help="train views, or held-out test views at poses interleaved between them")
    p.add_argument("--n-views", type=int, default=None,
                   help="number of views (default 150 for train, 30 for test)")
    p.add_argument("--layout", choices=["rings", "icosphere"], default="icosphere",
                   help="icosphere (default): near-uniform sphere lattice; rings: 3 elevation rings "
                        "(--elevations), the default before 15 Dec")
    p.add_argument("--elevations", default="-20,20,55",
                   help="ring elevations in degrees above the object's equator, comma list "
                        "(default -20,20,55)")
    p.add_argument("--up-axis", default="z", choices=["x", "y", "z", "-x", "-y", "-z"],
                   help="object-frame axis the rings are around (default z)")
    # 512: NeRFs trained on 512-px views track the twins better than on 256-px ones
    # (results/basin_notes.md, "Training views at 512 px").
    p.add_argument("--width", type=int, default=512, help="image width in pixels (default 512)")
    p.add_argument("--height", type=int, default=512, help="image height in pixels (default 512)")
    p.add_argument("--fill", type=float, default=0.9,
                   help="bounding sphere diameter / shorter image side (default 0.9)")
    p.add_argument("--distance-factor", type=float, default=3.0,
                   help="camera distance / bounding-sphere radius (default 3)")
    p.add_argument("--fx", type=float, help="override fx (px); default from --fill")
    p.add_argument("--fy", type=float, help="override fy (px); default = fx")
    p.add_argument("--cx", type=float, help="override OpenCV cx (px); default (w-1)/2")
    p.add_argument("--cy", type=float, help="override OpenCV cy (px); default (h-1)/2")
    p.add_argument("--lighting", choices=sorted(lighting.PRESETS), default="ambient",
                   help="ambient: uniform white, texture colour exactly (pyrender) / with occlusion "
                        "(mitsuba); studio: ambient 0.45 + key and fill lights fixed in the object frame")
    p.add_argument("--ambient", type=float, help="override the preset's ambient level")
    p.add_argument("--spp", type=int, default=16, help="mitsuba samples per pixel (default 16)")
    p.add_argument("--max-texture", type=int, default=2048,
                   help="downscale textures to at most this many pixels a side (default 2048; 0 = keep)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed: mitsuba sampling, and a random rotation of the icosphere layout")
    p.add_argument("--ycb-root", help="YCB data root (default $YCB_ROOT, else ../shared/ycb)")
    p.add_argument("--force", action="store_true", help="re-render even if the output is complete")
    return p.parse_args(argv)


def view_poses(args, center, radius):
    """T_cam_obj of every view."""
    n = args.n_views if args.n_views is not None else (150 if args.split == "train" else 30)
    if n <= 0:
        raise ValueError(f"--n-views must be positive, got {n}")
    if args.layout == "rings":
        try:
            elev = [float(x) for x in args.elevations.split(",") if x.strip()]
        except ValueError:
            raise ValueError(f"--elevations: not a comma list of degrees: {args.elevations!r}") from None
        dirs = cameras.ring_directions(n, elev, args.split, args.up_axis)
    else:
        dirs = cameras.icosphere_directions(n, args.split, args.seed)
    up, _, _ = cameras._basis(args.up_axis)
    dist = args.distance_factor * radius
    return [cameras.look_at_T_cam_obj(center + dist * d, center, up) for d in dirs]


def intrinsics(args, radius):
    _, f = cameras.framing(radius, args.width, args.height, args.fill, args.distance_factor)
    fx = args.fx if args.fx else f
    fy = args.fy if args.fy else fx
    cx = args.cx if args.cx is not None else (args.width - 1) / 2
    cy = args.cy if args.cy is not None else (args.height - 1) / 2
    return ycb.K_matrix(fx, fy, cx, cy)


def write_png(path: Path, arr: np.ndarray) -> None:
    from PIL import Image
    Image.fromarray(arr).save(path, compress_level=1)


def main(argv=None) -> int:
    args = parse_args(argv)
    from .exr import write_depth_exr
    try:
        root = ycb.find_ycb_root(args.ycb_root)
        mesh = ycb.load_object_mesh(root, args.object, max_texture=args.max_texture or None)
    except ycb.DataError as e:
        print(f"views: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    aabb = mesh.aabb
    center = aabb.mean(0)
    radius = float(np.linalg.norm(mesh.vertices - center, axis=1).max())
    try:
        poses = view_poses(args, center, radius)
    except ValueError as e:
        print(f"views: {e}", file=sys.stderr)
        return 2
    K = intrinsics(args, radius)
    light = lighting.preset(args.lighting, args.ambient)
    meta_path = out / "transforms.json"
    # What identifies the request in transforms.json: a folder holding other views (e.g. 256² from before the
    # default became 512²) is re-rendered, not silently reused.
    want = {"object": args.object, "renderer": args.renderer, "split": args.split, "layout": args.layout,
            "fl_x": float(K[0, 0]), "fl_y": float(K[1, 1]), "cx": float(K[0, 2] + 0.5), "cy": float(K[1, 2] + 0.5),
            "w": args.width, "h": args.height}
    if meta_path.is_file() and not args.force:
        try:
            old = json.loads(meta_path.read_text())
            changed = [k for k, v in want.items() if old.get(k) != v]
            complete = len(old.get("frames", [])) == len(poses) and all(
                (out / f[k]).is_file() for f in old["frames"]
                for k in ("file_path", "depth_file_path", "mask_file_path"))
            if complete and not changed:
                print(f"views: {out} already complete ({len(poses)} views), skipping (--force to redo)")
                return 0
            if changed:
                print(f"views: {out} holds other views ("
                      + ", ".join(f"{k} {old.get(k)} -> {want[k]}" for k in changed) + "), re-rendering")
        except (json.JSONDecodeError, KeyError, TypeError):
            pass
    for sub in ("rgb", "mask", "depth"):
        (out / sub).mkdir(parents=True, exist_ok=True)

    if args.renderer == "pyrender":
        from .pyrender_backend import PyrenderRenderer
        r = PyrenderRenderer(args.width, args.height)
        r.add_mesh(mesh, 1)
        r.set_pose(0, np.eye(4))

        def render(T, i):
            # pyrender world = camera: move the object; lights are in the object frame
            r.set_pose(0, T)
            r.set_lighting(light, T[:3, :3])
            rgb, depth, _ = r.render(K, with_labels=False)
            return rgb, depth, depth > 0
    else:
        from .mitsuba_backend import MitsubaRenderer
        try:
            r = MitsubaRenderer([mesh], [1], light)
        except RuntimeError as e:
            print(f"views: {e}", file=sys.stderr)
            return 2

        def render(T, i):
            rgb, depth, label = r.render(K, T, args.width, args.height, spp=args.spp, seed=args.seed * 100003 + i)
            return rgb, depth, label > 0

    frames = []
    t0 = time.time()
    for i, T in enumerate(poses):
        name = f"{i:06d}"
        rgb, depth, mask = render(T, i)
        rgb = rgb.copy()
        if args.renderer == "pyrender":
            rgb[~mask] = 0
        depth = np.where(mask, depth, 0.0).astype(np.float32)
        write_png(out / "rgb" / f"{name}.png", rgb)
        write_png(out / "mask" / f"{name}.png", (mask * 255).astype(np.uint8))
        write_depth_exr(out / "depth" / f"{name}.exr", depth)
        frames.append({
            "file_path": f"rgb/{name}.png",
            "transform_matrix": cameras.c2w_opengl(T).tolist(),
            "K": K.tolist(),
            "T_cam_obj": T.tolist(),
            "depth_file_path": f"depth/{name}.exr",
            "mask_file_path": f"mask/{name}.png",
        })
        if (i + 1) % 10 == 0 or i + 1 == len(poses):
            dt = time.time() - t0
            print(f"views: {args.object} {args.split} {i + 1}/{len(poses)} "
                  f"({dt / (i + 1):.2f} s/view, {dt:.0f} s)", flush=True)

    meta = {
        "model_frame": "Y",
        **want,
        "cx_cy_convention": "nerfstudio: pixel centres at i+0.5 (= OpenCV K[0][2]+0.5, K[1][2]+0.5)",
        "camera_angle_x": float(2 * np.arctan(args.width / (2 * K[0, 0]))),
        "camera_angle_y": float(2 * np.arctan(args.height / (2 * K[1, 1]))),
        "aabb_scale": 1,
        "aabb_obj": aabb.tolist(),
        "background": [0, 0, 0],
        "depth_unit": "metres, z along the optical axis, 0 = no surface",
        "lighting": light,
        "spp": args.spp if args.renderer == "mitsuba" else None,
        "seed": args.seed,
        "mesh_sha256": mesh.sha256,
        "mesh_file": mesh.source,
        "frames": frames,
    }
    meta_path.write_text(json.dumps(meta, indent=1))
    print(f"views: wrote {len(frames)} views to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
