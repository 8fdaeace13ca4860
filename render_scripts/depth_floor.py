"""What sensor depth alone can say about an object's rotation: the noise floor of a twin frame.

For one object in one twin frame rendered with ``--clean-depth``, the sensor noise is ``n = D_twin − D_clean`` at
the object's interior pixels (label, 3 px eroded, no depth step or crease). The depth residual of the tracker, linearised at
the ground truth with the exact surface (clean depth and its gradient) and a fixed pixel association, is
``r = n + J ξ`` with ``J = ∇D·∂π/∂ξ − ∂z/∂ξ`` (left perturbation, ξ = (t, ω), camera frame), so the least-squares
rotation that the depth of this frame pulls toward is ``−(JᵀJ)⁻¹Jᵀn``. It reports it twice: rotation only
(translation held at the GT: rotations about axes through the camera centre, of which only the one about the
viewing ray also passes through the object), and with all six degrees of freedom free (``full_*``: the rotation
error itself, about and across the viewing ray, and the translation that comes with it). It reports the rotation
in camera axes and about the viewing ray, the same for ``--draws`` fresh draws of
``sensor.noisy_depth`` on the clean depth (normals estimated from it) as an rms per axis, and what independent
per-pixel noise of the same spread would give. Used in ``results/basin_notes.md`` ("What the RGB-D twin misses are
made of"): the rotation about the viewing ray is the one depth barely constrains.

    python -m render_scripts.depth_floor --twin work/twin_clean --video 0050 --frame 300 \\
        --object 003_cracker_box [--draws 12]
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from . import sensor


def read_png(path: Path) -> np.ndarray:
    from PIL import Image
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    return np.asarray(Image.open(path))


def interior_mask(label: np.ndarray, cls: int, clean: np.ndarray, erode: int = 3,
                  max_kink_m: float = 3e-4) -> np.ndarray:
    """Pixels of class ``cls`` at least ``erode`` px inside its label, with depth, off depth steps (gradient
    < 1 cm/px) and off creases (second difference < ``max_kink_m`` along both axes: at a box edge the central
    difference mixes two faces and its gradient belongs to neither)."""
    from scipy import ndimage
    gy, gx = np.gradient(clean)
    m = (label == cls) & (clean > 0)
    if erode > 0:
        m &= ndimage.binary_erosion(label == cls, iterations=erode)
    kx = np.zeros_like(clean)
    ky = np.zeros_like(clean)
    kx[:, 1:-1] = np.abs(clean[:, 2:] - 2 * clean[:, 1:-1] + clean[:, :-2])
    ky[1:-1, :] = np.abs(clean[2:, :] - 2 * clean[1:-1, :] + clean[:-2, :])
    m &= (kx < max_kink_m) & (ky < max_kink_m)
    return m & (np.abs(gx) < 0.01) & (np.abs(gy) < 0.01)


def pose_jacobian(clean: np.ndarray, K: np.ndarray, ys: np.ndarray, xs: np.ndarray) -> tuple:
    """Rows ``∂r/∂ξ`` (N×6, ξ = (t, ω), left perturbation) of the linearised depth residual, and the 3-D points."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    gy, gx = np.gradient(clean)
    z = clean[ys, xs]
    X, Y = (xs - cx) / fx * z, (ys - cy) / fy * z
    n = len(z)
    zeros = np.zeros(n)
    dudp = np.stack([fx / z, zeros, -fx * X / z ** 2], 1)
    dvdp = np.stack([zeros, fy / z, -fy * Y / z ** 2], 1)
    g = gx[ys, xs][:, None] * dudp + gy[ys, xs][:, None] * dvdp - np.stack([zeros, zeros, np.ones(n)], 1)
    P = np.stack([X, Y, z], 1)
    # ∂p/∂t = I; ∂p/∂ω = −[p]×, so g·(−[p]× ω) = (p × g)·ω
    return np.concatenate([g, np.cross(P, g)], 1), P


def pull(J: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """Least-squares step ``−(JᵀJ)⁻¹Jᵀn`` that the depth noise alone pulls toward (the unknowns of ``J``'s columns:
    ``J[:, 3:]`` for rotation only, radians, camera axes; all of ``J`` for ξ = (t, ω))."""
    return -np.linalg.solve(J.T @ J, J.T @ noise)


def floor(clean: np.ndarray, noisy: np.ndarray, label: np.ndarray, cls: int, K: np.ndarray,
          draws: int = 12, seed: int = 100) -> dict:
    m0 = interior_mask(label, cls, clean)
    ys, xs = np.nonzero(m0 & (noisy > 0))
    if len(ys) < 10:
        raise ValueError(f"class {cls}: only {len(ys)} interior pixels with depth")
    J6, P = pose_jacobian(clean, K, ys, xs)
    Jr = J6[:, 3:]
    ray = P.mean(0) / np.linalg.norm(P.mean(0))
    noise = (noisy - clean)[ys, xs]
    w = np.degrees(pull(Jr, noise))
    out = {"pixels": int(len(ys)), "noise_std_mm": float(noise.std() * 1e3),
           "frame_rotation_deg": w.tolist(), "frame_about_ray_deg": float(w @ ray)}
    sig = noise.std()
    cov = np.linalg.inv(Jr.T @ Jr) * sig ** 2
    out["iid_std_deg"] = np.degrees(np.sqrt(np.diag(cov))).tolist()
    out["iid_about_ray_deg"] = float(np.degrees(np.sqrt(ray @ cov @ ray)))
    # all six degrees of freedom: the rotation part of ξ is the rotation error itself (R_est R_gtᵀ = exp(ω)),
    # whatever the centre; the translation takes up the rest
    xi = pull(J6, noise)
    w6 = np.degrees(xi[3:])
    out["full_rotation_deg"] = w6.tolist()
    out["full_about_ray_deg"] = float(w6 @ ray)
    out["full_across_ray_deg"] = float(np.linalg.norm(w6 - (w6 @ ray) * ray))
    out["full_translation_mm"] = (xi[:3] * 1e3).tolist()
    if draws > 0:
        ws, about, full_about, full_across = [], [], [], []
        for k in range(draws):
            d = sensor.noisy_depth(clean.astype(np.float32), K, np.random.default_rng(seed + k)).astype(float)
            mk = m0 & (d > 0)
            yk, xk = np.nonzero(mk)
            Jk, _ = pose_jacobian(clean, K, yk, xk)
            nk = (d - clean)[yk, xk]
            wk = np.degrees(pull(Jk[:, 3:], nk))
            ws.append(wk)
            about.append(wk @ ray)
            fk = np.degrees(pull(Jk, nk)[3:])
            full_about.append(fk @ ray)
            full_across.append(np.linalg.norm(fk - (fk @ ray) * ray))
        out["draws"] = draws
        out["draws_rms_deg"] = np.sqrt((np.array(ws) ** 2).mean(0)).tolist()
        out["draws_about_ray_rms_deg"] = float(np.sqrt(np.mean(np.square(about))))
        out["draws_full_about_ray_rms_deg"] = float(np.sqrt(np.mean(np.square(full_about))))
        out["draws_full_across_ray_rms_deg"] = float(np.sqrt(np.mean(np.square(full_across))))
    return out


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--twin", required=True, help="twin root rendered with --clean-depth")
    p.add_argument("--video", required=True)
    p.add_argument("--frame", type=int, required=True)
    p.add_argument("--object", required=True, help="object name, as in image_sets/classes.txt")
    p.add_argument("--draws", type=int, default=12, help="fresh sensor-noise draws on the clean depth (0 = none)")
    p.add_argument("--seed", type=int, default=100, help="seed of the first fresh draw")
    return p.parse_args(argv)


def load_twin_frame(root: Path, video: str, frame: int) -> dict:
    """One twin frame rendered with ``--clean-depth``: ``clean`` and ``noisy`` depth (metres), ``label``, ``K`` and
    ``classes`` (names, class index = position + 1). Raises FileNotFoundError naming the missing file."""
    import scipy.io
    stem = f"{frame:06d}"
    classes_path = root / "image_sets" / "classes.txt"
    if not classes_path.is_file():
        raise FileNotFoundError(f"{classes_path}: no such file")
    data = root / "data" / video
    meta = data / f"{stem}-meta.mat"
    if not meta.is_file():
        raise FileNotFoundError(f"{meta}: no such file")
    return {"classes": [c.strip() for c in classes_path.read_text().splitlines() if c.strip()],
            "clean": read_png(root / "clean_depth" / video / f"{stem}-depth.png").astype(float) / 1e4,
            "noisy": read_png(data / f"{stem}-depth.png").astype(float) / 1e4,
            "label": read_png(data / f"{stem}-label.png"),
            "K": scipy.io.loadmat(str(meta))["intrinsic_matrix"]}


def main(argv=None) -> int:
    a = parse_args(argv)
    try:
        f = load_twin_frame(Path(a.twin), a.video, a.frame)
        if a.object not in f["classes"]:
            raise ValueError(f"{Path(a.twin) / 'image_sets' / 'classes.txt'}: no class {a.object!r}")
        cls = f["classes"].index(a.object) + 1
        out = floor(f["clean"], f["noisy"], f["label"], cls, f["K"], a.draws, a.seed)
    except (FileNotFoundError, ValueError) as e:
        print(f"depth_floor: {e}", file=sys.stderr)
        return 2
    print(json.dumps(dict(video=a.video, frame=a.frame, object=a.object, **out), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
