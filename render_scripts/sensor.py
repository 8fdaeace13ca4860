"""Sensor model of the twins: what an Asus Xtion / Kinect-v1-class RGB-D camera does to perfect renders.

Depth (all seeded, applied to the exact z-depth in metres, 0 = no surface):

1. **Axial noise** ``z += N(0, sigma_z)`` with the model of Nguyen, Izadi & Lovell, "Modeling Kinect
   Sensor Noise for Improved 3D Reconstruction and Tracking" (3DIMPVT 2012), eq. for the axial
   noise of a Kinect v1: ``sigma_z(z, theta) = 0.0012 + 0.0019 (z - 0.4)^2 + 0.0001 / sqrt(z) *
   theta^2 / (pi/2 - theta)^2`` [m], theta = angle between the surface normal and the camera ray
   (the renderer's normals, or estimated from the depth map), times ``sigma_scale``. It grows with
   z^2. Noise is drawn per ``noise_block`` x ``noise_block`` block and bilinearly upsampled
   (structured-light depth is correlated over a few pixels).
2. **Dropouts at depth edges**: pixels next to a jump of more than ``edge_jump_m`` (2 cm) in their
   3x3 neighbourhood are dropped with probability ``edge_drop_far`` (0.7) on the far side and
   ``edge_drop_near`` (0.15) on the near side (the projector/camera baseline leaves shadow bands
   behind occluding edges: Khoshelham & Elberink, Sensors 2012, sec. 2), and a **projector shadow
   band** 2-5 px wide (per row) on the far surface *left* of each occluding edge is dropped with
   probability 0.9 (the side and width seen on the real 0050/000629 depth); **grazing surfaces**
   (theta > ``grazing_deg`` = 78 deg) drop with probability 0.9; **random** dropouts 0.02 %;
   **range** outside [0.35, 4.0] m reads 0 (Xtion working range, with margin).
3. **Quantisation** to ``quant_m`` (1 mm): the real YCB-Video depth holds whole millimetres (every
   value of 0050/000629 is a multiple of 10 in the PNG's ``round(z * 10000)`` encoding).

**Calibrated on the real 0050/000629 depth** (``python -m render_scripts.noise_check``; 15 Dec): on the
interiors of the four objects with depth there (0.79-0.94 m), the real depth minus the exact mesh depth at
the GT pose, high-passed (Gaussian sigma 3 px) to drop the pose error, has a robust std of 0.60-1.02 mm
and a lag-1 / lag-2 pixel autocorrelation of 0.68-0.90 / 0.31-0.65. Nguyen's model as published, per
2x2 block, gave 1.39-1.86 mm (1.7-2.4x the real, median 2.19x) and 0.67-0.69 / 0.11-0.14. ``sigma_scale =
0.5`` with ``noise_block = 3`` and ``quant_m = 1 mm`` gives 0.63-0.84 mm (0.77-1.14x, median 0.99x) and
0.64-0.71 / 0.30-0.33 (the rendered twin of that frame). The real residual also holds
the mesh's and the GT's own errors, so the real sensor is at most this noisy. (Before 15 Dec the
twins used Nguyen's model unscaled, per 2x2 block, quantised to 0.1 mm.)

The numbers of 2. are our choices, tuned by eye to look like YCB-Video frames, not measured.
Colour: a per-frame gain U(0.97, 1.03) and additive Gaussian noise (sigma 2 levels of 255).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass
class SensorModel:
    sigma0_m: float = 0.0012
    sigma_quad_m: float = 0.0019
    sigma_z0_m: float = 0.4
    sigma_angle_m: float = 0.0001
    sigma_scale: float = 0.5      # on Nguyen's sigma_z; 0.5 calibrated on the real 0050/000629 depth
    noise_block: int = 3          # 1 = per-pixel noise, b = per bxb block, bilinear
    edge_jump_m: float = 0.02
    edge_drop_far: float = 0.7
    edge_drop_near: float = 0.15
    grazing_deg: float = 78.0
    grazing_drop: float = 0.9
    random_drop: float = 0.0002
    shadow_min_px: int = 2
    shadow_max_px: int = 5
    shadow_drop: float = 0.9
    z_min_m: float = 0.35
    z_max_m: float = 4.0
    quant_m: float = 0.001        # real YCB-Video depth is whole millimetres
    color_sigma: float = 2.0
    color_gain: float = 0.03

    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def with_overrides(cls, text: str | None) -> "SensorModel":
        """The default model with the fields of the JSON object ``text`` replaced (``None``/empty: defaults).

        Raises ``ValueError`` naming the offending field for unknown fields or non-numeric values.
        """
        import json
        if not text:
            return cls()
        try:
            over = json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"--sensor: not JSON ({e})") from None
        if not isinstance(over, dict):
            raise ValueError("--sensor: expected a JSON object of SensorModel fields")
        base = cls()
        known = base.as_dict()
        for key, value in over.items():
            if key not in known:
                raise ValueError(f"--sensor: unknown field {key!r} (fields: {', '.join(known)})")
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"--sensor: field {key!r} must be a number, got {value!r}")
            if isinstance(known[key], int) and not float(value).is_integer():
                raise ValueError(f"--sensor: field {key!r} must be an integer, got {value!r}")
            setattr(base, key, type(known[key])(value))
        return base


_RAYS: dict = {}


def _unit_rays(K: np.ndarray, h: int, w: int) -> np.ndarray:
    key = (h, w, *np.asarray(K, float).ravel()[[0, 2, 4, 5]])
    if key not in _RAYS:
        _RAYS.clear()
        _RAYS[key] = _compute_unit_rays(K, h, w)
    return _RAYS[key]


def _compute_unit_rays(K: np.ndarray, h: int, w: int) -> np.ndarray:
    u = (np.arange(w, dtype=np.float32) - K[0, 2]) / K[0, 0]
    v = (np.arange(h, dtype=np.float32) - K[1, 2]) / K[1, 1]
    ray = np.stack([np.broadcast_to(u[None, :], (h, w)), np.broadcast_to(v[:, None], (h, w)),
                    np.ones((h, w), np.float32)], -1)
    return (ray / np.linalg.norm(ray, axis=-1, keepdims=True)).astype(np.float32)


def incidence_angle(depth: np.ndarray, K: np.ndarray, normals: np.ndarray | None = None) -> np.ndarray:
    """Angle (rad) between the surface normal and the camera ray.

    ``normals``: camera-frame unit normals from the renderer; without them they are estimated from
    the depth map (cross product of the back-projected points' image gradients).
    """
    h, w = depth.shape
    ray = _unit_rays(K, h, w)
    if normals is None:
        X = depth * ray[..., 0] / ray[..., 2]
        Y = depth * ray[..., 1] / ray[..., 2]
        gx = np.stack([np.gradient(c, axis=1) for c in (X, Y, depth)], -1)
        gy = np.stack([np.gradient(c, axis=0) for c in (X, Y, depth)], -1)
        normals = np.cross(gx, gy)
        normals /= np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), 1e-12)
    c = np.abs(normals[..., 0] * ray[..., 0] + normals[..., 1] * ray[..., 1] + normals[..., 2] * ray[..., 2])
    return np.arccos(np.minimum(c, np.float32(1.0)))


def _shadow_band(d, valid, rng, model) -> np.ndarray:
    """Projector shadow: the band of the far surface just left of each occluding edge.

    Starts at pixels whose right neighbour is nearer by more than ``edge_jump_m`` and runs
    ``shadow_min_px``..``shadow_max_px`` pixels to the left (width random per row), dropped with
    probability ``shadow_drop``. (On the real 0050/000629 depth the missing bands sit left of the
    occluders: the Xtion's projector is to the left of its depth camera.)
    """
    h, w = d.shape
    out = np.zeros((h, w), bool)
    if model.shadow_max_px <= 0:
        return out
    right = np.zeros_like(d)
    right[:, :-1] = d[:, 1:]
    start = valid & (right > 0) & (d - right > model.edge_jump_m)
    if not start.any():
        return out
    near = np.where(start, right, np.float32(0.0))
    widths = rng.integers(model.shadow_min_px, model.shadow_max_px + 1, size=(h, 1))
    band = np.zeros((h, w), bool)
    near_at = np.zeros((h, w), np.float32)
    for k in range(model.shadow_max_px):
        m = np.zeros((h, w), bool)
        m[:, :w - k] = start[:, k:] & (k < widths)
        nz = np.zeros((h, w), np.float32)
        nz[:, :w - k] = near[:, k:]
        band |= m
        near_at = np.maximum(near_at, np.where(m, nz, np.float32(0.0)))
    band &= valid & (d > near_at + model.edge_jump_m)
    return band & (rng.random((h, w), dtype=np.float32) < model.shadow_drop)


def correlated_noise(rng: np.random.Generator, h: int, w: int, block: int) -> np.ndarray:
    """Unit-variance (on average over the image) Gaussian noise correlated over ``block`` px: one draw per block,
    bilinearly upsampled (``block`` = 1: independent per pixel)."""
    from scipy import ndimage
    if block < 1:
        raise ValueError(f"SensorModel.noise_block must be >= 1, got {block}")
    coarse = rng.standard_normal((h // block + 1, w // block + 1), dtype=np.float32)
    if block == 1:
        return coarse[:h, :w]
    n = ndimage.zoom(coarse, block, order=1, mode="nearest", grid_mode=True)[:h, :w]
    # output pixel k of a block sits at fraction f_k = frac((k + 0.5) / b - 0.5) between two coarse samples, with
    # per-axis variance (1 - f)^2 + f^2; the 2-D variance is the product, its mean over the block the square of
    # the per-axis mean (b = 2: 0.625, as before)
    f = np.mod((np.arange(block) + 0.5) / block - 0.5, 1.0)
    return n / np.float32(np.mean((1 - f) ** 2 + f ** 2))


def quantise(depth_m: np.ndarray, step_m: float) -> np.ndarray:
    """Round to multiples of ``step_m`` (0 stays 0); float32 metres."""
    if step_m <= 0:
        raise ValueError(f"SensorModel.quant_m must be positive, got {step_m}")
    return (np.round(depth_m.astype(np.float64) / step_m) * step_m).astype(np.float32)


def axial_sigma(model: SensorModel, z: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """The model's axial noise sigma_z (m) at z-depth ``z`` (m) and incidence angle ``theta`` (rad, < pi/2)."""
    dz = np.maximum(z, 1e-3)
    return model.sigma_scale * (model.sigma0_m + model.sigma_quad_m * (dz - model.sigma_z0_m) ** 2
                                + model.sigma_angle_m / np.sqrt(dz) * theta ** 2 / (np.pi / 2 - theta) ** 2)


def noisy_depth(depth: np.ndarray, K: np.ndarray, rng: np.random.Generator,
                model: SensorModel = SensorModel(), normals: np.ndarray | None = None) -> np.ndarray:
    """Apply the depth model above; returns float32 metres, quantised to ``model.quant_m``."""
    from scipy import ndimage
    d = depth.astype(np.float32)
    valid = d > 0
    lo = ndimage.minimum_filter(np.where(valid, d, np.float32(np.inf)), size=3, mode="nearest")
    hi = ndimage.maximum_filter(np.where(valid, d, np.float32(-np.inf)), size=3, mode="nearest")
    edge = valid & ((hi - lo) > model.edge_jump_m)
    theta = np.minimum(incidence_angle(d, K, normals), np.float32(np.deg2rad(89.0)))
    if normals is None:
        theta[edge] = 0.0  # normals from depth are meaningless across a jump; the edge rule applies
    sigma = axial_sigma(model, d, theta)
    h, w = d.shape
    n = correlated_noise(rng, h, w, int(model.noise_block))
    out = d + sigma.astype(np.float32) * n
    with np.errstate(invalid="ignore"):
        far_side = edge & (d > lo + 0.5 * (hi - lo))
    r = rng.random((h, w), dtype=np.float32)
    drop = (far_side & (r < model.edge_drop_far)) | (edge & ~far_side & (r < model.edge_drop_near))
    r2 = rng.random((h, w), dtype=np.float32)
    drop |= _shadow_band(d, valid, rng, model)
    drop |= valid & (theta > np.deg2rad(model.grazing_deg)) & (r2 < model.grazing_drop)
    drop |= r2 > 1.0 - model.random_drop
    drop |= (out < model.z_min_m) | (out > model.z_max_m)
    out = np.where(valid & ~drop, out, np.float32(0.0))
    return quantise(out, model.quant_m)


def noisy_color(rgb: np.ndarray, rng: np.random.Generator, model: SensorModel = SensorModel()) -> np.ndarray:
    gain = 1.0 + rng.uniform(-model.color_gain, model.color_gain)
    out = rgb.astype(np.float32) * np.float32(gain) \
        + rng.standard_normal(rgb.shape, dtype=np.float32) * np.float32(model.color_sigma)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def depth_to_png16(depth_m: np.ndarray, factor: int = 10000) -> np.ndarray:
    """YCB-Video depth PNG values: uint16 round(z * factor), 0 = no measurement."""
    return np.clip(np.rint(depth_m.astype(np.float64) * factor), 0, 65535).astype(np.uint16)
