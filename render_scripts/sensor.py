"""Sensor model of the twins: what an Asus Xtion / Kinect-v1-class RGB-D camera does to perfect renders.

Depth (all seeded, applied to the exact z-depth in metres, 0 = no surface):

1. **Axial noise** ``z += N(0, sigma_z)`` with the model of Nguyen, Izadi & Lovell, "Modeling Kinect
   Sensor Noise for Improved 3D Reconstruction and Tracking" (3DIMPVT 2012), eq. for the axial
   noise of a Kinect v1: ``sigma_z(z, theta) = 0.0012 + 0.0019 (z - 0.4)^2 + 0.0001 / sqrt(z) *
   theta^2 / (pi/2 - theta)^2`` [m], theta = angle between the surface normal and the camera ray
   (the renderer's normals, or estimated from the depth map). It grows with z^2 (~1.9 mm at 1 m,
   ~6.9 mm at 2 m). Noise is drawn per 2x2 block and bilinearly upsampled (structured-light depth is correlated over a few
   pixels; ``noise_block``).
2. **Dropouts at depth edges**: pixels next to a jump of more than ``edge_jump_m`` (2 cm) in their
   3x3 neighbourhood are dropped with probability ``edge_drop_far`` (0.7) on the far side and
   ``edge_drop_near`` (0.15) on the near side (the projector/camera baseline leaves shadow bands
   behind occluding edges: Khoshelham & Elberink, Sensors 2012, sec. 2), and a **projector shadow
   band** 2-5 px wide (per row) on the far surface *left* of each occluding edge is dropped with
   probability 0.9 (the side and width seen on the real 0050/000629 depth); **grazing surfaces**
   (theta > ``grazing_deg`` = 78 deg) drop with probability 0.9; **random** dropouts 0.02 %;
   **range** outside [0.35, 4.0] m reads 0 (Xtion working range, with margin).
3. **Quantisation** to 0.1 mm: the YCB-Video PNG stores ``round(z * 10000)`` (uint16).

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
    noise_block: int = 2          # 1 = per-pixel noise, 2 = per 2x2 block, bilinear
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


def noisy_depth(depth: np.ndarray, K: np.ndarray, rng: np.random.Generator,
                model: SensorModel = SensorModel(), normals: np.ndarray | None = None) -> np.ndarray:
    """Apply the depth model above; returns float32 metres, already quantised to 0.1 mm."""
    from scipy import ndimage
    d = depth.astype(np.float32)
    valid = d > 0
    lo = ndimage.minimum_filter(np.where(valid, d, np.float32(np.inf)), size=3, mode="nearest")
    hi = ndimage.maximum_filter(np.where(valid, d, np.float32(-np.inf)), size=3, mode="nearest")
    edge = valid & ((hi - lo) > model.edge_jump_m)
    theta = np.minimum(incidence_angle(d, K, normals), np.float32(np.deg2rad(89.0)))
    if normals is None:
        theta[edge] = 0.0  # normals from depth are meaningless across a jump; the edge rule applies
    dz = np.maximum(d, 1e-3)
    sigma = (model.sigma0_m + model.sigma_quad_m * (dz - model.sigma_z0_m) ** 2
             + model.sigma_angle_m / np.sqrt(dz) * theta ** 2 / (np.pi / 2 - theta) ** 2)
    h, w = d.shape
    b = int(model.noise_block)
    if b not in (1, 2):
        raise ValueError(f"SensorModel.noise_block must be 1 or 2, got {b}")
    coarse = rng.standard_normal((h // b + 1, w // b + 1), dtype=np.float32)
    if b > 1:
        n = ndimage.zoom(coarse, b, order=1, mode="nearest", grid_mode=True)[:h, :w]
        # x2 linear interpolation at offsets 1/4, 3/4: per-axis variance 1/16 + 9/16 = 0.625, 2-D std 0.625
        n /= np.float32(0.625)
    else:
        n = coarse[:h, :w]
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
    return (np.round(out * 10000.0) / 10000.0).astype(np.float32)


def noisy_color(rgb: np.ndarray, rng: np.random.Generator, model: SensorModel = SensorModel()) -> np.ndarray:
    gain = 1.0 + rng.uniform(-model.color_gain, model.color_gain)
    out = rgb.astype(np.float32) * np.float32(gain) \
        + rng.standard_normal(rgb.shape, dtype=np.float32) * np.float32(model.color_sigma)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def depth_to_png16(depth_m: np.ndarray, factor: int = 10000) -> np.ndarray:
    """YCB-Video depth PNG values: uint16 round(z * factor), 0 = no measurement."""
    return np.clip(np.rint(depth_m.astype(np.float64) * factor), 0, 65535).astype(np.uint16)
