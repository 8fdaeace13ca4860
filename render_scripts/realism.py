"""The rungs of a realism ladder: twins of real YCB-Video clip frames with one more effect of the real frames each.

    python -m render_scripts.realism gt-twin --refined work/gt_refined --videos 0001,0049 --frames 1:10 \\
        --out work/realism/gt_error [--ycb-root DIR]
    python -m render_scripts.realism effects --twin work/realism/gt_error --out work/realism/registration \\
        --videos 0001 --frames 1:10 --registration work/gt_refined [--colour] [--blur] [--surroundings]

``gt-twin`` renders the twin (:mod:`.twin`, its defaults; ``--renderer mitsuba`` path-traces its lights) with every object at its *refined* GT
(:mod:`.gt_refine`, ``<refined>/<video>/NNNNNN-gt.json``: the audit's estimate of where the objects really are)
and writes the *dataset's* GT into its ``-meta.mat`` and ``-box.txt``: a tracker started from and scored against
that GT meets the dataset's GT error as it does on the real frames. It renders through a YCB root of links to the
real one whose ``poses/`` carry the refined poses of the refined frames (under ``<out>/ycb_refined``).

``colour-camera`` writes the real clips with the audit's colour camera (``K_colour``) as their camera in
``-meta.mat`` (the rest links to the real files): a tracker of the colour image then projects with the colour
camera's focal lengths and principal point instead of the depth / GT camera's.

``effects`` writes a twin root whose colour (and, with ``--surroundings``, depth) images are those of ``--twin``
with effects of the real frames added, in this order, each fitted per video against the real frames
(``<ycb-root>/data/<video>``) of ``--frames``:

* ``--registration DIR``: the colour image is seen by the colour camera of the audit's colour-depth registration
  (``DIR/<video>/refine.json``): colour pixel = :func:`gt_refine.colour_pixels` of the depth / GT pixel, so
  the colour image no longer lines up with the depth, the labels and the GT, as on the real clips
  (``--registration-shift-only``: the registration as the one image shift it makes where the objects are, without
  its scale and roll);
* ``--colour``: the camera's colour response (white balance, gamma, the scanned texture's colours): per channel, a
  monotone look-up table that maps the twin's grey levels on the objects to the real ones' (quantile matching
  over the objects' pixels where the twin's and the real label agree, eroded by 2 px);
* ``--blur``: a Gaussian blur (texture and optics) whose sigma (0 to 3 px, steps of 0.25) makes the mean colour
  gradient on those pixels the real one's;
* ``--noise``: the camera's pixel noise: Gaussian noise (sigma 0 to 12 grey levels, steps of 0.25, seeded per
  video) added until the noise on those pixels (:func:`flat_noise`, where they are flattest) is the real one's;
* ``--surroundings``: the real background and clutter: every pixel the twin's label calls background takes the
  real frame's colour (through the registration's warp of the label when it is on) and its sensor depth.

Depth, labels, meta and boxes are links to ``--twin``'s unless changed. ``<out>/realism.json`` records the fitted
parameters per video. Frames already written are rewritten (the fits change with the inputs).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np

from . import ycb

SUFFIXES = ("-color.png", "-depth.png", "-label.png", "-meta.mat", "-box.txt")


def parse_frames(spec: str) -> list[int]:
    """``a:b`` (inclusive) or ``a,b,c`` -> frame numbers."""
    try:
        if ":" in spec:
            a, b = spec.split(":")
            return list(range(int(a), int(b) + 1))
        return [int(x) for x in spec.split(",")]
    except ValueError:
        raise ycb.DataError(f"--frames {spec!r}: expected 'a:b' or 'a,b,c'") from None


def _read_json(path: Path):
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ycb.DataError(f"missing file {path}") from None
    except json.JSONDecodeError as e:
        raise ycb.DataError(f"{path}: not valid JSON ({e})") from None


# ------------------------------------------------------------------------------------------------ gt-twin
def mat_to_quat(R: np.ndarray) -> np.ndarray:
    """(qw, qx, qy, qz) of a rotation matrix, qw >= 0."""
    from scipy.spatial.transform import Rotation
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    q = np.array([w, x, y, z])
    return q if w >= 0 else -q


def refined_root(root: Path, refined: Path, videos: list[str], frames: list[int], out: Path) -> Path:
    """A YCB root of links to ``root`` whose ``poses/<obj>.txt`` hold the refined poses of ``frames``."""
    idx = _read_json(root / "poses" / "index.json")
    if "segments" not in idx:
        raise ycb.DataError(f"{root / 'poses/index.json'}: missing field 'segments'")
    out.mkdir(parents=True, exist_ok=True)
    for entry in root.iterdir():
        link = out / entry.name
        if entry.name != "poses" and not link.exists():
            link.symlink_to(entry.resolve())
    pdir = out / "poses"
    if pdir.exists():
        shutil.rmtree(pdir)
    pdir.mkdir()
    (pdir / "index.json").symlink_to((root / "poses" / "index.json").resolve())
    new: dict[str, dict[int, str]] = {}
    for v in videos:
        for f in frames:
            rec = _read_json(refined / v / f"{f:06d}-gt.json")
            for name, o in rec["objects"].items():
                T = np.asarray(o["T_cam_obj"], float)
                q = mat_to_quat(T[:3, :3])
                line = " ".join(f"{x:.9f}" for x in (*q, *T[:3, 3]))
                new.setdefault(name, {})[(v, f)] = line
    for obj_file in sorted((root / "poses").glob("*.txt")):
        name = obj_file.stem
        if name not in new:
            (pdir / obj_file.name).symlink_to(obj_file.resolve())
            continue
        lines = obj_file.read_text().splitlines()
        for seg in idx["segments"].get(name, []):
            v, start, end = seg
            for (vv, f), line in new[name].items():
                if vv == v and start + f - 1 < end:
                    lines[start + f - 1] = line
        (pdir / obj_file.name).write_text("\n".join(lines) + "\n")
    return out


def gt_twin(root: Path, refined: Path, videos: list[str], frames: list[int], out: Path, quiet: bool,
            renderer: str = "pyrender") -> None:
    """Render the twin at the refined GT and write the dataset's GT as its GT (module doc)."""
    from . import twin
    fake = refined_root(root, refined, videos, frames, out / "ycb_refined")
    spec = f"{frames[0]}:{frames[-1]}" if frames == list(range(frames[0], frames[-1] + 1)) else \
        ",".join(map(str, frames))
    for v in videos:
        argv = ["--video", v, "--frames", spec, "--out", str(out), "--ycb-root", str(fake), "--force",
                "--renderer", renderer]
        if quiet:
            argv.append("--quiet")
        if twin.main(argv) != 0:
            raise ycb.DataError(f"twin: rendering {v} {spec} into {out} failed")
        # meta.mat and box.txt from the dataset's GT (the true root's poses), as twin.py writes them
        import scipy.io as sio
        scene = twin.VideoScene(root, v, 1, 0, 16)
        for f in frames:
            meta, boxes = twin.frame_meta(scene, f - 1, 640, 480)
            d = out / "data" / v
            with open(d / f"{f:06d}-meta.mat.tmp", "wb") as fh:
                sio.savemat(fh, meta, do_compression=False)
            os.replace(d / f"{f:06d}-meta.mat.tmp", d / f"{f:06d}-meta.mat")
            (d / f"{f:06d}-box.txt").write_text("\n".join(boxes) + "\n")


# ------------------------------------------------------------------------------------------------ effects
def read_rgb(path: Path) -> np.ndarray:
    import cv2
    im = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if im is None:
        raise ycb.DataError(f"cannot read image {path}")
    return im[..., ::-1].copy()


def read_raw(path: Path) -> np.ndarray:
    import cv2
    im = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if im is None:
        raise ycb.DataError(f"cannot read image {path}")
    return im


def registration_maps(K: np.ndarray, reg, shape) -> tuple[np.ndarray, np.ndarray]:
    """For each colour pixel, the depth / GT pixel it shows (the inverse of :func:`gt_refine.colour_pixels`, by
    fixed-point iteration): float32 maps for ``cv2.remap``."""
    from .gt_refine import colour_pixels
    h, w = shape
    ys, xs = np.mgrid[0:h, 0:w]
    target = np.stack([xs.ravel(), ys.ravel()], 1).astype(float)
    src = target.copy()
    for _ in range(6):
        src = src - (colour_pixels(K, reg, src) - target)
    return src[:, 0].reshape(h, w).astype(np.float32), src[:, 1].reshape(h, w).astype(np.float32)


def agreeing_mask(twin_label: np.ndarray, real_label: np.ndarray) -> np.ndarray:
    """Object pixels where the twin's and the real label agree, eroded by 2 px."""
    import cv2
    m = ((twin_label == real_label) & (twin_label > 0)).astype(np.uint8)
    return cv2.erode(m, np.ones((5, 5), np.uint8)) > 0


def fit_luts(twin_px: np.ndarray, real_px: np.ndarray) -> np.ndarray:
    """Per channel, the monotone table (3, 256) mapping the twin's grey levels to the real ones' quantiles."""
    luts = np.zeros((3, 256), np.uint8)
    qs = np.linspace(0, 1, 257)
    for c in range(3):
        tq = np.quantile(twin_px[:, c], qs)
        rq = np.quantile(real_px[:, c], qs)
        tq = tq + np.arange(len(tq)) * 1e-6               # strictly increasing for the interpolation
        luts[c] = np.clip(np.rint(np.interp(np.arange(256), tq, rq)), 0, 255).astype(np.uint8)
    return luts


def mean_gradient(img: np.ndarray, mask: np.ndarray) -> float:
    import cv2
    g = img.astype(np.float32)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3) / 8
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3) / 8
    mag = np.sqrt((gx ** 2 + gy ** 2).sum(-1))
    return float(mag[mask].mean())


def blur(img: np.ndarray, sigma: float) -> np.ndarray:
    import cv2
    if sigma <= 0:
        return img
    return np.clip(np.rint(cv2.GaussianBlur(img.astype(np.float32), (0, 0), sigma)), 0, 255).astype(np.uint8)


def flat_noise(img: np.ndarray, mask: np.ndarray) -> float:
    """Pixel noise (grey levels) of an image on ``mask``: Immerkaer's estimate (the mean absolute response to the
    3 x 3 Laplacian difference kernel, times sqrt(pi / 2) / 6) on the 30 % of the mask's pixels with the weakest
    gradient, where texture does not count as noise; the mean over the channels."""
    import cv2
    kern = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)
    g = img.astype(np.float32)
    out = []
    for c in range(3):
        r = np.abs(cv2.filter2D(g[..., c], -1, kern))[mask]
        gm = np.hypot(cv2.Sobel(g[..., c], cv2.CV_32F, 1, 0), cv2.Sobel(g[..., c], cv2.CV_32F, 0, 1))[mask]
        flat = gm <= np.quantile(gm, 0.3)
        out.append(np.sqrt(np.pi / 2) * r[flat].mean() / 6)
    return float(np.mean(out))


def add_noise(img: np.ndarray, draw: np.ndarray, sigma: float) -> np.ndarray:
    """``img`` plus ``sigma`` times the standard-normal ``draw``, rounded and clipped to 8 bits."""
    if sigma <= 0:
        return img
    return np.clip(np.rint(img + sigma * draw), 0, 255).astype(np.uint8)


def effects(root: Path, twin: Path, out: Path, videos: list[str], frames: list[int], registration: Path | None,
            colour: bool, do_blur: bool, noise: bool, surroundings: bool, quiet: bool,
            shift_only: bool = False) -> dict:
    """Write the effects' twin (module doc); returns the fitted parameters per video."""
    import cv2
    from scipy.io import loadmat
    fitted = {}
    for d in ("image_sets", "models", "twin_config"):
        link = out / d
        if (twin / d).exists() and not link.exists():
            out.mkdir(parents=True, exist_ok=True)
            link.symlink_to((twin / d).resolve())
    for v in videos:
        src, dst, real = twin / "data" / v, out / "data" / v, root / "data" / v
        dst.mkdir(parents=True, exist_ok=True)
        meta = loadmat(src / f"{frames[0]:06d}-meta.mat")
        K = np.asarray(meta["intrinsic_matrix"], float)
        par: dict = {}
        cols, labels, reals, real_labels = [], [], [], []
        for f in frames:
            for p in (src / f"{f:06d}{s}" for s in SUFFIXES):
                if not p.is_file():
                    raise ycb.DataError(f"missing file {p}")
            cols.append(read_rgb(src / f"{f:06d}-color.png"))
            labels.append(read_raw(src / f"{f:06d}-label.png"))
            reals.append(read_rgb(real / f"{f:06d}-color.png"))
            real_labels.append(read_raw(real / f"{f:06d}-label.png"))
        h, w = labels[0].shape
        colour_labels = labels
        if registration is not None:
            rec = _read_json(registration / v / "refine.json")
            rg = rec.get("colour_registration")
            if rg is None:
                raise ycb.DataError(f"{registration / v / 'refine.json'}: missing field 'colour_registration'")
            if shift_only:
                # the registration as one image shift where the objects are: no scale, no roll
                if "mean_shift_at_objects_px" not in rg:
                    raise ycb.DataError(f"{registration / v / 'refine.json'}: missing field "
                                        "'colour_registration.mean_shift_at_objects_px'")
                rg = {"offset_px": rg["mean_shift_at_objects_px"], "scale": 0.0, "roll_deg": 0.0}
            reg = [rg["offset_px"][0], rg["offset_px"][1], rg["scale"], np.radians(rg["roll_deg"])]
            mx, my = registration_maps(K, reg, (h, w))
            cols = [cv2.remap(c, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE) for c in cols]
            colour_labels = [cv2.remap(lb, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
                             for lb in labels]
            par["registration"] = rg
        # the real label is in the depth / GT camera too: carried into the colour image the same way
        real_colour_labels = real_labels if registration is None else [
            cv2.remap(lb, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE) for lb in real_labels]
        masks = [agreeing_mask(a, b) for a, b in zip(colour_labels, real_colour_labels)]
        if colour:
            tpx = np.concatenate([c[m] for c, m in zip(cols, masks)])
            rpx = np.concatenate([r[m] for r, m in zip(reals, masks)])
            luts = fit_luts(tpx, rpx)
            cols = [np.stack([luts[ch][c[..., ch]] for ch in range(3)], -1) for c in cols]
            par["colour_lut_at"] = {str(x): luts[:, x].tolist() for x in (0, 32, 64, 128, 192, 255)}
            par["colour_mean_before_after_real"] = [tpx.mean(0).round(1).tolist(),
                                                    np.concatenate([c[m] for c, m in zip(cols, masks)])
                                                    .mean(0).round(1).tolist(), rpx.mean(0).round(1).tolist()]
        if do_blur:
            target = np.mean([mean_gradient(r, m) for r, m in zip(reals, masks)])
            best = None
            for s in np.arange(0, 3.01, 0.25):
                g = np.mean([mean_gradient(blur(c, s), m) for c, m in zip(cols, masks)])
                if best is None or abs(g - target) < best[1]:
                    best = (float(s), abs(g - target), float(g))
            cols = [blur(c, best[0]) for c in cols]
            par["blur_sigma_px"] = best[0]
            par["mean_gradient_twin_real"] = [round(best[2], 3), round(float(target), 3)]
        if noise:
            target = float(np.mean([flat_noise(r, m) for r, m in zip(reals, masks)]))
            rng = np.random.default_rng([int(v), 7])
            draws = [rng.standard_normal(c.shape).astype(np.float32) for c in cols]
            best = None
            for s_ in np.arange(0, 12.01, 0.25):
                res = float(np.mean([flat_noise(add_noise(c, d, s_), m) for c, d, m in zip(cols, draws, masks)]))
                if best is None or abs(res - target) < best[1]:
                    best = (float(s_), abs(res - target), res)
            cols = [add_noise(c, d, best[0]) for c, d in zip(cols, draws)]
            par["noise_sigma"] = best[0]
            par["noise_twin_real"] = [round(best[2], 3), round(target, 3)]
        for i, f in enumerate(frames):
            stem = f"{f:06d}"
            c = cols[i]
            if surroundings:
                bg = colour_labels[i] == 0
                c = np.where(bg[..., None], reals[i], c)
                depth = read_raw(src / f"{stem}-depth.png")
                real_depth = read_raw(real / f"{stem}-depth.png")
                depth = np.where(labels[i] == 0, real_depth, depth).astype(np.uint16)
                tmp = dst / f"{stem}-depth.tmp.png"
                cv2.imwrite(str(tmp), depth)
                os.replace(tmp, dst / f"{stem}-depth.png")
            tmp = dst / f"{stem}-color.tmp.png"
            cv2.imwrite(str(tmp), np.ascontiguousarray(c[..., ::-1]))
            os.replace(tmp, dst / f"{stem}-color.png")
            for s in SUFFIXES[1:]:
                p = dst / f"{stem}{s}"
                if s == "-depth.png" and surroundings:
                    continue
                if p.is_symlink() or p.exists():
                    p.unlink()
                p.symlink_to((src / f"{stem}{s}").resolve())
        if surroundings:
            par["surroundings"] = "real background colour and depth"
        fitted[v] = par
        if not quiet:
            print(f"realism: {v}: {len(frames)} frames -> {dst} {json.dumps(par)}", file=sys.stderr)
    sets = out / "image_sets"
    if not sets.exists():
        sets.mkdir(parents=True)
        shutil.copyfile(root / "image_sets" / "classes.txt", sets / "classes.txt")
    prev = _read_json(out / "realism.json") if (out / "realism.json").is_file() else {}
    prev.update(fitted)
    (out / "realism.json").write_text(json.dumps(prev, indent=1))
    return fitted


# ------------------------------------------------------------------------------------------------ report
#: Objects scored by ADD-S (the YCB-Video toolbox's symmetric set), every other one by ADD.
SYMMETRIC = {"024_bowl", "036_wood_block", "051_large_clamp", "052_extra_large_clamp", "061_foam_brick"}
#: The error measures of the ladder: (column of frames.csv, label, unit).
MEASURES = (("add", "ADD(-S)", "mm"), ("rot_err_deg", "rot", "deg"), ("prj_px", "PRJ", "px"))


def read_rows(path: Path) -> list[dict]:
    """The rows of a run's per-frame CSV (``frames.csv`` or ``frames.csv.gz``)."""
    import csv
    import gzip
    if not path.is_file() and Path(str(path) + ".gz").is_file():
        path = Path(str(path) + ".gz")
    if not path.is_file():
        raise ycb.DataError(f"missing file {path}")
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", newline="") as f:
        rows = list(csv.DictReader(f))
    for i, r in enumerate(rows):
        for key in ("method", "mode", "video", "frame", "object", "status", "add_mm", "adds_mm", "rot_err_deg",
                    "prj_px"):
            if key not in r:
                raise ycb.DataError(f"{path}: row {i + 2}: field {key!r} missing")
    return rows


def medians(rows: list[dict], frames: set[int]) -> dict:
    """Per (video, object): median of each measure over ``frames``, a failed frame counting as infinite, and the
    number of failed frames."""
    groups: dict = {}
    for r in rows:
        if int(r["frame"]) not in frames:
            continue
        failed = r["status"] != "ok"
        add = float(r["adds_mm"] if r["object"] in SYMMETRIC else r["add_mm"])
        prj = float(r["prj_px"]) if r["prj_px"] else float("nan")
        vals = {"add": add, "rot_err_deg": float(r["rot_err_deg"]), "prj_px": prj}
        g = groups.setdefault((r["video"], r["object"]), {"n": 0, "failed": 0, **{m: [] for m, _, _ in MEASURES}})
        g["n"] += 1
        g["failed"] += failed
        for m, _, _ in MEASURES:
            g[m].append(float("inf") if failed else vals[m])
    return {k: {"n": g["n"], "failed": g["failed"], **{m: float(np.median(g[m])) for m, _, _ in MEASURES}}
            for k, g in groups.items()}


def fmt(x: float) -> str:
    if not np.isfinite(x):
        return "∞"
    return f"{x:.2f}" if x < 10 else f"{x:.1f}"


def ratio(real: float, twin: float) -> float:
    if not np.isfinite(real) and not np.isfinite(twin):
        return 1.0
    if not np.isfinite(real):
        return float("inf")
    if not np.isfinite(twin):
        return 0.0
    return real / max(twin, 1e-9)


def fmt_ratio(x: float) -> str:
    if np.isnan(x):
        return "–"
    if not np.isfinite(x):
        return "∞"
    if x == 0:
        return "0"
    return f"{x:.2f}" if x < 10 else f"{x:.0f}"


def report(runs: Path, rungs: list[tuple[str, str]], methods: list[tuple[str, str]], frames: set[int],
           out: Path, note: str, fitted: dict, side: list[tuple[str, str, str]] = ()) -> str:
    """The realism ladder (``results/realism.md``) from the runs ``<runs>/<rung>/<method>_<mode>/frames.csv``:
    rung ``real`` the real frames, the first other rung the ideal twin, every next one the one before plus one
    effect. ``side``: variants off the ladder, ``(name, method:mode,..., description)``, each shown beside the real
    frames and the ladder rung named first in its description (``rung: ...``)."""
    med = {}
    for rung, _ in [("real", "")] + rungs:
        for method, mode in methods:
            rows = read_rows(runs / rung / f"{method}_{mode}" / "frames.csv")
            med[(rung, method, mode)] = medians(rows, frames)
    keys = sorted(med[("real", *methods[0])])
    names = [r for r, _ in rungs]
    lines = [note, ""]
    lines += ["## The rungs", "", "| rung | what the twin gains | fitted per video (what this rung adds) |",
              "|---|---|---|"]
    seen: dict[str, list[str]] = {}
    for r, desc in rungs:
        cell = []
        for v, bits in fitted.get(r, {}).items():
            new = [b for b in bits if b not in seen.get(v, [])]
            seen[v] = bits
            if new:
                cell.append(f"{v}: " + "; ".join(new))
        lines.append(f"| {r} | {desc} | {'<br>'.join(cell)} |")
    lines.append("")
    # the summary: per rung and method, how far the twin's medians are from the real ones
    for m, label, _ in MEASURES:
        lines += [f"## Summary: twin / real agreement per rung, median {label}", "",
                  f"Per method: the geometric mean over the clip-objects of real / twin median {label} (both finite), "
                  "how many clip-objects are within 2x (0.5 <= ratio <= 2, failures equal on both counting as "
                  "agreement), and the share of the ideal twin's log gap closed (1 - mean |log ratio| / that of the "
                  "ideal twin) with, in brackets, this rung's own share (the change from the rung above, in points).",
                  "", "| rung | " + " | ".join(f"{me} {md}: geo-mean real/twin, within 2x, gap closed"
                                               for me, md in methods) + " |",
                  "|---|" + "---|" * len(methods)]
        base_gap, prev_closed = {}, {}
        for r in names:
            cells = []
            for method, mode in methods:
                rat = [ratio(med[("real", method, mode)][k][m], med[(r, method, mode)][k][m]) for k in keys
                       if k in med[(r, method, mode)]]
                fin = [x for x in rat if np.isfinite(x) and x > 0]
                gm = float(np.exp(np.mean(np.log(fin)))) if fin else float("nan")
                within = sum(1 for x in rat if 0.5 <= x <= 2)
                gap = float(np.mean(np.abs(np.log(fin)))) if fin else float("nan")
                base_gap.setdefault((method, mode), gap)
                closed = 1 - gap / base_gap[(method, mode)] if base_gap[(method, mode)] > 0 else float("nan")
                step = closed - prev_closed.get((method, mode), 0.0)
                prev_closed[(method, mode)] = closed
                cells.append(f"{fmt_ratio(gm)}, {within}/{len(rat)}, "
                             + ("–" if np.isnan(closed) else f"{closed:+.0%} ({100 * step:+.0f})"))
            lines.append(f"| {r} | " + " | ".join(cells) + " |")
        lines.append("")
    for m, label, unit in MEASURES:
        lines += [f"## Median {label} ({unit}) per clip-object: real, and each rung's twin (real / twin)", "",
                  "| video | object | method | mode | real | " + " | ".join(names) + " |",
                  "|---|---|---|---|---|" + "---|" * len(names)]
        for (v, o) in keys:
            for method, mode in methods:
                rv = med[("real", method, mode)][(v, o)]
                cells = []
                for r in names:
                    tv = med[(r, method, mode)].get((v, o))
                    if tv is None:
                        cells.append("–")
                        continue
                    fails = f", {tv['failed']} failed" if tv["failed"] else ""
                    cells.append(f"{fmt(tv[m])} ({fmt_ratio(ratio(rv[m], tv[m]))}{fails})")
                fails = f", {rv['failed']} failed" if rv["failed"] else ""
                lines.append(f"| {v} | {o} | {method} | {mode} | {fmt(rv[m])}{fails} | " + " | ".join(cells) + " |")
        lines.append("")
    if side:
        lines += ["## Variants off the ladder", "",
                  "Each beside the real frames and the rung it changes; median ADD(-S) mm / median PRJ px "
                  "(real / variant).", ""]
        for name, meths, desc in side:
            base = desc.split(":", 1)[0].strip()
            own = base != "real"
            lines += [f"**{name}**: {desc}", "",
                      f"| video | object | method | mode | real | " + (f"{base} | " if own else "") + f"{name} |",
                      "|---|---|---|---|---|" + ("---|" if own else "") + "---|"]
            for mm in meths.split(","):
                method, mode = mm.split(":")
                sv = medians(read_rows(runs / name / f"{method}_{mode}" / "frames.csv"), frames)
                bv = med.get((base, method, mode)) or medians(
                    read_rows(runs / base / f"{method}_{mode}" / "frames.csv"), frames)
                rv = med.get(("real", method, mode)) or medians(
                    read_rows(runs / "real" / f"{method}_{mode}" / "frames.csv"), frames)
                for key in sorted(rv):
                    def cell(x):
                        return (f"{fmt(x['add'])} / {fmt(x['prj_px'])} "
                                f"({fmt_ratio(ratio(rv[key]['add'], x['add']))})") if x else "–"
                    lines.append(f"| {key[0]} | {key[1]} | {method} | {mode} | {fmt(rv[key]['add'])} / "
                                 f"{fmt(rv[key]['prj_px'])} | " + (f"{cell(bv.get(key))} | " if own else "")
                                 + f"{cell(sv.get(key))} |")
            lines.append("")
    text = "\n".join(lines) + "\n"
    out.write_text(text)
    return text


def colour_camera_clips(root: Path, refined: Path, videos: list[str], frames: list[int], out: Path) -> None:
    """The real clips with the GT audit's colour camera as their camera: every file a link to the real one but
    ``-meta.mat``, whose ``intrinsic_matrix`` is the refined ``K_colour`` (the roll, a few tenths of a degree, is
    left out); the GT poses stay the dataset's."""
    from scipy.io import loadmat, savemat
    for d in ("image_sets", "models"):
        link = out / d
        out.mkdir(parents=True, exist_ok=True)
        if not link.exists():
            link.symlink_to((root / d).resolve())
    for v in videos:
        src, dst = root / "data" / v, out / "data" / v
        dst.mkdir(parents=True, exist_ok=True)
        for f in frames:
            stem = f"{f:06d}"
            rec = _read_json(refined / v / f"{stem}-gt.json")
            if "K_colour" not in rec:
                raise ycb.DataError(f"{refined / v / (stem + '-gt.json')}: missing field 'K_colour'")
            for suffix in SUFFIXES:
                if suffix == "-meta.mat":
                    continue
                link = dst / f"{stem}{suffix}"
                if link.is_symlink() or link.exists():
                    link.unlink()
                link.symlink_to((src / f"{stem}{suffix}").resolve())
            meta = {k: val for k, val in loadmat(src / f"{stem}-meta.mat").items() if not k.startswith("__")}
            meta["intrinsic_matrix"] = np.asarray(rec["K_colour"], float)
            savemat(dst / f"{stem}-meta.mat", meta, do_compression=False)


COMPARE_HEADER = "## The same runs against the GT audit's refined GT"


def gt_compare(standard: Path, refined: Path, into: Path, frames: set[int] | None, note: str) -> str:
    """Append to (or replace in) the Markdown file ``into`` a section that puts, per clip-object, method and mode,
    the median errors against the dataset's GT (``standard``, the runs' own CSV) beside those against the refined
    GT (``refined``, the same rows re-scored by ``pixtrack rescore --gt-refined``)."""
    a, b = read_rows(standard), read_rows(refined)
    every = {int(r["frame"]) for r in a}
    frames = frames or every
    groups = sorted({(r["method"], r["mode"]) for r in a})
    lines = [COMPARE_HEADER, "", note, "",
             "| video | object | method | mode | median ADD(-S) mm: dataset GT → refined GT | median rot deg | "
             "median PRJ px | failed |", "|---|---|---|---|---|---|---|---|"]
    for method, mode in groups:
        ma = medians([r for r in a if (r["method"], r["mode"]) == (method, mode)], frames)
        mb = medians([r for r in b if (r["method"], r["mode"]) == (method, mode)], frames)
        for key in sorted(ma):
            x, y = ma[key], mb.get(key)
            if y is None:
                raise ycb.DataError(f"{refined}: no rows of {key[0]} {key[1]} {method} {mode}")
            cells = [f"{fmt(x[m])} → {fmt(y[m])}" for m, _, _ in MEASURES]
            lines.append(f"| {key[0]} | {key[1]} | {method} | {mode} | " + " | ".join(cells)
                         + f" | {x['failed']} → {y['failed']} |")
    section = "\n".join(lines) + "\n"
    text = into.read_text() if into.is_file() else ""
    if COMPARE_HEADER in text:
        text = text[:text.index(COMPARE_HEADER)].rstrip("\n") + "\n"
    into.write_text(text + ("\n" if text else "") + section)
    return section


def summarise_fit(fit: dict) -> dict[str, list[str]]:
    """What a rung's ``realism.json`` fitted: per video, one phrase per effect."""
    parts = {}
    for v, p in sorted(fit.items()):
        bits = []
        if "registration" in p:
            rg = p["registration"]
            bits.append(f"offset ({rg['offset_px'][0]:+.2f}, {rg['offset_px'][1]:+.2f}) px, scale "
                        f"{100 * rg['scale']:+.2f} %, roll {rg['roll_deg']:+.2f} deg")
        if "colour_lut_at" in p:
            lut = p["colour_lut_at"]
            bits.append("RGB LUT 64->" + "/".join(map(str, lut["64"])) + ", 128->" + "/".join(map(str, lut["128"])))
        if "blur_sigma_px" in p:
            bits.append(f"blur sigma {p['blur_sigma_px']:.2f} px (mean gradient twin/real "
                        f"{p['mean_gradient_twin_real'][0]:.1f}/{p['mean_gradient_twin_real'][1]:.1f})")
        if "noise_sigma" in p:
            bits.append(f"noise sigma {p['noise_sigma']:.1f} (noise twin/real {p['noise_twin_real'][0]:.2f}"
                        f"/{p['noise_twin_real'][1]:.2f})")
        if "surroundings" in p:
            bits.append(p["surroundings"])
        parts[v] = bits
    return parts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m render_scripts.realism", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    g = sub.add_parser("gt-twin", help="the twin rendered at the refined GT, with the dataset's GT as its GT")
    g.add_argument("--refined", required=True, type=Path, help="refined GT folder (gt_refine refine --out)")
    g.add_argument("--renderer", default="pyrender", choices=("pyrender", "mitsuba"),
                   help="twin.py's renderer: mitsuba path-traces the twin's lights (shadows, interreflection)")
    e = sub.add_parser("effects", help="a twin with the real frames' effects added (module doc)")
    e.add_argument("--twin", required=True, type=Path, help="the twin root to start from")
    e.add_argument("--registration", type=Path, help="refined GT folder whose refine.json gives the registration")
    e.add_argument("--registration-shift-only", action="store_true",
                   help="the registration as one image shift where the objects are (no scale, no roll)")
    e.add_argument("--colour", action="store_true", help="fit and apply the colour response")
    e.add_argument("--blur", action="store_true", help="fit and apply a Gaussian blur")
    e.add_argument("--noise", action="store_true", help="fit and add pixel noise (camera noise)")
    e.add_argument("--surroundings", action="store_true", help="the real background colour and depth")
    r = sub.add_parser("report", help="the realism ladder table from the runs of every rung")
    r.add_argument("--runs", required=True, type=Path, help="<runs>/<rung>/<method>_<mode>/frames.csv")
    r.add_argument("--rungs", required=True,
                   help="rung=description;... in ladder order, the first the ideal twin ('real' is implied)")
    r.add_argument("--methods", default="pixtrack:rgb,pixtrack:rgbd,icp:rgbd", help="method:mode,...")
    r.add_argument("--fitted", action="append", default=[], metavar="RUNG=ROOT",
                   help="a rung's twin root whose realism.json is summarised in the table (repeatable)")
    r.add_argument("--note", default="", help="the report's opening (title, commands)")
    r.add_argument("--side", action="append", default=[], metavar="NAME=METHOD:MODE,...=RUNG: DESCRIPTION",
                   help="a variant off the ladder, shown beside the real frames and RUNG (repeatable)")
    k = sub.add_parser("colour-camera", help="the real clips with the audit's colour camera as their camera")
    k.add_argument("--refined", required=True, type=Path, help="refined GT folder (gt_refine refine --out)")
    c = sub.add_parser("gt-compare", help="a section of medians against the dataset's and the refined GT")
    c.add_argument("--standard", required=True, type=Path, help="the runs' per-frame CSV (dataset GT)")
    c.add_argument("--refined", required=True, type=Path, help="the same rows re-scored against the refined GT")
    c.add_argument("--into", required=True, type=Path, help="Markdown file to append the section to (replaced)")
    c.add_argument("--note", default="", help="the section's first paragraph")
    c.add_argument("--frames", help="frames the medians take (default: every frame of the rows)")
    for p in (g, e, r, k):
        p.add_argument("--videos", required=True, help="videos, comma-separated")
        p.add_argument("--frames", required=True, help="'a:b' inclusive or 'a,b,c'")
        p.add_argument("--out", required=True, type=Path,
                       help="output twin root (report: the Markdown file)")
        p.add_argument("--ycb-root", help="YCB root (default: $YCB_ROOT, else ../shared/ycb)")
        p.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    try:
        if a.cmd == "gt-compare":
            gt_compare(a.standard, a.refined, a.into, set(parse_frames(a.frames)) if a.frames else None, a.note)
            return 0
        videos, frames = a.videos.split(","), parse_frames(a.frames)
        if a.cmd == "report":
            rungs = [tuple(x.split("=", 1)) for x in a.rungs.split(";") if x]
            methods = [tuple(x.split(":")) for x in a.methods.split(",")]
            fitted = {}
            for spec in a.fitted:
                rung, rootdir = spec.split("=", 1)
                fitted[rung] = summarise_fit(_read_json(Path(rootdir) / "realism.json"))
            side = [tuple(x.split("=", 2)) for x in a.side]
            report(a.runs, rungs, methods, set(frames), a.out, a.note.replace("\\n", "\n"), fitted, side)
        elif a.cmd == "colour-camera":
            colour_camera_clips(ycb.find_ycb_root(a.ycb_root), a.refined, videos, frames, a.out)
        elif a.cmd == "gt-twin":
            root = ycb.find_ycb_root(a.ycb_root)
            gt_twin(root, a.refined, videos, frames, a.out, a.quiet, a.renderer)
        else:
            root = ycb.find_ycb_root(a.ycb_root)
            effects(root, a.twin, a.out, videos, frames, a.registration, a.colour, a.blur, a.noise, a.surroundings,
                    a.quiet, a.registration_shift_only)
    except ycb.DataError as err:
        print(f"realism: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
