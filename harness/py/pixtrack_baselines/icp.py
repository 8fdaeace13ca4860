"""Point-to-plane ICP baseline (RGB-D), frame to frame, with Open3D's registration.

Per frame, from the previous estimate ``T_prev``:
1. Target: the sensor depth inside the object's footprint projected at ``T_prev`` (model points splatted, grown
   by ``mask_dilate_px``), within ``depth_gate_m`` of the model's depth range there, back-projected, voxel
   downsampled; normals estimated on it and oriented to the camera (point-to-plane uses the target's normals).
2. Source: the model points (``points.xyz``, frame Y) seen from the camera at ``T_prev`` (Open3D's hidden point
   removal), so back faces do not pull the fit.
3. ``registration_icp`` with ``TransformationEstimationPointToPlane`` from ``T_prev``, coarse to fine over the
   correspondence distances ``max_dist_m``; the result maps object to camera directly.
A frame without enough target points, or whose fit matches too few source points, keeps ``T_prev``
(``info["status"] == "hold"``, with ``info["reason"]``), and the harness scores that frame as failed with the
reason: ICP has no way to tell a good fit from a lost one beyond that.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from .geometry import camera_centre_obj, projected_mask, transform


@dataclass
class IcpConfig:
    """ICP settings (units in the names)."""

    #: Correspondence distances of the coarse-to-fine stages, metres.
    max_dist_m: list = field(default_factory=lambda: [0.02, 0.01, 0.005])
    #: ICP iterations per stage.
    iterations: int = 30
    #: Growth of the projected mask, pixels (covers the motion since the previous frame).
    mask_dilate_px: int = 8
    #: Depth pixels farther than this from the model's depth range at T_prev are dropped, metres.
    depth_gate_m: float = 0.03
    #: Voxel size of the target cloud, metres (0 = no downsampling).
    voxel_m: float = 0.003
    #: Normal estimation radius, metres, and neighbour cap.
    normal_radius_m: float = 0.01
    normal_max_nn: int = 30
    #: Fewest target points to run at all.
    min_target_points: int = 50
    #: Smallest fitness (fraction of source points with a correspondence at the last stage) to accept the fit.
    min_fitness: float = 0.2
    #: Hidden point removal of the source (False: every model point).
    hidden_point_removal: bool = True

    @classmethod
    def from_dict(cls, d: dict | None) -> "IcpConfig":
        d = dict(d or {})
        known = set(cls.__dataclass_fields__)
        bad = sorted(set(d) - known)
        if bad:
            raise ValueError(f"icp config: unknown field(s) {bad} (known: {sorted(known)})")
        return cls(**d)

    def to_dict(self) -> dict:
        return asdict(self)


class IcpTracker:
    """ICP of one object's model points (N x 3, frame Y, metres) against depth frames."""

    def __init__(self, points_obj: np.ndarray, cfg: IcpConfig | None = None):
        import open3d as o3d

        self.o3d = o3d
        self.points = np.asarray(points_obj, float)
        if self.points.ndim != 2 or self.points.shape[1] != 3 or len(self.points) < 10:
            raise ValueError(f"icp: model points must be N x 3 with N >= 10, got {self.points.shape}")
        self.cfg = cfg or IcpConfig()
        self.extent = float(np.linalg.norm(self.points.max(0) - self.points.min(0)))
        self.model = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(self.points))

    def target_cloud(self, depth: np.ndarray, K: np.ndarray, T_prev: np.ndarray) -> np.ndarray:
        """Camera points of the depth inside the projected mask at ``T_prev`` (N x 3, metres)."""
        h, w = depth.shape
        mask = projected_mask(K, T_prev, self.points, w, h, self.cfg.mask_dilate_px)
        z_model = transform(T_prev, self.points)[:, 2]
        lo, hi = z_model.min() - self.cfg.depth_gate_m, z_model.max() + self.cfg.depth_gate_m
        sel = mask & (depth > 0) & (depth >= lo) & (depth <= hi)
        v, u = np.nonzero(sel)
        z = depth[v, u].astype(float)
        x = (u - K[0, 2]) / K[0, 0] * z
        y = (v - K[1, 2]) / K[1, 1] * z
        return np.stack([x, y, z], axis=1)

    def step(self, depth: np.ndarray, K: np.ndarray, T_prev: np.ndarray) -> tuple[np.ndarray, dict]:
        """The pose in this frame (4x4) and a report."""
        o3d, cfg = self.o3d, self.cfg
        t0 = time.perf_counter()
        pts = self.target_cloud(depth, K, T_prev)
        info = {"target_points": int(len(pts))}
        if len(pts) < cfg.min_target_points:
            info.update(status="hold", reason="too few depth points in the mask")
            return T_prev.copy(), info
        target = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
        if cfg.voxel_m > 0:
            target = target.voxel_down_sample(cfg.voxel_m)
        target.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=cfg.normal_radius_m,
                                                                      max_nn=cfg.normal_max_nn))
        target.orient_normals_towards_camera_location(np.zeros(3))
        source = self.model
        if cfg.hidden_point_removal:
            cam = camera_centre_obj(T_prev)
            _, idx = self.model.hidden_point_removal(cam, 100.0 * max(np.linalg.norm(cam), self.extent))
            source = self.model.select_by_index(idx)
        info["source_points"] = int(len(source.points))
        T = T_prev.copy()
        est = o3d.pipelines.registration.TransformationEstimationPointToPlane()
        result = None
        for d in cfg.max_dist_m:
            result = o3d.pipelines.registration.registration_icp(
                source, target, d, T, est,
                o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=cfg.iterations))
            T = np.asarray(result.transformation).copy()
        info.update(fitness=float(result.fitness), inlier_rmse_m=float(result.inlier_rmse),
                    ms=(time.perf_counter() - t0) * 1000.0)
        if result.fitness < cfg.min_fitness:
            info.update(status="hold", reason=f"fitness {result.fitness:.3f} < {cfg.min_fitness}")
            return T_prev.copy(), info
        info["status"] = "ok"
        return T, info
