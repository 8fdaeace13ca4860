"""Digital twins of YCB-Video videos, written in the dataset's native format.

    python -m render_scripts.twin --video 0050 --frames 1:600 --out work/twin [--renderer pyrender]

Every object of the video (``poses/index.json``) is rendered at its real GT pose of each frame
(``poses/<obj>.txt``), with the video's real camera (uw intrinsics for 0000-0059, cmu after), on a
table, in front of a wall, under seeded random lighting, through a sensor model (:mod:`.sensor`).

Scene construction (per video, once, in the camera frame of a reference frame, ``--ref-frame``,
default frame 1, whatever ``--frames`` is; then carried to every frame by the first object's GT
motion, since YCB-Video objects are static and the camera moves):

* **gravity** ``g``: people hold the camera without roll, so its x axis stays horizontal. Over every
  frame of the video, the camera x axes (in the reference frame) span the horizontal plane, and
  ``g`` is the eigenvector of ``sum x x^T`` with the smallest eigenvalue, signed to point
  image-down, and flipped if that would put the camera under the table.
* **table**: the convex hull of all objects' mesh vertices (at the reference frame's GT poses); its
  largest facet whose outward normal is within 25 deg of ``g`` and the facets within 2 deg of that
  one are the objects' undersides, their area-weighted normal ``n`` is the table normal (falls
  back to ``g``). The table plane ``n . p = max_p n . p`` touches the lowest point, a
  4 m x 4 m quad with a seeded procedural texture. (On video 0050 n and g agree within a few degrees.)
* **wall**: a vertical 8 m x 5 m textured quad, ``U(0.8, 2.0)`` m behind the farthest object along the
  reference camera's horizontal viewing direction.
* **lighting**: :func:`lighting.random_twin_lighting` (seeded per video), fixed in the scene.

Output under ``--out`` (frames already complete are skipped)::

    data/0050/000001-color.png   RGB 8-bit (sensor colour noise applied)
    data/0050/000001-depth.png   uint16, metres * 10000 (sensor depth model applied)
    data/0050/000001-label.png   uint8 class index (1-based line of classes.txt), 0 = background
    data/0050/000001-meta.mat    poses 3x4xN double [R|t] (object -> camera, frame Y, metres),
                                 cls_indexes Nx1 uint8, intrinsic_matrix 3x3, factor_depth 10000
                                 (uint16, like the real files), center Nx2 = projected object origin
    data/0050/000001-box.txt     'name x1 y1 x2 y2' = image bbox of the projected points.xyz, clipped
    image_sets/classes.txt, image_sets/twin.txt ('0050/000001' per rendered frame)
    models/<obj>/points.xyz      copied from the YCB root
    clean_depth/0050/000001-depth.png   noise-free z-depth, same encoding (only with --clean-depth)
    twin_config/0050.json        gravity, table, wall, lighting, sensor model, seed

Objects with no visible pixel in a frame are still listed in meta.mat (as in YCB-Video).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from . import cameras, lighting, sensor, ycb


def parse_frames(spec: str, n_frames: int) -> list[int]:
    """'1:600' (inclusive, 1-based), '629', '1,5,9', or '10:' (to the end); clipped to the video."""
    out = []
    for part in spec.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            if ":" in part:
                a, b = part.split(":", 1)
                a = int(a) if a else 1
                b = int(b) if b else n_frames
                out += list(range(a, min(b, n_frames) + 1))
            else:
                out.append(int(part))
        except ValueError:
            raise ValueError(f"--frames: cannot parse {part!r} (use e.g. 1:600 or 629 or 1,5,9)") from None
    bad = [f for f in out if f < 1 or f > n_frames]
    if bad:
        raise ValueError(f"--frames: frame {bad[0]} outside 1..{n_frames} of this video")
    return sorted(dict.fromkeys(out))


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="python -m render_scripts.twin", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--video", required=True, help="YCB-Video video id, e.g. 0050")
    p.add_argument("--frames", default="1:600",
                   help="frames to render: 'a:b' inclusive 1-based, 'n', or 'a,b,c' (default 1:600)")
    p.add_argument("--out", required=True, help="twin root (data/ image_sets/ models/ ...)")
    p.add_argument("--renderer", choices=["pyrender", "mitsuba"], default="pyrender",
                   help="pyrender (default, ~0.2 s CPU a frame) or mitsuba (path traced, seconds a "
                        "frame, no motion blur)")
    p.add_argument("--spp", type=int, default=16, help="mitsuba samples per pixel (default 16)")
    p.add_argument("--seed", type=int, default=0, help="seed of textures, lighting and sensor noise")
    p.add_argument("--ref-frame", type=int, default=1,
                   help="frame whose camera defines the scene (table, wall, lights); default 1, so "
                        "every frame range of a video gets the same scene")
    p.add_argument("--width", type=int, default=640,
                   help="image width (default 640, the real camera; other sizes scale K)")
    p.add_argument("--height", type=int, default=480, help="image height (default 480)")
    p.add_argument("--max-texture", type=int, default=2048,
                   help="downscale object textures to at most this a side (default 2048; 0 = keep 4096)")
    p.add_argument("--motion-blur", type=int, default=0,
                   help="average this many colour sub-renders between the previous and this frame's "
                        "poses (0 = off)")
    p.add_argument("--exposure", type=float, default=0.5,
                   help="motion blur: fraction of the frame interval the shutter is open (default 0.5)")
    p.add_argument("--lighting", choices=["random", "ambient"], default="random",
                   help="random: the seeded twin lighting (ambient + 1-3 directional lights, default); "
                        "ambient: texture colour only, no shading (a diagnostic: it separates what shading "
                        "costs the tracker; the rest of the scene is the same)")
    p.add_argument("--no-noise", action="store_true", help="write perfect colour and depth")
    p.add_argument("--sensor", metavar="JSON",
                   help="overrides of the sensor model as a JSON object of render_scripts.sensor.SensorModel "
                        "fields, e.g. '{\"sigma_angle_m\": 0}' (no incidence term) or '{\"sigma0_m\": 0, "
                        "\"sigma_quad_m\": 0, \"sigma_angle_m\": 0}' (dropouts only); recorded in twin_config")
    p.add_argument("--clean-depth", action="store_true",
                   help="also write the noise-free depth to clean_depth/<video>/NNNNNN-depth.png")
    p.add_argument("--ycb-root", help="YCB data root (default $YCB_ROOT, else ../shared/ycb)")
    p.add_argument("--force", action="store_true", help="re-render frames that already exist")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p.parse_args(argv)


# ------------------------------------------------------------------------------ scene geometry

def estimate_gravity(T_obj0: np.ndarray, ref: int) -> np.ndarray:
    """Gravity in the camera frame of frame index ``ref`` from the camera x axes of all frames."""
    R_ref = T_obj0[ref, :3, :3]
    # camera f's x axis in camera-ref coordinates: R_ref R_f^T e_x
    xs = np.einsum("ij,fkj->fik", R_ref, T_obj0[:, :3, :3])[:, :, 0]
    w, V = np.linalg.eigh(xs.T @ xs)
    g = V[:, 0]
    if g[1] < 0:  # point image-down
        g = -g
    return g / np.linalg.norm(g)


def support_plane(points: np.ndarray, g: np.ndarray, max_deg: float = 25.0):
    """(n, h): the plane n . p = h under ``points`` (all n . p <= h), n ~ g (pointing down)."""
    from scipy.spatial import ConvexHull
    n = g
    try:
        hull = ConvexHull(points)
        normals = hull.equations[:, :3]  # outward unit normals
        cosang = normals @ g
        sel = cosang > np.cos(np.deg2rad(max_deg))
        if sel.any():
            tri = points[hull.simplices]
            area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
            # the largest downward facet, then the area-weighted normal of the facets within 2 deg
            # of it (the objects' flat undersides; slivers between them would tilt the mean)
            best = normals[np.flatnonzero(sel)[np.argmax(area[sel])]]
            near = sel & (normals @ best > np.cos(np.deg2rad(2.0)))
            m = (normals[near] * area[near, None]).sum(0)
            if np.linalg.norm(m) > 0:
                n = m / np.linalg.norm(m)
    except Exception:  # degenerate hull: fall back to gravity
        n = g
    return n, float((points @ n).max())


def _noise_texture(rng, size, base, amp, beta=1.6) -> np.ndarray:
    """Seeded periodic (tileable) 1/f^beta noise texture around colour ``base`` (0..1), +-``amp``."""
    fy = np.fft.fftfreq(size)[:, None]
    fx = np.fft.fftfreq(size)[None, :]
    f = np.sqrt(fx * fx + fy * fy)
    f[0, 0] = 1.0
    spec = (rng.standard_normal((size, size)) + 1j * rng.standard_normal((size, size))) / f ** beta
    spec[0, 0] = 0.0
    img = np.real(np.fft.ifft2(spec)).astype(np.float32)
    img /= np.abs(img).max() + 1e-6
    col = np.asarray(base, np.float32)[None, None, :] * (1.0 + amp * img[..., None])
    grain = rng.normal(0, 0.015, (size, size, 1)).astype(np.float32)
    return np.clip(255 * (col + grain), 0, 255).astype(np.uint8)


def plane_quad(center, facing, axis_u, half_u, half_v, texture, tiles, name) -> ycb.ObjectMesh:
    """A one-sided textured rectangle whose front (winding and normals) faces ``facing``.

    (Two coincident copies with opposite windings would z-fight in a ray tracer, and a copy whose
    stored normals disagree with its winding is shaded from the wrong side.)
    """
    n = facing / np.linalg.norm(facing)
    a = axis_u - (axis_u @ n) * n
    a /= np.linalg.norm(a)
    b = np.cross(n, a)  # corners below run counter-clockwise around n
    c = np.array([center + su * half_u * a + sv * half_v * b for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    uv = np.array([[0, 0], [tiles, 0], [tiles, tiles * half_v / half_u], [0, tiles * half_v / half_u]], float)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    return ycb.ObjectMesh(name, c, faces, np.tile(n, (4, 1)), uv=uv, texture=texture)


def scale_K(K: np.ndarray, sx: float, sy: float) -> np.ndarray:
    """K of the same camera at an image scaled by (sx, sy): OpenCV pixel centres at integers, so
    u' + 1/2 = sx (u + 1/2), i.e. fx' = sx fx and cx' = sx (cx + 1/2) - 1/2."""
    out = K.astype(np.float64).copy()
    out[0, 0] *= sx
    out[1, 1] *= sy
    out[0, 2] = sx * (K[0, 2] + 0.5) - 0.5
    out[1, 2] = sy * (K[1, 2] + 0.5) - 0.5
    return out


class VideoScene:
    """Objects, poses, table, wall and lighting of one video (everything per-video, nothing per-frame)."""

    def __init__(self, root: Path, video: str, ref_frame: int, seed: int, max_texture: int | None,
                 width: int = 640, height: int = 480):
        self.root, self.video = root, video
        self.objects = ycb.video_objects(root, video)
        self.class_ids = [ycb.class_index(root, o) for o in self.objects]
        self.poses = {o: ycb.object_video_poses(root, o, video) for o in self.objects}
        self.n_frames = min(len(p) for p in self.poses.values())
        self.K = scale_K(ycb.K_matrix(*ycb.video_camera(video)), width / 640, height / 480)
        self.meshes = [ycb.load_object_mesh(root, o, max_texture=max_texture) for o in self.objects]
        self.points = {o: ycb.load_points(root, o) for o in self.objects}
        rng = np.random.default_rng([seed, int(video)])
        r = ref_frame - 1
        self.ref = r
        T0 = self.poses[self.objects[0]]
        g = estimate_gravity(T0, r)
        pts = np.concatenate([m.vertices[::7] @ self.poses[o][r, :3, :3].T + self.poses[o][r, :3, 3]
                              for o, m in zip(self.objects, self.meshes)])
        n, h = support_plane(pts, g)
        if h <= 0:
            # the camera must be above the table (the image-down sign guess fails for a camera
            # looking straight down): flip gravity and redo
            g = -g
            n, h = support_plane(pts, g)
        self.gravity, self.table_normal, self.table_offset = g, n, h
        centroid = pts.mean(0)
        foot = centroid + (h - centroid @ n) * n
        view_h = np.array([0.0, 0.0, 1.0]) - (np.array([0.0, 0.0, 1.0]) @ n) * n
        view_h /= np.linalg.norm(view_h)
        table_tex = _noise_texture(rng, 256, rng.uniform([0.35, 0.25, 0.15], [0.75, 0.6, 0.5]), 0.25)
        self.table = plane_quad(foot + 0.0005 * n, -n, view_h, 2.0, 2.0, table_tex, 6.0, "table")
        far = float((pts @ view_h).max())
        dist = far - foot @ view_h + rng.uniform(0.8, 2.0)
        wall_center = foot + dist * view_h - 1.5 * n
        wall_tex = _noise_texture(rng, 256, rng.uniform([0.4, 0.4, 0.4], [0.9, 0.9, 0.85]), 0.15)
        self.wall = plane_quad(wall_center, -view_h, np.cross(n, view_h), 4.0, 2.5, wall_tex, 3.0, "wall")
        self.lighting = lighting.random_twin_lighting(rng, -n)
        self.config = {
            "video": video, "reference_frame": ref_frame, "seed": seed,
            "objects": self.objects, "class_indexes": self.class_ids,
            "gravity_in_ref_camera": g.tolist(), "table_normal_in_ref_camera": n.tolist(),
            "table_offset_m": h, "angle_table_normal_vs_gravity_deg":
                float(np.degrees(np.arccos(np.clip(n @ g, -1, 1)))),
            "wall_distance_beyond_table_centre_m": float(dist), "lighting": self.lighting,
            "intrinsics_K": self.K.tolist(),
        }

    def T_cam_ref(self, k: int) -> np.ndarray:
        """Camera of frame index k <- reference camera (through the first object's GT poses)."""
        T0 = self.poses[self.objects[0]]
        return T0[k] @ cameras.invert(T0[self.ref])


def _interp_pose(Ta, Tb, s):
    """Pose between Ta (s=0) and Tb (s=1): lerp translation, slerp rotation."""
    from scipy.spatial.transform import Rotation, Slerp
    rots = Rotation.from_matrix(np.stack([Ta[:3, :3], Tb[:3, :3]]))
    out = np.eye(4)
    out[:3, :3] = Slerp([0, 1], rots)([s]).as_matrix()[0]
    out[:3, 3] = (1 - s) * Ta[:3, 3] + s * Tb[:3, 3]
    return out


class TwinRenderer:
    """Renders frames of one VideoScene with pyrender."""

    def __init__(self, scene: VideoScene, width: int, height: int):
        from .pyrender_backend import PyrenderRenderer
        self.s = scene
        self.r = PyrenderRenderer(width, height, znear=0.05, zfar=15.0)
        # objects are static in the reference camera ("world"): their shading normals live there
        self.obj_idx = [self.r.add_mesh(m, c, scene.poses[o][scene.ref, :3, :3])
                        for m, c, o in zip(scene.meshes, scene.class_ids, scene.objects)]
        self.table_idx = self.r.add_mesh(scene.table, 0)
        self.wall_idx = self.r.add_mesh(scene.wall, 0)

    def set_frame(self, k: int, object_poses=None):
        s = self.s
        T_cr = s.T_cam_ref(k)
        for i, o in zip(self.obj_idx, s.objects):
            self.r.set_pose(i, s.poses[o][k] if object_poses is None else object_poses[o])
        self.r.set_pose(self.table_idx, T_cr)
        self.r.set_pose(self.wall_idx, T_cr)
        self.r.set_lighting(s.lighting, T_cr[:3, :3])

    def render(self, k: int, motion_blur: int = 0, exposure: float = 0.5):
        """(rgb, depth, label, normals) of frame k (0-based); motion blur averages colour only."""
        self.set_frame(k)
        rgb, depth, label, normals = self.r.render(self.s.K, with_normals=True)
        if motion_blur > 1 and k > 0:
            acc = rgb.astype(np.float32)
            for j in range(1, motion_blur):
                frac = 1.0 - exposure * j / (motion_blur - 1)   # towards the previous frame
                poses = {o: _interp_pose(self.s.poses[o][k - 1], self.s.poses[o][k], frac)
                         for o in self.s.objects}
                self.set_frame(k, poses)
                T_cr = _interp_pose(self.s.T_cam_ref(k - 1), self.s.T_cam_ref(k), frac)
                self.r.set_pose(self.table_idx, T_cr)
                self.r.set_pose(self.wall_idx, T_cr)
                c, _, _ = self.r.render(self.s.K, with_labels=False)
                acc += c
            rgb = np.clip(np.rint(acc / motion_blur), 0, 255).astype(np.uint8)
            self.set_frame(k)
        return rgb, depth, label, normals


class MitsubaTwinRenderer:
    """The same scene path traced with mitsuba (slow; no motion blur).

    World = the reference camera: table, wall and lights are static there; each frame the objects'
    vertices are moved to their exact GT pose of that frame (``T_ref_cam(k) T_cam_obj(k)``).
    Sensor-model normals are estimated from the depth map.
    """

    def __init__(self, scene: VideoScene, width: int, height: int, spp: int = 16):
        from .mitsuba_backend import MitsubaRenderer
        self.s, self.width, self.height, self.spp = scene, width, height, spp
        meshes = list(scene.meshes) + [scene.table, scene.wall]
        labels = list(scene.class_ids) + [0, 0]
        self.r = MitsubaRenderer(meshes, labels, scene.lighting)

    def render(self, k: int, motion_blur: int = 0, exposure: float = 0.5):
        s = self.s
        T_cr = s.T_cam_ref(k)
        T_rc = cameras.invert(T_cr)
        for i, (o, m) in enumerate(zip(s.objects, s.meshes)):
            T = T_rc @ s.poses[o][k]
            self.r.set_vertices(i, m.vertices @ T[:3, :3].T + T[:3, 3], m.normals @ T[:3, :3].T)
        rgb, depth, label = self.r.render(s.K, T_cr, self.width, self.height, spp=self.spp,
                                          seed=int(s.video) * 100003 + k)
        return rgb, depth, label, None


def frame_meta(scene: VideoScene, k: int, width: int, height: int):
    """meta.mat dict and box.txt lines of frame index k."""
    N = len(scene.objects)
    poses = np.zeros((3, 4, N))
    center = np.zeros((N, 2))
    boxes = []
    for j, o in enumerate(scene.objects):
        T = scene.poses[o][k]
        poses[:, :, j] = T[:3, :4]
        center[j] = cameras.project(scene.K, T, np.zeros((1, 3)))[0]
        uv = cameras.project(scene.K, T, scene.points[o])
        x1, y1 = np.clip(uv.min(0), 0, [width - 1, height - 1])
        x2, y2 = np.clip(uv.max(0), 0, [width - 1, height - 1])
        boxes.append(f"{o} {x1:.2f} {y1:.2f} {x2:.2f} {y2:.2f}")
    meta = {"poses": poses, "cls_indexes": np.array(scene.class_ids, np.uint8).reshape(N, 1),
            "intrinsic_matrix": scene.K.astype(np.float64), "factor_depth": np.array([[10000]], np.uint16),
            "center": center}
    return meta, boxes


def _save_png(path: Path, arr: np.ndarray):
    """Write a PNG atomically (temporary name, then rename), so a killed run leaves no half file."""
    from PIL import Image
    tmp = path.with_name(path.name + ".tmp")
    Image.fromarray(arr).save(tmp, format="PNG", compress_level=1)
    os.replace(tmp, path)


def write_frame(out: Path, video: str, frame: int, rgb, depth_noisy, depth_clean, label, meta, boxes):
    """The five native files of one frame (+ clean depth); meta.mat and box.txt last."""
    import scipy.io as sio
    d = out / "data" / video
    stem = f"{frame:06d}"
    if depth_clean is not None:
        _save_png(out / "clean_depth" / video / f"{stem}-depth.png", sensor.depth_to_png16(depth_clean))
    _save_png(d / f"{stem}-color.png", rgb)
    _save_png(d / f"{stem}-depth.png", sensor.depth_to_png16(depth_noisy))
    _save_png(d / f"{stem}-label.png", label)
    tmp = d / f"{stem}-meta.mat.tmp"
    with open(tmp, "wb") as f:
        sio.savemat(f, meta, do_compression=False)
    os.replace(tmp, d / f"{stem}-meta.mat")
    tmp = d / f"{stem}-box.txt.tmp"
    tmp.write_text("\n".join(boxes) + "\n")
    os.replace(tmp, d / f"{stem}-box.txt")


FRAME_SUFFIXES = ("-color.png", "-depth.png", "-label.png", "-meta.mat", "-box.txt")


def frame_done(out: Path, video: str, frame: int, clean_depth: bool = False) -> bool:
    d = out / "data" / video
    done = all((d / f"{frame:06d}{s}").is_file() for s in FRAME_SUFFIXES)
    return done and (not clean_depth or (out / "clean_depth" / video / f"{frame:06d}-depth.png").is_file())


def write_static(out: Path, root: Path, video: str, objects: list[str], frames_done: list[int],
                 config: dict | None):
    """classes.txt, the frame list, points.xyz of the objects, and (when given) the scene config."""
    (out / "image_sets").mkdir(parents=True, exist_ok=True)
    shutil.copyfile(root / "image_sets" / "classes.txt", out / "image_sets" / "classes.txt")
    lst = out / "image_sets" / "twin.txt"
    entries = set(lst.read_text().split()) if lst.is_file() else set()
    entries |= {f"{video}/{f:06d}" for f in frames_done}
    lst.write_text("".join(f"{e}\n" for e in sorted(entries)))
    for o in objects:
        dst = out / "models" / o / "points.xyz"
        if not dst.is_file():
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(root / "models" / o / "points.xyz", dst)
    if config is not None:
        (out / "twin_config").mkdir(exist_ok=True)
        (out / "twin_config" / f"{video}.json").write_text(json.dumps(config, indent=1))


def check_same_sensor(config_path: Path, model: "sensor.SensorModel", no_noise: bool) -> None:
    """Refuse to add frames of another sensor model to a twin (or to skip its frames as done): raises ValueError
    naming the file and the fields that differ. Twins from before 15 Dec lack the newer fields (and ``no_noise``;
    then only the sensor model is compared, for a noisy request)."""
    if not config_path.is_file():
        return
    try:
        old = json.loads(config_path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{config_path}: not JSON ({e})") from None
    if "no_noise" in old and bool(old["no_noise"]) != bool(no_noise):
        raise ValueError(f"{config_path}: rendered with no_noise {old['no_noise']}, asked {bool(no_noise)}; "
                         "use another --out, or --force to re-render the requested frames")
    if no_noise or old.get("no_noise", False):
        return
    have = old.get("sensor_model", {})
    diff = [f"{k} {have.get(k)} -> {v}" for k, v in model.as_dict().items() if have.get(k) != v]
    if diff:
        raise ValueError(f"{config_path}: rendered with another sensor model ({', '.join(diff)}); use another "
                         "--out, or --force to re-render the requested frames")


def render_video(args) -> int:
    root = ycb.find_ycb_root(args.ycb_root)
    out = Path(args.out)
    objects = ycb.video_objects(root, args.video)
    n_frames = min(len(ycb.object_video_poses(root, o, args.video)) for o in objects)
    frames = parse_frames(args.frames, n_frames)
    todo = [f for f in frames if args.force or not frame_done(out, args.video, f, args.clean_depth)]
    if not args.quiet:
        print(f"twin: video {args.video}: {len(objects)} objects, {len(frames)} frames requested, "
              f"{len(frames) - len(todo)} already rendered", flush=True)
    if not 1 <= args.ref_frame <= n_frames:
        raise ValueError(f"--ref-frame {args.ref_frame} outside 1..{n_frames}")
    if args.renderer == "mitsuba" and args.motion_blur > 1:
        raise ValueError("--motion-blur is only implemented for --renderer pyrender")
    model = sensor.SensorModel.with_overrides(args.sensor)
    if not args.force:
        check_same_sensor(out / "twin_config" / f"{args.video}.json", model, args.no_noise)
    if not todo and (out / "twin_config" / f"{args.video}.json").is_file():
        write_static(out, root, args.video, objects, frames, None)  # nothing to render: no scene needed
        return 0
    scene = VideoScene(root, args.video, args.ref_frame, args.seed, args.max_texture or None,
                       args.width, args.height)
    if args.lighting == "ambient":
        scene.lighting = dict(lighting.preset("ambient"), frame="camera")
        scene.config["lighting"] = scene.lighting
    config = dict(scene.config, sensor_model=model.as_dict(), no_noise=bool(args.no_noise))
    if not todo:
        write_static(out, root, args.video, objects, frames, config)
        return 0
    (out / "data" / args.video).mkdir(parents=True, exist_ok=True)
    if args.clean_depth:
        (out / "clean_depth" / args.video).mkdir(parents=True, exist_ok=True)
    if args.renderer == "mitsuba":
        tr = MitsubaTwinRenderer(scene, args.width, args.height, args.spp)
    else:
        tr = TwinRenderer(scene, args.width, args.height)
    t0 = time.time()
    t_render = 0.0
    # PNG compression (zlib, GIL released) of frame k overlaps the rendering of frame k + 1
    writer = ThreadPoolExecutor(max_workers=1)
    pending = []
    for i, f in enumerate(todo):
        k = f - 1
        ta = time.time()
        rgb, depth, label, normals = tr.render(k, args.motion_blur, args.exposure)
        t_render += time.time() - ta
        rng = np.random.default_rng([args.seed, int(args.video), f])
        if args.no_noise:
            rgb_out, depth_out = rgb, depth
        else:
            rgb_out = sensor.noisy_color(rgb, rng, model)
            depth_out = sensor.noisy_depth(depth, scene.K, rng, model, normals)
        meta, boxes = frame_meta(scene, k, args.width, args.height)
        pending.append(writer.submit(write_frame, out, args.video, f, rgb_out, depth_out,
                                     depth if args.clean_depth else None, label, meta, boxes))
        while len(pending) > 2:
            pending.pop(0).result()  # re-raises a failed write
        if not args.quiet and ((i + 1) % 25 == 0 or i + 1 == len(todo)):
            dt = time.time() - t0
            print(f"twin: {args.video} {i + 1}/{len(todo)} frames, {1000 * dt / (i + 1):.0f} ms/frame "
                  f"(render {1000 * t_render / (i + 1):.0f} ms)", flush=True)
    for p in pending:
        p.result()
    writer.shutdown()
    if hasattr(tr.r, "close"):
        tr.r.close()
    write_static(out, root, args.video, objects, [f for f in frames if frame_done(out, args.video, f)], config)
    return 0


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        return render_video(args)
    except (ycb.DataError, ValueError) as e:
        print(f"twin: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
