"""PnP-RANSAC baseline over keyframes (RGB): SIFT keypoints of the frame against the object's training views.

Keyframes are a views folder as ``render_scripts.views`` writes it (``transforms.json`` with each frame's ``K`` and
``T_cam_obj``, ``rgb/``, ``mask/``, z-depth ``depth/*.exr``). Once per object, SIFT keypoints are detected inside
each keyframe's (eroded) mask and lifted to 3D object points through its depth and pose. Per frame, from the
previous estimate ``T_prev``:
1. the ``keyframes`` keyframes whose viewing direction (camera centre seen from the object) is nearest to
   ``T_prev``'s are searched (SIFT is invariant to in-plane rotation and scale, so direction is what matters);
2. the frame's SIFT keypoints inside the object's footprint at ``T_prev`` (grown by ``roi_margin_px``) are matched
   to each with Lowe's ratio test, giving 2D-3D correspondences;
3. ``cv2.solvePnPRansac`` (AP3P minimal solver, no initial guess: the classical method), then
   ``cv2.solvePnPRefineLM`` on the inliers, re-selected among all matches at the refined pose (``refine_rounds``).
Too few matches or inliers, or a solution that jumps more than ``max_jump_m`` / ``max_jump_deg`` from ``T_prev``
(a wrong consensus on repeated texture), keeps ``T_prev`` (``info["status"] == "hold"``, with ``info["reason"]``);
the harness scores that frame as failed with the reason.
"""
from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .geometry import backproject, camera_centre_obj, pose_error, pose_from_rvec, projected_mask


@dataclass
class PnpConfig:
    """PnP settings (units in the names)."""

    #: Keyframes searched per frame (nearest viewing directions to the previous pose).
    keyframes: int = 3
    #: Lowe's ratio test threshold.
    ratio: float = 0.8
    #: RANSAC inlier threshold, pixels; iterations; confidence.
    ransac_px: float = 2.0
    ransac_iterations: int = 500
    ransac_confidence: float = 0.999
    #: Minimal solver inside RANSAC: sqpnp, ap3p, epnp or iterative (OpenCV's SOLVEPNP_* flags).
    ransac_solver: str = "ap3p"
    #: LM refinements on the inliers, each re-selecting the inliers among all matches at the refined pose.
    refine_rounds: int = 3
    #: Fewest RANSAC inliers to accept the pose.
    min_inliers: int = 12
    #: A solution farther than this from the previous pose is rejected as a wrong RANSAC consensus (repeated
    #: texture, planar faces) and the previous pose is kept: metres, degrees.
    max_jump_m: float = 0.05
    max_jump_deg: float = 20.0
    #: Growth of the previous pose's projected footprint where query keypoints are taken, pixels.
    roi_margin_px: int = 30
    #: Keyframe mask erosion before detection, pixels (keypoints on the silhouette see the black background).
    mask_erode_px: int = 2
    #: SIFT contrast threshold (OpenCV default 0.04; lower finds more keypoints on small crops).
    contrast_threshold: float = 0.02
    #: Keyframes are upsampled by this factor before detection (256² training views carry few keypoints at
    #: their own scale); keypoint positions are mapped back before lifting to 3D.
    keyframe_upscale: float = 2.0

    @classmethod
    def from_dict(cls, d: dict | None) -> "PnpConfig":
        d = dict(d or {})
        known = set(cls.__dataclass_fields__)
        bad = sorted(set(d) - known)
        if bad:
            raise ValueError(f"pnp config: unknown field(s) {bad} (known: {sorted(known)})")
        return cls(**d)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Keyframe:
    """One training view's keypoints: descriptors (N x 128) and their object points (N x 3, frame Y)."""

    T_cam_obj: np.ndarray
    direction: np.ndarray
    descriptors: np.ndarray
    points_obj: np.ndarray


def read_exr_z(path: Path) -> np.ndarray:
    """Channel ``Z`` of a float32 EXR (metres)."""
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        ch = f.channels()
        if "Z" not in ch:
            raise ValueError(f"{path}: no channel 'Z' (has {sorted(ch)})")
        return np.array(ch["Z"].pixels, dtype=np.float32)


def load_keyframes(views_dir: Path, sift, erode_px: int, upscale: float = 1.0) -> list[Keyframe]:
    """SIFT keypoints with 3D points of every view in ``views_dir`` (raises ValueError naming the file/field)."""
    import cv2

    views_dir = Path(views_dir)
    meta_path = views_dir / "transforms.json"
    if not meta_path.is_file():
        raise ValueError(f"{meta_path}: not found (render views with `make views OBJ=<object>`)")
    meta = json.loads(meta_path.read_text())
    if meta.get("model_frame") != "Y":
        raise ValueError(f"{meta_path}: model_frame must be \"Y\", found {meta.get('model_frame')!r}")
    out = []
    for i, f in enumerate(meta.get("frames", [])):
        for key in ("file_path", "K", "T_cam_obj", "mask_file_path", "depth_file_path"):
            if key not in f:
                raise ValueError(f"{meta_path}: frames[{i}].{key} missing")
        K = np.array(f["K"], float)
        T = np.array(f["T_cam_obj"], float)
        gray = cv2.imread(str(views_dir / f["file_path"]), cv2.IMREAD_GRAYSCALE)
        mask = cv2.imread(str(views_dir / f["mask_file_path"]), cv2.IMREAD_GRAYSCALE)
        if gray is None or mask is None:
            raise ValueError(f"{views_dir}: frames[{i}]: cannot read {f['file_path']} or {f['mask_file_path']}")
        depth = read_exr_z(views_dir / f["depth_file_path"])
        if erode_px > 0:
            k = 2 * erode_px + 1
            mask = cv2.erode(mask, np.ones((k, k), np.uint8))
        if upscale != 1.0:
            size = (round(gray.shape[1] * upscale), round(gray.shape[0] * upscale))
            big, big_mask = cv2.resize(gray, size, interpolation=cv2.INTER_CUBIC), cv2.resize(mask, size)
        else:
            big, big_mask = gray, mask
        kps, desc = sift.detectAndCompute(big, (big_mask > 127).astype(np.uint8))
        if desc is None or not kps:
            continue
        # pixel centres at integers: x_small = (x_big + 0.5) / s − 0.5
        uv = (np.array([k.pt for k in kps]) + 0.5) / upscale - 0.5
        ui = np.clip(np.round(uv[:, 0]).astype(int), 0, gray.shape[1] - 1)
        vi = np.clip(np.round(uv[:, 1]).astype(int), 0, gray.shape[0] - 1)
        z = depth[vi, ui].astype(float)
        ok = z > 0
        p_cam = backproject(K, uv[ok, 0], uv[ok, 1], z[ok])
        R, t = T[:3, :3], T[:3, 3]
        p_obj = (p_cam - t) @ R  # Rᵀ (p − t), row-wise
        c = camera_centre_obj(T)
        out.append(Keyframe(T, c / np.linalg.norm(c), desc[ok].astype(np.float32), p_obj))
    if not out:
        raise ValueError(f"{meta_path}: no keyframe with keypoints")
    return out


class PnpTracker:
    """PnP-RANSAC of one object against its keyframes."""

    def __init__(self, views_dir: Path, points_obj: np.ndarray, cfg: PnpConfig | None = None):
        import cv2

        self.cv2 = cv2
        self.cfg = cfg or PnpConfig()
        self.sift = cv2.SIFT_create(contrastThreshold=self.cfg.contrast_threshold)
        self.matcher = cv2.BFMatcher(cv2.NORM_L2)
        self.keyframes = load_keyframes(Path(views_dir), self.sift, self.cfg.mask_erode_px,
                                        self.cfg.keyframe_upscale)
        self.directions = np.stack([k.direction for k in self.keyframes])
        self.points = np.asarray(points_obj, float)
        solvers = {"sqpnp": cv2.SOLVEPNP_SQPNP, "ap3p": cv2.SOLVEPNP_AP3P, "epnp": cv2.SOLVEPNP_EPNP,
                   "iterative": cv2.SOLVEPNP_ITERATIVE}
        if self.cfg.ransac_solver not in solvers:
            raise ValueError(f"pnp config: ransac_solver {self.cfg.ransac_solver!r} not in {sorted(solvers)}")
        self.solver = solvers[self.cfg.ransac_solver]

    def nearest(self, T_prev: np.ndarray) -> list[int]:
        """Indices of the keyframes nearest in viewing direction to ``T_prev``."""
        c = camera_centre_obj(T_prev)
        cos = self.directions @ (c / np.linalg.norm(c))
        return list(np.argsort(-cos)[: self.cfg.keyframes])

    def step(self, rgb: np.ndarray, K: np.ndarray, T_prev: np.ndarray) -> tuple[np.ndarray, dict]:
        """The pose in this frame (4x4) and a report."""
        cv2, cfg = self.cv2, self.cfg
        t0 = time.perf_counter()
        gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        h, w = gray.shape
        roi = projected_mask(K, T_prev, self.points, w, h, cfg.roi_margin_px).astype(np.uint8)
        ys, xs = np.nonzero(roi)
        if len(xs) == 0:
            return T_prev.copy(), {"query_keypoints": 0, "status": "hold", "reason": "object outside the image"}
        # detect in the footprint's box only (SIFT builds its pyramid over the whole image it is given)
        x0, y0 = max(xs.min() - 16, 0), max(ys.min() - 16, 0)
        x1, y1 = min(xs.max() + 17, w), min(ys.max() + 17, h)
        kps, desc = self.sift.detectAndCompute(gray[y0:y1, x0:x1], roi[y0:y1, x0:x1])
        info = {"query_keypoints": len(kps) if kps else 0}
        if desc is None or len(kps) < cfg.min_inliers:
            info.update(status="hold", reason="too few query keypoints")
            return T_prev.copy(), info
        uv_q = np.array([k.pt for k in kps]) + np.array([x0, y0])
        img_pts, obj_pts = [], []
        for i in self.nearest(T_prev):
            kf = self.keyframes[i]
            if len(kf.descriptors) < 2:
                continue
            for pair in self.matcher.knnMatch(desc, kf.descriptors, k=2):
                if len(pair) == 2 and pair[0].distance < cfg.ratio * pair[1].distance:
                    img_pts.append(uv_q[pair[0].queryIdx])
                    obj_pts.append(kf.points_obj[pair[0].trainIdx])
        info["matches"] = len(img_pts)
        if len(img_pts) < max(cfg.min_inliers, 6):
            info.update(status="hold", reason="too few matches")
            return T_prev.copy(), info
        obj = np.ascontiguousarray(obj_pts, dtype=np.float64)
        img = np.ascontiguousarray(img_pts, dtype=np.float64)
        ok, rvec, tvec, inliers = cv2.solvePnPRansac(
            obj, img, K, None, iterationsCount=cfg.ransac_iterations, reprojectionError=cfg.ransac_px,
            confidence=cfg.ransac_confidence, flags=self.solver)
        n_in = 0 if inliers is None else len(inliers)
        info["inliers"] = n_in
        if not ok or n_in < cfg.min_inliers:
            info.update(status="hold", reason=f"{n_in} RANSAC inliers < {cfg.min_inliers}")
            return T_prev.copy(), info
        idx = inliers.reshape(-1)
        for _ in range(cfg.refine_rounds):
            rvec, tvec = cv2.solvePnPRefineLM(obj[idx], img[idx], K, None, rvec, tvec)
            proj, _ = cv2.projectPoints(obj, rvec, tvec, K, None)
            again = np.nonzero(np.linalg.norm(proj.reshape(-1, 2) - img, axis=1) < cfg.ransac_px)[0]
            if len(again) < cfg.min_inliers or np.array_equal(again, idx):
                break
            idx = again
        info["inliers"] = int(len(idx))
        T = pose_from_rvec(rvec, tvec)
        if T[2, 3] <= 0:
            info.update(status="hold", reason="solution behind the camera")
            return T_prev.copy(), info
        dt, dr = pose_error(T, T_prev)
        if dt > cfg.max_jump_m or dr > cfg.max_jump_deg:
            info.update(status="hold", reason=f"jump of {dt * 1000:.0f} mm / {dr:.1f} deg rejected")
            return T_prev.copy(), info
        info.update(status="ok", ms=(time.perf_counter() - t0) * 1000.0)
        return T, info
