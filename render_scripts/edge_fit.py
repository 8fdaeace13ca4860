"""How well a pose's silhouette fits the edges of a real colour image (an objective GT check).

    PYOPENGL_PLATFORM=osmesa python -m render_scripts.edge_fit --frame 629 --object 003_cracker_box \
        [--pose-json work/runs/rgb/opt/003_cracker_box_629.json]

For a pose of one object, the scene's objects are rendered (mesh, frame Y) at their GT poses with the
object at the tested pose; the object's *own* visible outline is the set of its label pixels whose
4-neighbour is background or a farther surface (outline pixels where the object is hidden belong to the
occluder and are left out). The score is the distance transform of the colour image's Canny edges,
sampled at those outline pixels: the mean truncated at ``--trunc`` px (a robust chamfer distance), the
median, and the share within 1 px. Candidates: the GT; the GT moved along the viewing ray of the object
origin so that its image scales by ±1, 2, 3 % (z / (1 ± s)); the GT shifted by ±1, 2, 3 px in x and y
(a lateral translation at the object's depth); and, with ``--pose-json`` (the JSON that
``pixtrack refine`` prints), that refinement's ``final_T_cam_obj``. A last search over scale and image
shift around the GT reports the best-fitting candidate, so one can see whether the GT sits at the colour
image's optimum. ``--native data/0000`` reads a native YCB-Video frame (``-meta.mat`` poses) instead.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from . import ycb


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="python -m render_scripts.edge_fit", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--gt-json", default=None, help="gt.json of the real frames (default <ycb>/real/0050/gt.json)")
    p.add_argument("--frame", type=int, help="frame number listed in gt.json")
    p.add_argument("--native", help="instead of gt.json: a native YCB-Video frame, e.g. data/0000 (under the "
                   "YCB root; its -meta.mat gives K and the GT poses)")
    p.add_argument("--object", help="object name")
    p.add_argument("--write-gt-json", metavar="DIR",
                   help="with --native: write the frame (colour, depth, K, GT poses) as DIR/gt.json + images, the "
                   "format of real/0050/gt.json, for `pixtrack refine/basin --gt-json`")
    p.add_argument("--write-control", metavar="DIR",
                   help="instead: write a control copy of gt.json's frames to DIR (the real frame with every "
                   "listed object replaced by its mesh render at the GT; depth copied), for `pixtrack refine "
                   "--gt-json DIR/gt.json`")
    p.add_argument("--pose-json", action="append", default=[],
                   help="a `pixtrack refine` JSON whose final_T_cam_obj is also scored (repeatable)")
    p.add_argument("--trunc", type=float, default=8.0, help="truncation of the chamfer distance, px")
    p.add_argument("--canny", default="30,80", help="Canny thresholds on the 8-bit grey image")
    p.add_argument("--ycb-root", help="YCB data root (default $YCB_ROOT, else ../shared/ycb)")
    p.add_argument("--json-out", help="also write the scores as JSON here")
    p.add_argument("--quick", action="store_true", help="skip the chamfer search over scale and shift")
    p.add_argument("--png", help="write a 4x crop with the GT outline (green) and the --pose-json outlines "
                   "(red) here")
    return p.parse_args(argv)


def smoothed(img: np.ndarray) -> np.ndarray:
    """``img`` Gaussian-smoothed (5x5, sigma 1 px), as edges are found on it."""
    import cv2
    return cv2.GaussianBlur(img, (5, 5), 1.0)


def smoothed_grey(img: np.ndarray) -> np.ndarray:
    """The 8-bit grey image of the colour image ``img``, smoothed by :func:`smoothed`."""
    import cv2
    return smoothed(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY))


def canny_edges(img: np.ndarray, canny: tuple[int, int]) -> np.ndarray:
    """Boolean map of the Canny edges (L2 gradient, thresholds ``canny``) of the colour image ``img``."""
    import cv2
    return cv2.Canny(smoothed_grey(img), canny[0], canny[1], L2gradient=True) > 0


def edge_distance(img: np.ndarray, canny: tuple[int, int]) -> np.ndarray:
    """Distance (px) from every pixel to the nearest Canny edge pixel of the colour image ``img``."""
    import cv2
    edges = canny_edges(img, canny)
    return cv2.distanceTransform((~edges).astype(np.uint8), cv2.DIST_L2, 5)


def own_outline(label: np.ndarray, depth: np.ndarray, me: int) -> np.ndarray:
    """Pixels of object ``me`` with a 4-neighbour that is background or a farther surface."""
    mine = label == me
    out = np.zeros_like(mine)
    for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        nl = np.roll(label, (dy, dx), (0, 1))
        nd = np.roll(depth, (dy, dx), (0, 1))
        out |= mine & (nl != me) & ((nl == 0) | (nd > depth + 0.01) | (nd <= 0))
    out[0, :] = out[-1, :] = out[:, 0] = out[:, -1] = False
    return out


def score(dist: np.ndarray, outline: np.ndarray, trunc: float) -> dict:
    d = dist[outline]
    if d.size == 0:
        return {"n": 0}
    return {"n": int(d.size), "mean_trunc_px": float(np.minimum(d, trunc).mean()),
            "median_px": float(np.median(d)), "within_1px": float((d <= 1.0).mean())}


def normal_offsets(img_grey: np.ndarray, mask: np.ndarray, outline: np.ndarray, reach: float = 6.0
                   ) -> np.ndarray:
    """Per outline pixel, the signed offset (px, + = outward) along the silhouette's outward normal of the
    strongest grey-level step of ``img_grey`` within ``reach`` px (directional derivative along the normal)."""
    import cv2
    from scipy.ndimage import map_coordinates
    m = cv2.GaussianBlur(mask.astype(np.float32), (0, 0), 2.0)
    gy, gx = np.gradient(m)
    g = cv2.GaussianBlur(img_grey.astype(np.float32), (0, 0), 1.0)
    iy, ix = np.gradient(g)
    ys, xs = np.nonzero(outline)
    nx, ny = -gx[ys, xs], -gy[ys, xs]
    nn = np.hypot(nx, ny) + 1e-9
    nx, ny = nx / nn, ny / nn
    ts = np.arange(-reach, reach + 1e-6, 0.25)
    px = xs[None, :] + ts[:, None] * nx[None, :]
    py = ys[None, :] + ts[:, None] * ny[None, :]
    dxs = map_coordinates(ix, [py, px], order=1, mode="nearest")
    dys = map_coordinates(iy, [py, px], order=1, mode="nearest")
    resp = np.abs(dxs * nx[None, :] + dys * ny[None, :])
    return ts[np.argmax(resp, axis=0)]


def scaled(T: np.ndarray, s: float) -> np.ndarray:
    """T moved along the ray through its origin so that its image scales by ``1 + s``."""
    out = T.copy()
    out[:3, 3] = T[:3, 3] / (1.0 + s)
    return out


def shifted(T: np.ndarray, K: np.ndarray, du: float, dv: float) -> np.ndarray:
    """T translated laterally so that its origin's image moves by (du, dv) px."""
    out = T.copy()
    z = T[2, 3]
    out[0, 3] += du * z / K[0, 0]
    out[1, 3] += dv * z / K[1, 1]
    return out


def native_frame(root: Path, folder: str, frame: int) -> tuple[Path, dict]:
    """A native YCB-Video frame as a one-frame gt.json-like dict (and a path in its folder)."""
    from scipy.io import loadmat
    d = root / folder
    meta = loadmat(d / f"{frame:06d}-meta.mat")
    names = ycb.classes(root)
    cls = np.asarray(meta["cls_indexes"]).ravel().astype(int)
    poses = np.asarray(meta["poses"], float).reshape(3, 4, -1)
    objs = {}
    for i, c in enumerate(cls):
        T = np.eye(4)
        T[:3] = poses[:, :, i]
        objs[names[c - 1]] = T.tolist()
    fr = {"frame": frame, "color": f"{frame:06d}-color.png", "depth": f"{frame:06d}-depth.png",
          "K": np.asarray(meta["intrinsic_matrix"], float).tolist(), "width": 640, "height": 480,
          "objects": objs}
    return d / "gt.json", {"frames": [fr]}


def write_control(root: Path, gt_path: Path, out: Path) -> None:
    """The frames of ``gt_path`` with their objects replaced by mesh renders at the GT, and a gt.json, in ``out``.

    On these frames colour and GT agree by construction while background, occluders' layout, camera
    and noise stay real: what RGB refinement does there separates the pipeline from the object pixels."""
    import shutil
    from PIL import Image
    from .pyrender_backend import PyrenderRenderer
    gt = json.loads(gt_path.read_text())
    out.mkdir(parents=True, exist_ok=True)
    for fr in gt["frames"]:
        r = PyrenderRenderer(fr["width"], fr["height"])
        for i, (n, T) in enumerate(fr["objects"].items()):
            r.add_mesh(ycb.load_object_mesh(root, n, max_texture=2048), i + 1)
            r.set_pose(i, np.asarray(T, float))
        rgb, _, label = r.render(np.asarray(fr["K"], float))
        r.close()
        img = np.asarray(Image.open(gt_path.parent / fr["color"]).convert("RGB")).copy()
        img[label > 0] = rgb[label > 0]
        Image.fromarray(img).save(out / fr["color"])
        if fr.get("depth"):
            shutil.copy(gt_path.parent / fr["depth"], out / fr["depth"])
    gt["doc"] = f"Control copy of {gt_path} (objects replaced by mesh renders at the GT). " + gt.get("doc", "")
    (out / "gt.json").write_text(json.dumps(gt))


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.write_gt_json:
        if not (args.native and args.frame):
            print("edge_fit: --write-gt-json needs --native and --frame", file=sys.stderr)
            return 2
        import shutil
        root = ycb.find_ycb_root(args.ycb_root)
        src, gt = native_frame(root, args.native, args.frame)
        out = Path(args.write_gt_json)
        out.mkdir(parents=True, exist_ok=True)
        fr = gt["frames"][0]
        fr["video"] = Path(args.native).name
        for key in ("color", "depth"):
            shutil.copy(src.parent / fr[key], out / fr[key])
        gt["doc"] = f"{args.native} frame {args.frame} from its -meta.mat (poses 4x4 object-to-camera, metres, frame Y)"
        (out / "gt.json").write_text(json.dumps(gt))
        print(f"edge_fit: wrote {out / 'gt.json'}")
        return 0
    if args.write_control:
        root = ycb.find_ycb_root(args.ycb_root)
        gt_path = Path(args.gt_json) if args.gt_json else root / "real" / "0050" / "gt.json"
        write_control(root, gt_path, Path(args.write_control))
        print(f"edge_fit: wrote the control frames of {gt_path} to {args.write_control}")
        return 0
    if args.frame is None or args.object is None:
        print("edge_fit: --frame and --object are needed (or --write-control)", file=sys.stderr)
        return 2
    import cv2  # noqa: F401  (fail early without opencv)
    from PIL import Image
    from .pyrender_backend import PyrenderRenderer
    root = ycb.find_ycb_root(args.ycb_root)
    if args.native:
        gt_path, gt = native_frame(root, args.native, args.frame)
    else:
        gt_path = Path(args.gt_json) if args.gt_json else root / "real" / "0050" / "gt.json"
        gt = json.loads(gt_path.read_text())
    fr = next((f for f in gt["frames"] if f["frame"] == args.frame), None)
    if fr is None or args.object not in fr["objects"]:
        print(f"edge_fit: frame {args.frame} / {args.object} not in {gt_path}", file=sys.stderr)
        return 2
    K = np.asarray(fr["K"], float)
    img = np.asarray(Image.open(gt_path.parent / fr["color"]).convert("RGB"))
    canny = tuple(int(v) for v in args.canny.split(","))
    dist = edge_distance(img, canny)
    r = PyrenderRenderer(fr["width"], fr["height"])
    names = list(fr["objects"])
    for i, n in enumerate(names):
        r.add_mesh(ycb.load_object_mesh(root, n, max_texture=256), i + 1)
        r.set_pose(i, np.asarray(fr["objects"][n], float))
    me = names.index(args.object)
    T_gt = np.asarray(fr["objects"][args.object], float)

    grey = img.astype(np.float32).mean(axis=2)

    def render_at(T):
        r.set_pose(me, T)
        rgb, depth, label = r.render(K)
        return rgb, depth, label, own_outline(label, depth, me + 1)

    def fit(T):
        return score(dist, render_at(T)[3], args.trunc)

    def offsets(T, image_grey):
        _, _, label, outline = render_at(T)
        t = normal_offsets(image_grey, label == me + 1, outline)
        return {"n": int(t.size), "median_px": float(np.median(t)), "mean_px": float(t.mean()),
                "within_1px": float((np.abs(t) <= 1.0).mean())}

    rows = [("GT", fit(T_gt))]
    for s in (-0.03, -0.02, -0.01, 0.01, 0.02, 0.03):
        rows.append((f"GT scale {1 + s:.2f}", fit(scaled(T_gt, s))))
    for du, dv in ((1, 0), (-1, 0), (0, 1), (0, -1), (2, 0), (-2, 0), (0, 2), (0, -2), (3, 0), (-3, 0),
                   (0, 3), (0, -3)):
        rows.append((f"GT shift ({du:+d},{dv:+d}) px", fit(shifted(T_gt, K, du, dv))))
    poses = [("GT", T_gt)]
    for pj in args.pose_json:
        T = np.asarray(json.loads(Path(pj).read_text())["final_T_cam_obj"], float)
        rows.append((f"pose {Path(pj).name}", fit(T)))
        poses.append((f"pose {Path(pj).name}", T))
    # Edge offsets along the outline normal: on the real image, and on a control image that is the real
    # frame with the scene's mesh render pasted in at the GT (its silhouette is exact by construction, so
    # its offsets are the measuring method's own bias from texture near the outline).
    prof = []
    rgb_gt, _, label_gt, _ = render_at(T_gt)
    ctrl = img.copy()
    ctrl[label_gt > 0] = rgb_gt[label_gt > 0]
    ctrl_grey = ctrl.astype(np.float32).mean(axis=2)
    prof.append(("control (mesh render pasted at GT)", offsets(T_gt, ctrl_grey)))
    for name, T in poses:
        prof.append((f"real, outline of {name}", offsets(T, grey)))
    for s in (-0.02, 0.02):
        prof.append((f"real, outline of GT scale {1 + s:.2f}", offsets(scaled(T_gt, s), grey)))
    # The scale at which the real image's mean offset equals the control's: where the colour image
    # puts the outline, expressed as a move along the viewing ray.
    target = prof[0][1]["mean_px"]
    scan = [(s, offsets(scaled(T_gt, s), grey)["mean_px"])
            for s in np.arange(-0.05, 0.0201, 0.005)]
    s_fit = min(scan, key=lambda v: abs(v[1] - target))[0]
    dist_gt = float(np.linalg.norm(T_gt[:3, 3]))
    implied = {"scale": 1 + float(s_fit), "along_ray_mm": 1000 * dist_gt * (1 / (1 + s_fit) - 1)}
    if args.png:
        draw = [(T_gt, (0, 255, 0))] + [(T, (255, 0, 0)) for _, T in poses[1:]]
        masks = [render_at(T)[3] for T, _ in draw]
        ys, xs = np.nonzero(masks[0])
        y0, y1 = max(ys.min() - 12, 0), min(ys.max() + 13, img.shape[0])
        x0, x1 = max(xs.min() - 12, 0), min(xs.max() + 13, img.shape[1])
        big = np.repeat(np.repeat(img[y0:y1, x0:x1], 4, 0), 4, 1).copy()
        for m, (_, col) in zip(masks, draw):
            my, mx = np.nonzero(m[y0:y1, x0:x1])
            for a in range(1, 3):
                for b in range(1, 3):
                    big[4 * my + a, 4 * mx + b] = col
        Image.fromarray(big).save(args.png)
    best = (None, np.inf)
    for s in np.arange(-0.05, 0.0301, 0.005) if not args.quick else [0.0]:
        for du in range(-3, 4) if not args.quick else [0]:
            for dv in range(-3, 4) if not args.quick else [0]:
                sc = fit(shifted(scaled(T_gt, s), K, du, dv))["mean_trunc_px"]
                if sc < best[1]:
                    best = ((round(float(s), 3), du, dv), sc)
    r.close()
    print(f"edge_fit: {args.object} frame {args.frame}, colour edges, chamfer truncated at "
          f"{args.trunc} px")
    print(f"{'candidate':<44} {'n':>5} {'mean_trunc':>10} {'median':>7} {'<=1px':>6}")
    for name, s in rows:
        print(f"{name:<44} {s['n']:>5} {s['mean_trunc_px']:>10.3f} {s['median_px']:>7.2f} "
              f"{100 * s['within_1px']:>5.1f}%")
    print(f"best of scale -5..+3 % x shift -3..3 px: scale {1 + best[0][0]:.3f}, shift ({best[0][1]:+d},"
          f"{best[0][2]:+d}) px, mean_trunc {best[1]:.3f}")
    print("strongest grey step along the outline normal within 6 px (+ = outside the outline):")
    print(f"{'image / outline':<44} {'n':>5} {'median':>7} {'mean':>6} {'|t|<=1':>6}")
    for name, o in prof:
        print(f"{name:<44} {o['n']:>5} {o['median_px']:>+7.2f} {o['mean_px']:>+6.2f} "
              f"{100 * o['within_1px']:>5.1f}%")
    print(f"colour-implied scale (real mean offset = control's): {implied['scale']:.3f}, i.e. the object "
          f"{implied['along_ray_mm']:+.1f} mm along the viewing ray from the GT")
    if args.json_out:
        Path(args.json_out).write_text(json.dumps({"rows": rows, "best": best, "offsets": prof, "implied": implied},
                                                  indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
