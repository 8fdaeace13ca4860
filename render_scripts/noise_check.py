"""How a twin's depth noise compares with the real sensor's, on the same frame.

    python -m render_scripts.noise_check --real ../shared/ycb/real/0050/000629-depth.png \\
        --twin work/twin_629 --video 0050 --frame 629 [--sensor '{"sigma_scale": 1}'] [--draws 3] [--json out.json]

The twin must hold that frame rendered with ``--clean-depth`` (``python -m render_scripts.twin --video 0050 --frames
629 --clean-depth --out DIR``). At each object's interior pixels (its twin label eroded by ``--erode`` px, off depth
steps and creases, where both depths are non-zero) the residual against the exact mesh depth is ``real − clean``
and ``twin − clean``. The real residual also holds the GT pose's and the mesh's errors, which are smooth over the
object, so both residuals are high-passed: minus their Gaussian-weighted local mean over the interior (sigma
``--highpass`` px). Reported per object: the robust std (1.4826 × MAD) of the high-passed residuals, their ratio
twin / real, and their lag-1 and lag-2 pixel autocorrelation along rows. Also the real depth's value step (its
quantisation). With ``--sensor`` the twin's noise is drawn afresh (``--draws`` times, averaged) on the clean depth
with that sensor model (JSON overrides of ``sensor.SensorModel``, normals from the depth) instead of read from the
twin's ``data/`` depth: this is how ``sensor.py``'s defaults were chosen.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from . import sensor
from .depth_floor import interior_mask, load_twin_frame, read_png


def highpass(r: np.ndarray, m: np.ndarray, sigma: float) -> np.ndarray:
    """``r`` minus its Gaussian-weighted mean over the pixels of ``m`` (normalised convolution)."""
    from scipy import ndimage
    w = ndimage.gaussian_filter(m.astype(np.float64), sigma)
    mu = ndimage.gaussian_filter(np.where(m, r, 0.0), sigma) / np.maximum(w, 1e-12)
    return r - mu


def robust_std(x: np.ndarray) -> float:
    return float(1.4826 * np.median(np.abs(x - np.median(x))))


def row_autocorr(h: np.ndarray, m: np.ndarray, lag: int) -> float:
    both = m[:, :-lag] & m[:, lag:]
    if both.sum() < 10:
        return float("nan")
    return float(np.corrcoef(h[:, :-lag][both], h[:, lag:][both])[0, 1])


def residual_stats(depth: np.ndarray, clean: np.ndarray, interior: np.ndarray, sigma: float) -> dict:
    """Fine-scale statistics of ``depth − clean`` over ``interior`` (metres in, mm out)."""
    m = interior & (depth > 0)
    h = highpass(depth - clean, m, sigma)
    return {"pixels": int(m.sum()), "std_mm": robust_std(h[m]) * 1e3,
            "lag1": row_autocorr(h, m, 1), "lag2": row_autocorr(h, m, 2),
            "offset_mm": float(np.median((depth - clean)[m]) * 1e3)}


def value_step_m(depth: np.ndarray) -> float:
    """The common step of the non-zero depth values (the PNG's quantisation as the sensor wrote it), metres."""
    v = np.unique(np.rint(depth[depth > 0] * 10000).astype(np.int64))
    if len(v) < 2:
        return float("nan")
    return float(np.gcd.reduce(np.diff(v))) / 10000


def compare(real: np.ndarray, twin_draws: list, clean: np.ndarray, label: np.ndarray, names: dict,
            sigma: float = 3.0, erode: int = 4, min_pixels: int = 500) -> list:
    """Per object (class index -> name in ``names``) with at least ``min_pixels`` real interior pixels: real and twin
    statistics (the twin's averaged over ``twin_draws``) and the std ratio twin / real."""
    rows = []
    for cls in sorted(int(c) for c in np.unique(label) if c):
        inner = interior_mask(label, cls, clean, erode=erode)
        if (inner & (real > 0)).sum() < min_pixels:
            continue
        r = residual_stats(real, clean, inner, sigma)
        ts = [residual_stats(d, clean, inner, sigma) for d in twin_draws]
        t = {k: float(np.mean([s[k] for s in ts])) for k in ("std_mm", "lag1", "lag2", "offset_mm")}
        t["pixels"] = int(np.mean([s["pixels"] for s in ts]))
        rows.append({"object": names.get(cls, str(cls)), "class": cls, "depth_m": float(np.median(clean[inner])),
                     "real": r, "twin": t, "ratio": t["std_mm"] / r["std_mm"]})
    return rows


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="python -m render_scripts.noise_check", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--real", required=True, help="real depth PNG (uint16, metres x 10000)")
    p.add_argument("--twin", required=True, help="twin root with data/ and clean_depth/ of the frame")
    p.add_argument("--video", required=True, help="video id, e.g. 0050")
    p.add_argument("--frame", type=int, required=True, help="frame number, e.g. 629")
    p.add_argument("--sensor", help="draw the twin noise afresh with these SensorModel overrides (JSON)")
    p.add_argument("--draws", type=int, default=3, help="fresh draws with --sensor (default 3)")
    p.add_argument("--highpass", type=float, default=3.0, help="high-pass Gaussian sigma in px (default 3)")
    p.add_argument("--erode", type=int, default=4, help="label erosion in px (default 4)")
    p.add_argument("--json", help="also write the rows to this JSON file")
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        f = load_twin_frame(Path(args.twin), args.video, args.frame)
        real = read_png(Path(args.real)).astype(np.float64) / 10000
        clean, label = f["clean"], f["label"]
        names = {i + 1: n for i, n in enumerate(f["classes"])}
        if real.shape != clean.shape:
            raise ValueError(f"{args.real}: {real.shape[1]}x{real.shape[0]} px, the twin frame is "
                             f"{clean.shape[1]}x{clean.shape[0]}")
        if args.sensor is not None:
            model = sensor.SensorModel.with_overrides(args.sensor)
            draws = [sensor.noisy_depth(clean.astype(np.float32), f["K"], np.random.default_rng(k), model)
                     .astype(np.float64) for k in range(args.draws)]
        else:
            draws = [f["noisy"]]
    except (FileNotFoundError, ValueError) as e:
        print(f"noise_check: {e}", file=sys.stderr)
        return 2
    rows = compare(real, draws, clean, label, names, args.highpass, args.erode)
    if not rows:
        print("noise_check: no object has enough interior pixels with real depth", file=sys.stderr)
        return 2
    src = f"--sensor {args.sensor} ({args.draws} draws)" if args.sensor is not None else "twin data/ depth"
    print(f"real {args.real} vs {src}; high-pass {args.highpass} px, erode {args.erode} px")
    print("object                 depth m  pixels  real std mm  twin std mm  twin/real  lag1 real/twin  lag2 real/twin")
    for r in rows:
        print(f"{r['object']:22s} {r['depth_m']:7.3f} {r['real']['pixels']:7d} {r['real']['std_mm']:12.2f} "
              f"{r['twin']['std_mm']:12.2f} {r['ratio']:10.2f}     {r['real']['lag1']:.2f} / {r['twin']['lag1']:.2f}"
              f"     {r['real']['lag2']:.2f} / {r['twin']['lag2']:.2f}")
    ratios = [r["ratio"] for r in rows]
    print(f"median twin/real std ratio {np.median(ratios):.2f}; real depth value step "
          f"{value_step_m(real) * 1e3:.1f} mm, twin {value_step_m(draws[0]) * 1e3:.1f} mm")
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "median_ratio": float(np.median(ratios)),
                                               "real_step_m": value_step_m(real),
                                               "twin_step_m": value_step_m(draws[0])}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
