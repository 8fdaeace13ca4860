"""Joint refinement of a YCB-Video clip's ground truth over its frames (a GT audit), and its check on a twin.

    python -m render_scripts.gt_refine refine --data ../shared/ycb/data --videos 0001,0002,0049 \\
        --out work/gt_refined [--report results/gt_audit.md] [--frames 1:20]
    python -m render_scripts.gt_refine twin-check --video 0001 --frames 1:20 --twin work/gt_twin \\
        [--offset=-3.4,2.6] [--rot-deg 3] [--trans-mm 3] [--frame-mm 0.7] [--frame-deg 0.1] [--json out.json]

**Model.** A clip's scene is static: every object is fixed in one world frame and each frame has one camera pose,
``T_cam_obj(f, o) = C_f W_o`` (``W_o``: the object's world pose, model frame Y; ``C_f``: world -> camera of frame
f). World = the first frame's camera under the original GT, and ``C_1`` is held (the gauge). The original GT is
decomposed that way (YCB-Video's GT is exactly static: the decomposition's residual is printed). The unknowns:

* per object a 6-DoF correction of ``W_o``, per frame after the first a 6-DoF correction of ``C_f`` (a rotation
  about the pose's own origin and a translation: ``R <- exp(w) R``, ``t <- t + v``);
* the video's **colour-depth registration** (``--colour-model``): the colour camera is the depth / GT camera
  turned by ``roll`` about its optical axis, with focal lengths scaled by ``1 + scale`` and the principal point
  moved by the **offset** ``(du, dv)`` px (:func:`colour_project`); ``shift`` fits the offset alone, ``none``
  nothing. The poses live in the depth / GT camera; the depth image is taken as registered to it.

**Data terms**, never a tracker's estimate. The clip's objects are rendered together (pyrender, occlusion between
them handled) at the current poses every outer iteration, and model points are taken from the render
(:mod:`render_scripts.gt_observe`):

* *outline*: points on each object's visible outer outline, sampled continuously on the mesh's occluding contour
  (:class:`gt_observe.MeshContour`), projected into the colour image and matched to the nearest colour edge
  (:class:`gt_observe.EdgeMap`: Canny on the colour gradient, sub-pixel); residual = point-to-line distance to
  that edge (px), the edge's direction within 45 deg of the outline's normal;
* *texture*: edges of the rendered texture (print, creases) inside each object's visible mask, back-projected
  to model points, matched the same way to an image edge of the same polarity (within 30 deg); they hold what
  an outline cannot, e.g. the turn of a bottle about its axis (``--max-texture`` sets the texture's resolution);
* *depth edge*: the outline points against the sensor depth's occluding edges (:class:`gt_observe.DepthEdgeMap`,
  depth camera, no registration) where the surface just inside faces the camera within 60 deg (a depth sensor
  loses surfaces seen edge-on, so a curved object's depth outline lies inside its true one); this is what ties
  the objects' image positions in the depth camera, i.e. what separates the offset from a sideways shift of
  every object;
* *depth*: interior pixels of each visible mask (eroded 3 px, every ``--depth-stride`` px) as model points with
  their rendered normals; residual = point-to-plane distance to the sensor's point at the pixel the model point
  projects to; sigma = ``--sigma-depth-mm`` (2 mm: what the scan's shape and the sensor's slow errors add, which
  the twin lacks) added in quadrature to the twin's sensor model (:func:`sensor.axial_sigma`) along the normal;
* *priors*: the camera path's smoothness (second difference of the camera centres, ``--smooth-mm``, and of the
  frame-to-frame rotations, ``--smooth-deg``) and weak priors holding every correction, the scale and the roll
  near their start (they bind only where nothing is observed, e.g. a can's turn about its axis).

Levenberg-Marquardt over all unknowns with analytic Jacobians (Gauss-Newton with robust weights); associations
and model points renewed every outer iteration; a model point left unassociated is charged the loss at the
truncation, so losing points never pays. Schedule: edge truncation 10, 8, 6, 6, 5, 4, 3, then 2 px; the texture
joins at the 4th outer iteration; edge losses are Huber (1.5 sigma) for 5 iterations, then Tukey (3 sigma);
depth Huber with a gate 40 down to 10 mm. The offset starts at the integer shift (within +-8 px) that minimises
the truncated chamfer distance of all outlines at the original GT.

**Output** (``refine``), under ``--out`` (beside the run, never over the data), per video ``<video>/``:

* ``NNNNNN-gt.json`` per frame: ``{"video", "frame", "K", "K_colour", "R_colour_cam", "colour_registration":
  {"offset_px": [du, dv], "scale", "roll_deg"}, "T_cam_world", "objects": {name: {"cls_index", "T_cam_obj"}},
  "doc"}``. ``T_cam_obj``: the refined object -> camera pose (4x4 row-major, metres, model frame Y, OpenCV axes)
  in the dataset's depth / GT camera, whose intrinsics are ``K`` (as in ``-meta.mat``); a point ``X`` of that
  camera is at colour pixel ``K_colour R_colour_cam X`` (projective). ``T_cam_world``: the frame's refined
  camera (world = the original GT's first camera).
* ``refine.json``: the clip's summary (what ``results/gt_audit.md`` shows, per frame and object, the settings,
  the iterations, the run time).

``--report`` writes the markdown audit from the summaries; its measures are :func:`gt_report.fit_measures`'.

``twin-check`` renders a twin of the frames (:mod:`render_scripts.twin`, native format; reused when present),
injects known errors into its GT (:func:`gt_report.inject_errors`: the colour image shifted by ``--offset``,
every object's world pose turned ``--rot-deg`` about a random axis and moved ``--trans-mm``, every frame's camera
jittered by ``--frame-deg`` / ``--frame-mm`` per axis), refines, and prints what is left against the twin's true
poses (:func:`gt_report.pose_errors`) and registration. It exits 1 when the bounds ``--tol`` (1 mm, 0.3 deg,
0.5 px) are not met.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import ycb
from .gt_observe import DepthEdgeMap, EdgeMap, MeshContour, SceneRenderer, backproject, crease_mask, interior_points

#: Huber threshold, in sigmas, of every data term.
HUBER_K = 1.5


# ------------------------------------------------------------------------------------------------ data

@dataclass
class Clip:
    """The frames of one video: images, intrinsics and the GT object poses (``T[f, o]``, object -> camera)."""
    video: str
    frames: list
    K: np.ndarray
    objects: list
    cls: list
    color: np.ndarray       # (F, H, W, 3) uint8
    depth: np.ndarray       # (F, H, W) float32 metres, 0 = none
    T: np.ndarray           # (F, N, 4, 4)
    source: str = ""

    @property
    def shape(self):
        return self.depth.shape[1:]


def parse_frames(spec: str | None, available: list[int]) -> list[int]:
    """'1:20' (inclusive), '3', '1,5,9' or None (all available)."""
    if not spec:
        return list(available)
    out = []
    for part in spec.split(","):
        a, _, b = part.partition(":")
        try:
            out += list(range(int(a), int(b) + 1)) if _ else [int(a)]
        except ValueError:
            raise ValueError(f"--frames: cannot parse {part!r} (use e.g. 1:20 or 3 or 1,5,9)") from None
    missing = [f for f in out if f not in available]
    if missing:
        raise ValueError(f"--frames: frame {missing[0]} has no -meta.mat in the clip folder")
    return out


def load_clip(folder: Path, root: Path, frames: str | None = None) -> Clip:
    """A native YCB-Video clip folder (``NNNNNN-{color,depth}.png``, ``-meta.mat``) -> :class:`Clip`."""
    from PIL import Image
    from scipy.io import loadmat
    folder = Path(folder)
    if not folder.is_dir():
        raise ycb.DataError(f"no clip folder {folder}")
    available = sorted(int(p.name[:6]) for p in folder.glob("*-meta.mat"))
    if not available:
        raise ycb.DataError(f"{folder}: no NNNNNN-meta.mat files")
    sel = parse_frames(frames, available)
    names = ycb.classes(root)
    K = cls = None
    colors, depths, poses = [], [], []
    for f in sel:
        mp = folder / f"{f:06d}-meta.mat"
        try:
            meta = loadmat(mp)
        except Exception as e:  # scipy raises several types on a bad file
            raise ycb.DataError(f"{mp}: cannot read ({e})") from None
        for key in ("poses", "cls_indexes", "intrinsic_matrix", "factor_depth"):
            if key not in meta:
                raise ycb.DataError(f"{mp}: no field {key!r}")
        c = np.asarray(meta["cls_indexes"]).ravel().astype(int).tolist()
        if cls is None:
            cls, K = c, np.asarray(meta["intrinsic_matrix"], float)
        elif c != cls:
            raise ycb.DataError(f"{mp}: cls_indexes {c} differ from the clip's first frame {cls}")
        P = np.asarray(meta["poses"], float).reshape(3, 4, -1)
        T = np.tile(np.eye(4), (len(c), 1, 1))
        T[:, :3, :] = P.transpose(2, 0, 1)
        poses.append(T)
        factor = float(np.asarray(meta["factor_depth"]).squeeze())
        for kind, lst in (("color", colors), ("depth", depths)):
            ip = folder / f"{f:06d}-{kind}.png"
            if not ip.is_file():
                raise ycb.DataError(f"missing file {ip}")
            im = Image.open(ip)
            lst.append(np.asarray(im.convert("RGB")) if kind == "color"
                       else (np.asarray(im).astype(np.float32) / factor))
    return Clip(video=folder.name, frames=sel, K=K, objects=[names[c - 1] for c in cls], cls=cls,
                color=np.stack(colors), depth=np.stack(depths), T=np.stack(poses), source=str(folder))


# ------------------------------------------------------------------------------------------ geometry

def skew(v: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) cross-product matrices."""
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2], S[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    S[..., 1, 0], S[..., 2, 0], S[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return S


def exp_so3(w: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation
    return Rotation.from_rotvec(w).as_matrix()


def log_so3(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation
    return Rotation.from_matrix(R).as_rotvec()


def rot_deg(R: np.ndarray) -> float:
    return float(np.degrees(np.linalg.norm(log_so3(R))))


def static_decomposition(T: np.ndarray):
    """``T[f, o] ~ C[f] W[o]`` with ``C[0] = I``: ``W[o] = T[0, o]``; ``C[f]`` the chordal / arithmetic mean over
    the objects of ``T[f, o] W[o]^-1``. Returns ``(C, W, max residual mm, max residual deg)``."""
    F, N = T.shape[:2]
    W = T[0].copy()
    C = np.tile(np.eye(4), (F, 1, 1))
    for f in range(F):
        Cs = np.stack([T[f, o] @ np.linalg.inv(W[o]) for o in range(N)])
        U, _, Vt = np.linalg.svd(Cs[:, :3, :3].mean(0))
        C[f, :3, :3] = U @ np.diag([1, 1, np.linalg.det(U @ Vt)]) @ Vt
        C[f, :3, 3] = Cs[:, :3, 3].mean(0)
    res_t = res_r = 0.0
    for f in range(F):
        for o in range(N):
            D = np.linalg.inv(C[f] @ W[o]) @ T[f, o]
            res_t, res_r = max(res_t, 1000 * np.linalg.norm(D[:3, 3])), max(res_r, rot_deg(D[:3, :3]))
    return C, W, res_t, res_r


# ------------------------------------------------------------------------------------------- solver

@dataclass
class Settings:
    """Weights and schedule of the refinement (sigmas are what one residual of the term is worth)."""
    sigma_outline_px: float = 1.0    # object outline vs colour edges
    sigma_texture_px: float = 0.5    # the model's interior (texture, crease) edges vs colour edges
    sigma_depth_edge_px: float = 1.5  # object outline vs the sensor depth's occluding edges
    depth_edge_trunc_px: float = 4.0  # their truncation never below this (a real sensor's edges are a px or two off)
    sigma_depth_mm: float = 2.0      # point-to-plane floor (scan, sensor bias); in quadrature with the sensor noise
    robust: str = "tukey"            # edge loss once fine: tukey (3 sigma: an outlier has no weight) or huber
    texture_from: int = 3            # outer iterations before the interior edges join (they need a near pose)
    fine_from: int = 5               # outer iterations before the edge terms' loss becomes ``robust``
    smooth_mm: float = 2.0           # sigma of the camera centre's second difference
    smooth_deg: float = 0.1          # sigma of the frame-to-frame rotation's difference
    prior_obj_mm: float = 30.0       # sigma of the priors on the corrections
    prior_obj_deg: float = 10.0
    prior_cam_mm: float = 30.0
    prior_cam_deg: float = 5.0
    depth_stride: int = 3
    texture_points: int = 1500       # at most this many interior-edge points per object and frame
    erode_px: int = 3
    outer: int = 12
    inner: int = 5
    trunc_px: tuple = (10.0, 8.0, 6.0, 6.0, 5.0, 4.0, 3.0, 2.0)
    depth_gate_mm: tuple = (40.0, 30.0, 20.0, 15.0, 10.0)
    canny: tuple = (30, 80)
    colour_model: str = "similarity"  # the colour-depth registration: similarity (offset, scale, roll), shift, none
    prior_scale: float = 0.05        # sigma of the priors on the colour scale and roll
    prior_roll_deg: float = 1.0
    offset_search_px: int = 8

    def as_dict(self):
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


@dataclass
class State:
    Rw: np.ndarray   # (N, 3, 3) world <- object
    tw: np.ndarray   # (N, 3)
    Rc: np.ndarray   # (F, 3, 3) camera <- world
    tc: np.ndarray   # (F, 3)
    reg: np.ndarray  # (4,) colour registration: offset du, dv (px), scale s, roll psi (rad); see colour_project

    @property
    def off(self) -> np.ndarray:
        return self.reg[:2]

    def copy(self):
        return State(self.Rw.copy(), self.tw.copy(), self.Rc.copy(), self.tc.copy(), self.reg.copy())

    def T_cam_obj(self) -> np.ndarray:
        F, N = len(self.Rc), len(self.Rw)
        T = np.tile(np.eye(4), (F, N, 1, 1))
        T[:, :, :3, :3] = np.einsum("fij,ojk->foik", self.Rc, self.Rw)
        T[:, :, :3, 3] = np.einsum("fij,oj->foi", self.Rc, self.tw) + self.tc[:, None, :]
        return T

    def T_cam_world(self) -> np.ndarray:
        T = np.tile(np.eye(4), (len(self.Rc), 1, 1))
        T[:, :3, :3], T[:, :3, 3] = self.Rc, self.tc
        return T

    @staticmethod
    def from_poses(C: np.ndarray, W: np.ndarray, reg=(0.0, 0.0)) -> "State":
        r = np.zeros(4)
        r[:len(reg)] = reg
        return State(W[:, :3, :3].copy(), W[:, :3, 3].copy(), C[:, :3, :3].copy(), C[:, :3, 3].copy(), r)


@dataclass
class Samples:
    """Model points of one outer iteration, per (frame, object), in the object frame."""
    outline: dict = field(default_factory=dict)    # (f, o) -> (X (n, 3), outward outline normal (n, 2), firm (n,))
    texture: dict = field(default_factory=dict)    # (f, o) -> (X (n, 3), rendered edge's signed direction (n, 2))
    interior: dict = field(default_factory=dict)   # (f, o) -> (X (n, 3), surface normal (n, 3))


def _tukey(s: np.ndarray, c: float = 3.0):
    """(weights, cost) of normalised residuals under Tukey's biweight at ``c`` (zero weight beyond)."""
    a = np.minimum(np.abs(s) / c, 1.0)
    w = (1 - a * a) ** 2
    rho = c * c / 6 * (1 - (1 - a * a) ** 3)
    return w, rho


def _huber(s: np.ndarray):
    """(weights, cost) of normalised residuals under Huber at HUBER_K."""
    a = np.abs(s)
    w = np.where(a <= HUBER_K, 1.0, HUBER_K / np.maximum(a, 1e-12))
    rho = np.where(a <= HUBER_K, 0.5 * s * s, HUBER_K * a - 0.5 * HUBER_K ** 2)
    return w, rho


def colour_project(K: np.ndarray, Z: np.ndarray, reg: np.ndarray):
    """Colour pixels (n, 2) of camera points (n, 3) under the registration ``reg = (du, dv, s, psi)``: the colour
    camera is the depth camera turned by ``psi`` about its optical axis, with focal lengths ``(1 + s) fx, fy`` and
    principal point ``(cx + du, cy + dv)``. Also d(pixel)/dZ (n, 2, 3) and d(pixel)/d(reg) (n, 2, 4)."""
    du, dv, sc, psi = reg
    c, sn = np.cos(psi), np.sin(psi)
    z = Z[:, 2]
    xn, yn = Z[:, 0] / z, Z[:, 1] / z
    xr, yr = c * xn - sn * yn, sn * xn + c * yn
    fx, fy = (1 + sc) * K[0, 0], (1 + sc) * K[1, 1]
    u = np.stack([fx * xr + K[0, 2] + du, fy * yr + K[1, 2] + dv], 1)
    A = np.array([[fx * c, -fx * sn], [fy * sn, fy * c]])          # d(pixel)/d(xn, yn)
    N = np.zeros((len(Z), 2, 3))
    N[:, 0, 0] = N[:, 1, 1] = 1 / z
    N[:, 0, 2], N[:, 1, 2] = -xn / z, -yn / z
    D = np.einsum("ij,njk->nik", A, N)
    Jr = np.zeros((len(Z), 2, 4))
    Jr[:, 0, 0] = Jr[:, 1, 1] = 1.0
    Jr[:, 0, 2], Jr[:, 1, 2] = K[0, 0] * xr, K[1, 1] * yr
    Jr[:, 0, 3], Jr[:, 1, 3] = -fx * yr, fy * xr
    return u, D, Jr


def colour_pixels(K: np.ndarray, reg, u: np.ndarray) -> np.ndarray:
    """Colour pixels (n, 2) of depth / GT image pixels ``u`` (n, 2) under the registration ``reg``."""
    Z = np.concatenate([(u - K[:2, 2]) / [K[0, 0], K[1, 1]], np.ones((len(u), 1))], 1)
    return colour_project(K, Z, np.asarray(reg, float))[0]


def n_registration(settings) -> int:
    return {"similarity": 4, "shift": 2, "none": 0}[settings.colour_model]


TERMS = ("outline", "texture", "depth_edge", "depth")


class Problem:
    """The joint least-squares problem of one clip."""

    def __init__(self, clip: Clip, meshes, settings: Settings, init: State):
        from . import sensor
        self.clip, self.s = clip, settings
        self.F, self.N = len(clip.frames), len(clip.objects)
        self.K = clip.K
        self.init = init.copy()
        self.edges = [EdgeMap(c, settings.canny) for c in clip.color]
        self.depth_edges = [DepthEdgeMap(d) for d in clip.depth]
        self.renderer = SceneRenderer(meshes, clip.shape[1], clip.shape[0])
        self.contours = [MeshContour(m.vertices, m.faces) for m in meshes]
        self.sensor = sensor.SensorModel()
        if settings.colour_model not in ("similarity", "shift", "none"):
            raise ValueError(f"colour model {settings.colour_model!r}: use similarity, shift or none")
        self.n_reg = n_registration(settings)
        self.n_par = 6 * self.N + 6 * (self.F - 1) + self.n_reg

    # parameter blocks
    def obj_idx(self, o):
        return np.arange(6 * o, 6 * o + 6)

    def cam_idx(self, f):
        return None if f == 0 else np.arange(6 * self.N + 6 * (f - 1), 6 * self.N + 6 * f)

    def reg_idx(self):
        return np.arange(self.n_par - self.n_reg, self.n_par) if self.n_reg else None

    def sample(self, st: State) -> Samples:
        """Render every frame at ``st``; the outline, interior-edge and interior model points of every object."""
        import cv2
        out = Samples()
        T = st.T_cam_obj()
        rng = np.random.default_rng(0)
        for f in range(self.F):
            rgb, depth, label, normals = self.renderer.render(self.K, T[f])
            model_edges = EdgeMap(rgb, self.s.canny) if self.s.sigma_texture_px < 1e3 else None
            smooth = None if model_edges is None else ~crease_mask(normals, label)
            for o in range(self.N):
                Tinv = np.linalg.inv(T[f, o])
                X, n2, firm = self.contours[o].samples(T[f, o], self.K, label, depth, o + 1, normals)
                if len(X):
                    out.outline[f, o] = (X, n2, firm)
                u, z, n3 = interior_points(label, depth, normals, o + 1, self.s.erode_px, self.s.depth_stride)
                if len(u):
                    Xc = backproject(self.K, u, z)
                    out.interior[f, o] = (Xc @ Tinv[:3, :3].T + Tinv[:3, 3], n3 @ Tinv[:3, :3].T)
                if model_edges is None:
                    continue
                # edges of the rendered texture well inside the object's visible mask (not its outline) and off
                # its creases (where the image's shading makes edges of its own, beside the texture's)
                inside = (cv2.erode((label == o + 1).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0) & smooth
                q = np.rint(model_edges.pos).astype(np.int64)
                q = np.clip(q, 0, [label.shape[1] - 1, label.shape[0] - 1])
                sel = np.flatnonzero(inside[q[:, 1], q[:, 0]])
                if len(sel) > self.s.texture_points:
                    sel = np.sort(rng.choice(sel, self.s.texture_points, replace=False))
                if len(sel):
                    Xc = backproject(self.K, model_edges.pos[sel], depth[q[sel, 1], q[sel, 0]].astype(float))
                    out.texture[f, o] = (Xc @ Tinv[:3, :3].T + Tinv[:3, 3], model_edges.pdir[sel])
        return out

    def _chain(self, st: State, f: int, o: int, X: np.ndarray):
        """Camera points Z (n, 3) and dZ/d[w_o, v_o, w_f, v_f] (n, 3, 12)."""
        RX = X @ st.Rw[o].T
        Z = (RX + st.tw[o]) @ st.Rc[f].T + st.tc[f]
        J = np.empty((len(X), 3, 12))
        J[:, :, 0:3] = -np.einsum("ij,njk->nik", st.Rc[f], skew(RX))
        J[:, :, 3:6] = st.Rc[f]
        J[:, :, 6:9] = -skew(Z - st.tc[f])
        J[:, :, 9:12] = np.eye(3)
        return Z, J

    def _proj(self, Z):
        K = self.K
        z = Z[:, 2]
        u = np.stack([K[0, 0] * Z[:, 0] / z + K[0, 2], K[1, 1] * Z[:, 1] / z + K[1, 2]], 1)
        D = np.zeros((len(Z), 2, 3))
        D[:, 0, 0] = K[0, 0] / z
        D[:, 0, 2] = -K[0, 0] * Z[:, 0] / z ** 2
        D[:, 1, 1] = K[1, 1] / z
        D[:, 1, 2] = -K[1, 1] * Z[:, 1] / z ** 2
        return u, D

    def residuals(self, st: State, sm: Samples, trunc: float, gate_m: float, texture: bool = True):
        """Every data residual at ``st``: per term a list of blocks ``(f, o, r, sigma, Jloc (n, 14), with offset,
        lost)``, ``lost`` = the normalised truncation (truncation / sigma) of each model point left unassociated
        there (it is charged the loss at the truncation, so that losing a point never lowers the cost)."""
        from .sensor import axial_sigma
        s = self.s
        cos45 = np.cos(np.radians(45))
        out = {t: [] for t in TERMS}

        def blocks(term, f, o, ok, r, sigma, Jz, J, Joff, lost):
            Jp = np.einsum("nj,njk->nk", Jz[ok], J[ok])
            Jloc = np.concatenate([Jp, Joff[ok] if Joff is not None else np.zeros((len(r), 4))], 1)
            out[term].append((f, o, r, sigma, Jloc, Joff is not None, lost))

        for term, src in (("outline", sm.outline), ("texture", sm.texture)):
            sigma = s.sigma_outline_px if term == "outline" else s.sigma_texture_px
            if sigma >= 1e3 or (term == "texture" and not texture):
                continue
            for (f, o), (X, n2, *firm) in src.items():
                Z, J = self._chain(st, f, o, X)
                u, D = self._proj(Z)
                uc, Dc, Jr = colour_project(self.K, Z, st.reg)
                ok, e, gdir, dist, ie = self.edges[f].associate(uc)
                if term == "outline":
                    ok &= np.abs(np.sum(gdir * n2, 1)) > cos45
                else:   # n2: the print edge's polarity-signed direction in the render, matched with the image's
                    ok &= np.sum(self.edges[f].pdir[ie] * n2, 1) > np.cos(np.radians(30))
                ok &= (dist <= trunc) & (Z[:, 2] > 0.05)
                r = np.sum(gdir[ok] * (uc[ok] - e[ok]), 1)
                blocks(term, f, o, ok, r, sigma, np.einsum("nk,nkj->nj", gdir, Dc), J,
                       np.einsum("nk,nkj->nj", gdir, Jr), np.full(int((~ok).sum()), trunc / sigma))
                if term != "outline" or s.sigma_depth_edge_px >= 1e3:
                    continue
                # the same outline against the sensor depth's occluding edges (depth camera: no offset), where the
                # surface inside is not grazing: a depth sensor loses grazing surfaces, so a curved object's
                # depth outline lies inside its true one
                ok, e, ddir, dist, _ = self.depth_edges[f].associate(u)
                trunc_d = max(trunc, s.depth_edge_trunc_px)
                ok &= (dist <= trunc_d) & (np.sum(ddir * n2, 1) > 0.5) & (Z[:, 2] > 0.05)
                ok, lost = ok & firm[0], int((firm[0] & ~ok).sum())
                r = np.sum(n2[ok] * (u[ok] - e[ok]), 1)
                blocks("depth_edge", f, o, ok, r, s.sigma_depth_edge_px, np.einsum("nk,nkj->nj", n2, D), J, None,
                       np.full(lost, trunc_d / s.sigma_depth_edge_px))
        if s.sigma_depth_mm >= 1e3:
            return out
        h, w = self.clip.shape
        for (f, o), (X, nobj) in sm.interior.items():
            Z, J = self._chain(st, f, o, X)
            u, _ = self._proj(Z)
            q = np.rint(u).astype(np.int64)
            ok = (q[:, 0] >= 0) & (q[:, 0] < w) & (q[:, 1] >= 0) & (q[:, 1] < h)
            qx, qy = np.clip(q[:, 0], 0, w - 1), np.clip(q[:, 1], 0, h - 1)
            zs = self.clip.depth[f][qy, qx].astype(float)
            ok &= (zs > 0) & (np.abs(zs - Z[:, 2]) < gate_m)
            nc = nobj @ (st.Rc[f] @ st.Rw[o]).T
            # sigma: the floor and the sensor model's axial noise, seen along the normal
            cos_t = np.clip(np.abs(np.sum(nc * Z, 1)) / np.linalg.norm(Z, axis=1), 0.05, 1.0)
            sig = np.hypot(s.sigma_depth_mm / 1000, axial_sigma(self.sensor, Z[:, 2], np.arccos(cos_t)) * cos_t)
            Xs = backproject(self.K, np.stack([qx[ok], qy[ok]], 1).astype(float), zs[ok])
            r = np.sum(nc[ok] * (Z[ok] - Xs), 1)
            blocks("depth", f, o, ok, r, sig[ok], nc, J, None, gate_m / sig[~ok])
        return out

    def linearise(self, st: State, sm: Samples, trunc: float, gate_m: float, want_jac: bool = True,
                  texture: bool = True, fine: bool = True):
        """(H, g, cost, stats) of all terms at ``st`` (Gauss-Newton with robust IRLS weights); ``texture``: with the
        interior edges; ``fine``: the edge terms under ``Settings.robust`` (else Huber). ``stats``: per term the
        number of associated residuals, their median |r| (px; depth mm) and the share of model points associated."""
        P = self.n_par
        H = np.zeros((P, P))
        g = np.zeros(P)
        cost = 0.0
        stats = {}
        tukey = fine and self.s.robust == "tukey"
        for term, blks in self.residuals(st, sm, trunc, gate_m, texture).items():
            loss = _tukey if (tukey and term in ("outline", "texture")) else _huber
            n, n_lost, absr = 0, 0, []
            for f, o, r, sigma, Jloc, with_off, lost in blks:
                sn = r / sigma
                w, rho = loss(sn)
                cost += float(rho.sum()) + float(loss(lost)[1].sum())
                n += len(r)
                n_lost += len(lost)
                absr.append(np.abs(r) * (1000 if term == "depth" else 1))
                if not want_jac or not len(r):
                    continue
                idx = [self.obj_idx(o), self.cam_idx(f), self.reg_idx() if with_off else None]
                keep = np.concatenate([np.full(6, idx[0] is not None), np.full(6, idx[1] is not None),
                                       np.arange(4) < (self.n_reg if with_off else 0)])
                idx = np.concatenate([b for b in idx if b is not None])
                Jl = Jloc[:, keep] / np.broadcast_to(sigma, r.shape)[:, None]
                H[np.ix_(idx, idx)] += Jl.T @ (w[:, None] * Jl)
                g[idx] += Jl.T @ (w * sn)
            absr = np.concatenate(absr) if absr else np.zeros(0)
            stats[term] = (n, float(np.median(absr)) if n else float("nan"), n / max(n + n_lost, 1))
        cost += self._priors(st, H, g, want_jac)
        return H, g, cost, stats

    def _priors(self, st: State, H, g, want_jac):
        """Smoothness of the camera path and the weak priors on the corrections (quadratic)."""
        cost = 0.0
        s = self.s

        def add(rows: list, r: np.ndarray, sigma: float):
            # rows: [(param idx (3,), Jacobian (3, 3))]; r (3,)
            nonlocal cost
            r = r / sigma
            cost += 0.5 * float(r @ r)
            if not want_jac:
                return
            for ia, Ja in rows:
                if ia is None:
                    continue
                g[ia] += (Ja / sigma).T @ r
                for ib, Jb in rows:
                    if ib is not None:
                        H[np.ix_(ia, ib)] += (Ja / sigma).T @ (Jb / sigma)

        I3 = np.eye(3)
        for o in range(self.N):
            i = self.obj_idx(o)
            add([(i[:3], I3)], log_so3(st.Rw[o] @ self.init.Rw[o].T), np.radians(s.prior_obj_deg))
            add([(i[3:], I3)], st.tw[o] - self.init.tw[o], s.prior_obj_mm / 1000)
        for f in range(1, self.F):
            i = self.cam_idx(f)
            add([(i[:3], I3)], log_so3(st.Rc[f] @ self.init.Rc[f].T), np.radians(s.prior_cam_deg))
            add([(i[3:], I3)], st.tc[f] - self.init.tc[f], s.prior_cam_mm / 1000)
        if self.n_reg == 4:
            i = self.reg_idx()
            add([(i[2:3], np.eye(1))], st.reg[2:3] - self.init.reg[2:3], s.prior_scale)
            add([(i[3:4], np.eye(1))], st.reg[3:4] - self.init.reg[3:4], np.radians(s.prior_roll_deg))
        # camera centres c = -R^T t; with R <- exp(w) R, t <- t + v: dc = R^T [t]x w - R^T v
        cen = -np.einsum("fji,fj->fi", st.Rc, st.tc)
        dc = [(np.einsum("ji,jk->ik", st.Rc[f], skew(st.tc[f])), -st.Rc[f].T) for f in range(self.F)]
        for f in range(1, self.F - 1):
            rows = []
            for ff, c in ((f - 1, 1.0), (f, -2.0), (f + 1, 1.0)):
                i = self.cam_idx(ff)
                rows += [(None if i is None else i[:3], c * dc[ff][0]), (None if i is None else i[3:], c * dc[ff][1])]
            add(rows, cen[f + 1] - 2 * cen[f] + cen[f - 1], s.smooth_mm / 1000)
            a = log_so3(st.Rc[f + 1] @ st.Rc[f].T) - log_so3(st.Rc[f] @ st.Rc[f - 1].T)
            rows = [(None if self.cam_idx(ff) is None else self.cam_idx(ff)[:3], c * I3)
                    for ff, c in ((f - 1, 1.0), (f, -2.0), (f + 1, 1.0))]
            add(rows, a, np.radians(s.smooth_deg))
        return cost

    def apply(self, st: State, d: np.ndarray) -> State:
        out = st.copy()
        for o in range(self.N):
            i = self.obj_idx(o)
            out.Rw[o] = exp_so3(d[i[:3]]) @ st.Rw[o]
            out.tw[o] = st.tw[o] + d[i[3:]]
        for f in range(1, self.F):
            i = self.cam_idx(f)
            out.Rc[f] = exp_so3(d[i[:3]]) @ st.Rc[f]
            out.tc[f] = st.tc[f] + d[i[3:]]
        if self.n_reg:
            out.reg[:self.n_reg] = st.reg[:self.n_reg] + d[self.reg_idx()]
        return out

    def initial_offset(self, st: State) -> np.ndarray:
        """The integer shift (within +-offset_search_px) minimising the truncated chamfer of all outlines at ``st``."""
        T = st.T_cam_obj()
        pts = []
        for f in range(self.F):
            _, depth, label, _ = self.renderer.render(self.K, T[f])
            for o in range(self.N):
                X, _, _ = self.contours[o].samples(T[f, o], self.K, label, depth, o + 1)
                pts.append((f, np.rint(self._proj(X @ T[f, o, :3, :3].T + T[f, o, :3, 3])[0]).astype(np.int64)))
        h, w = self.clip.shape
        R = self.s.offset_search_px
        best = (np.inf, (0, 0))
        for dv in range(-R, R + 1):
            for du in range(-R, R + 1):
                tot, n = 0.0, 0
                for f, q in pts:
                    x, y = q[:, 0] + du, q[:, 1] + dv
                    ok = (x >= 0) & (x < w) & (y >= 0) & (y < h)
                    tot += np.minimum(self.edges[f].dist[y[ok], x[ok]], 8.0).sum()
                    n += int(ok.sum())
                if n and tot / n < best[0]:
                    best = (tot / n, (du, dv))
        return np.asarray(best[1], float)

    def solve(self, st: State, log=None, on_iter=None) -> tuple[State, list]:
        s = self.s
        history = []
        for it in range(s.outer):
            lam = 1e-4
            trunc = s.trunc_px[min(it, len(s.trunc_px) - 1)]
            gate = s.depth_gate_mm[min(it, len(s.depth_gate_mm) - 1)] / 1000
            tex, fine = it >= s.texture_from, it >= s.fine_from
            sm = self.sample(st)
            H, g, cost, stats = self.linearise(st, sm, trunc, gate, texture=tex, fine=fine)
            step_max = (0.0, 0.0, 0.0)
            for _ in range(s.inner):
                A = H + lam * np.diag(np.maximum(np.diag(H), 1e-9))
                try:
                    d = -np.linalg.solve(A, g)
                except np.linalg.LinAlgError:
                    lam *= 10
                    continue
                cand = self.apply(st, d)
                H2, g2, cost2, stats2 = self.linearise(cand, sm, trunc, gate, texture=tex, fine=fine)
                if cost2 < cost:
                    st, H, g, cost, stats = cand, H2, g2, cost2, stats2
                    lam = max(lam / 10, 1e-7)
                    rot = np.abs(d[:self.n_par - self.n_reg].reshape(-1, 6)[:, :3]).max()
                    tr = np.abs(d[:self.n_par - self.n_reg].reshape(-1, 6)[:, 3:]).max()
                    off = np.abs(d[self.reg_idx()][:2]).max() if self.n_reg else 0.0
                    step_max = (max(step_max[0], np.degrees(rot)), max(step_max[1], 1000 * tr), max(step_max[2], off))
                else:
                    lam *= 10
            rec = {"iter": it + 1, "trunc_px": trunc, "cost": cost, "registration": st.reg.tolist(),
                   "terms": {t: {"n": n, "median_abs": m, "associated": a} for t, (n, m, a) in stats.items()},
                   "step_max_deg_mm_px": list(step_max)}
            history.append(rec)
            if on_iter:
                on_iter(st)
            if log:
                terms = ", ".join(f"{t} {n} ({100 * a:.0f} %) |r| {m:.2f}" for t, (n, m, a) in stats.items())
                log(f"  iter {it + 1:2d}: trunc {trunc:4.1f} px, offset ({st.off[0]:+.2f}, {st.off[1]:+.2f}) px scale "
                    f"{100 * st.reg[2]:+.2f} % roll {np.degrees(st.reg[3]):+.2f} deg, "
                    f"{terms} (px; depth mm), step {step_max[0]:.3f} deg {step_max[1]:.3f} mm {step_max[2]:.3f} px")
            # converged: the last truncation reached and no step above 0.01 deg, 0.05 mm, 0.02 px
            if fine and trunc <= s.trunc_px[-1] and max(step_max[0] / 0.01, step_max[1] / 0.05, step_max[2] / 0.02) < 1:
                break
        return st, history

    def close(self):
        self.renderer.close()


def refine_clip(clip: Clip, meshes, settings: Settings, init_T: np.ndarray | None = None, log=None, on_iter=None):
    """Refine ``clip`` starting from ``init_T`` (default the clip's own GT). Returns (State, info dict)."""
    t0 = time.time()
    T0 = clip.T if init_T is None else init_T
    C, W, res_t, res_r = static_decomposition(T0)
    st = State.from_poses(C, W, (0.0, 0.0))
    prob = Problem(clip, meshes, settings, st)
    try:
        if prob.n_reg:
            st.reg[:2] = prob.initial_offset(st)
        start_off = st.reg[:2].tolist()
        if log:
            log(f"gt_refine: {clip.video}: {prob.F} frames, {prob.N} objects; static decomposition of the start "
                f"residual {res_t:.4f} mm / {res_r:.4f} deg; start offset ({st.off[0]:+.0f}, {st.off[1]:+.0f}) px")
        st, hist = prob.solve(st, log, on_iter)
    finally:
        prob.close()
    return st, {"history": hist, "static_residual_mm": res_t, "static_residual_deg": res_r,
                "start_offset_px": start_off,
                "start": State.from_poses(C, W, (0.0, 0.0)), "seconds": time.time() - t0}


# ------------------------------------------------------------------------------------------ outputs

def colour_camera(K: np.ndarray, reg) -> tuple[np.ndarray, np.ndarray]:
    """(K_colour, R_colour_cam) of the registration ``reg``: colour pixel ~ K_colour R_colour_cam X_cam."""
    du, dv, sc, psi = reg
    Kc = np.array([[(1 + sc) * K[0, 0], 0.0, K[0, 2] + du], [0.0, (1 + sc) * K[1, 1], K[1, 2] + dv], [0, 0, 1.0]])
    return Kc, exp_so3(np.array([0.0, 0.0, psi]))


def write_refined(out_dir: Path, clip: Clip, st: State, summary: dict) -> None:
    """The per-frame ``NNNNNN-gt.json`` and ``refine.json`` (see the module doc) into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    T = st.T_cam_obj()
    Cw = st.T_cam_world()
    Kc, Rc = colour_camera(clip.K, st.reg)
    doc = ("Refined GT (render_scripts.gt_refine): T_cam_obj object -> depth/GT camera, 4x4 row-major, metres, "
           "model frame Y, OpenCV axes; K projects into the depth / GT image, K_colour R_colour_cam into the colour "
           "image. Original GT: the clip's -meta.mat.")
    reg = {"offset_px": st.off.tolist(), "scale": float(st.reg[2]), "roll_deg": float(np.degrees(st.reg[3]))}
    for k, f in enumerate(clip.frames):
        rec = {"video": clip.video, "frame": f, "K": clip.K.tolist(), "K_colour": Kc.tolist(),
               "R_colour_cam": Rc.tolist(), "colour_registration": reg, "T_cam_world": Cw[k].tolist(),
               "objects": {o: {"cls_index": c, "T_cam_obj": T[k, j].tolist()}
                           for j, (o, c) in enumerate(zip(clip.objects, clip.cls))}, "doc": doc}
        tmp = out_dir / f"{f:06d}-gt.json.tmp"
        tmp.write_text(json.dumps(rec, indent=1))
        tmp.replace(out_dir / f"{f:06d}-gt.json")
    tmp = out_dir / "refine.json.tmp"
    tmp.write_text(json.dumps(summary, indent=1))
    tmp.replace(out_dir / "refine.json")


# ---------------------------------------------------------------------------------------------- CLI

def _settings_from(args) -> Settings:
    s = Settings()
    for k in ("sigma_outline_px", "sigma_texture_px", "sigma_depth_edge_px", "sigma_depth_mm", "smooth_mm",
              "smooth_deg", "depth_stride", "outer", "colour_model"):
        v = getattr(args, k, None)
        if v is not None:
            setattr(s, k, v)
    return s


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="python -m render_scripts.gt_refine", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    for name, hlp in (("refine", "refine real (or any native) clips and write the refined GT"),
                      ("twin-check", "inject known errors into a twin's GT and measure what the refinement leaves")):
        q = sub.add_parser(name, help=hlp, description=hlp)
        q.add_argument("--ycb-root", help="YCB data root (default $YCB_ROOT, else ../shared/ycb)")
        q.add_argument("--frames", help="frames, e.g. 1:20 (default: every frame of the clip folder)")
        q.add_argument("--sigma-outline-px", type=float, help="sigma of an outline point vs the colour edges (1 px)")
        q.add_argument("--sigma-texture-px", type=float,
                       help="sigma of an interior model edge vs the colour edges (0.5 px; 1000 or more: term off)")
        q.add_argument("--sigma-depth-edge-px", type=float,
                       help="sigma of an outline point vs the depth's occluding edges (1 px; 1000 or more: off)")
        q.add_argument("--sigma-depth-mm", type=float,
                       help="floor of the point-to-plane sigma, added to the sensor model's noise (2 mm)")
        q.add_argument("--max-texture", type=int, default=1024,
                       help="object textures downscaled to at most this a side for the interior edges (default 1024)")
        q.add_argument("--smooth-mm", type=float, help="sigma of the camera centre's second difference (default 2 mm)")
        q.add_argument("--smooth-deg", type=float, help="sigma of the camera rotation's second difference (0.1 deg)")
        q.add_argument("--depth-stride", type=int, help="depth sample spacing in px (default 3)")
        q.add_argument("--outer", type=int, help="outer iterations (re-render, re-associate), at most (default 12)")
        q.add_argument("--colour-model", choices=("similarity", "shift", "none"),
                       help="colour-depth registration to fit: offset + scale + roll (default), offset, or none")
        q.add_argument("--json", help="also write the result as JSON here")
        q.add_argument("--quiet", action="store_true", help="no progress lines")
    r = sub.choices["refine"]
    r.add_argument("--data", required=True, help="folder holding the clip folders (e.g. ../shared/ycb/data)")
    r.add_argument("--videos", required=True, help="comma-separated clip folders under --data, e.g. 0001,0002,0049")
    r.add_argument("--out", required=True, help="output root: <out>/<video>/NNNNNN-gt.json, refine.json")
    r.add_argument("--report", help="write the markdown audit here (e.g. results/gt_audit.md)")
    r.add_argument("--command", help="the command line to name in the report's first line (default: this one)")
    r.add_argument("--twin-check", action="append", default=[], metavar="JSON",
                   help="a twin-check --json result to show in the report's validation section (repeatable)")
    t = sub.choices["twin-check"]
    t.add_argument("--video", required=True, help="YCB-Video video id of the twin, e.g. 0001")
    t.add_argument("--twin", required=True, help="twin root (rendered there with render_scripts.twin if missing)")
    t.add_argument("--offset", default="-3.4,2.6", help="injected colour offset du,dv px (default -3.4,2.6)")
    t.add_argument("--rot-deg", type=float, default=3.0, help="injected rotation of every object (default 3 deg)")
    t.add_argument("--trans-mm", type=float, default=3.0, help="injected translation of every object (default 3 mm)")
    t.add_argument("--frame-deg", type=float, default=0.1, help="per-frame camera noise, deg per axis (default 0.1)")
    t.add_argument("--frame-mm", type=float, default=0.7, help="per-frame camera noise, mm per axis (default 0.7)")
    t.add_argument("--seed", type=int, default=0, help="seed of the injected errors")
    t.add_argument("--tol", default="1,0.3,0.5", help="bounds mm,deg,px that the check must meet (default 1,0.3,0.5)")
    return p.parse_args(argv)


def main(argv=None) -> int:
    from .gt_report import summarise, twin_check, write_report
    args = parse_args(argv)
    log = None if args.quiet else (lambda m: print(m, flush=True))
    settings = _settings_from(args)
    try:
        root = ycb.find_ycb_root(args.ycb_root)
        if args.cmd == "twin-check":
            try:
                offset = tuple(float(v) for v in args.offset.split(","))
                tol = tuple(float(v) for v in args.tol.split(","))
                assert len(offset) == 2 and len(tol) == 3
            except (ValueError, AssertionError):
                raise ValueError("--offset needs du,dv and --tol mm,deg,px") from None
            res = twin_check(root, args.video, args.frames or "1:20", Path(args.twin), offset, args.rot_deg,
                             args.trans_mm, args.frame_deg, args.frame_mm, args.seed, settings,
                             max_texture=args.max_texture, log=log)
            ok = res["offset_error_px"] <= tol[2]
            rg = res["registration_found"]
            print(f"gt_refine twin-check {args.video} frames {res['frames'][0]}-{res['frames'][-1]}: offset found "
                  f"({rg['offset_px'][0]:+.3f}, {rg['offset_px'][1]:+.3f}) px, injected ({offset[0]:+.2f}, "
                  f"{offset[1]:+.2f}): error {res['offset_error_px']:.3f} px; scale {100 * rg['scale']:+.3f} %, roll "
                  f"{rg['roll_deg']:+.3f} deg (true 0); {res['seconds']:.0f} s")
            print(f"{'object':<28} {'start: mm':>9} {'deg':>6} {'px':>6} | {'left: mm max/med':>16} "
                  f"{'deg max/med':>13} {'PRJ px max/med':>14}")
            for name, a in res["after"].items():
                b = res["before"][name]
                ok &= a["trans_mm_max"] <= tol[0] and a["rot_deg_max"] <= tol[1]
                print(f"{name + (' (sym)' if a['symmetric'] else ''):<28} {b['trans_mm_max']:>9.2f} "
                      f"{b['rot_deg_max']:>6.2f} {b['prj_px_max']:>6.2f} | {a['trans_mm_max']:>8.3f}/"
                      f"{a['trans_mm_median']:.3f} {a['rot_deg_max']:>6.3f}/{a['rot_deg_median']:.3f} "
                      f"{a['prj_px_max']:>7.3f}/{a['prj_px_median']:.3f}")
            res["pass"] = bool(ok)
            res["bounds_mm_deg_px"] = list(tol)
            res["command"] = "python -m render_scripts.gt_refine " + " ".join(argv if argv else sys.argv[1:])
            print(f"gt_refine twin-check: {'PASS' if ok else 'FAIL'} (bounds {tol[0]} mm, {tol[1]} deg, {tol[2]} px)")
            if args.json:
                Path(args.json).write_text(json.dumps(res, indent=1))
            return 0 if ok else 1
        summaries = []
        for v in [v.strip() for v in args.videos.split(",") if v.strip()]:
            clip = load_clip(Path(args.data) / v, root, args.frames)
            meshes = [ycb.load_object_mesh(root, o, max_texture=args.max_texture) for o in clip.objects]
            st, info = refine_clip(clip, meshes, settings, log=log)
            summary = summarise(clip, meshes, root, st, info, settings)
            write_refined(Path(args.out) / v, clip, st, summary)
            summaries.append(summary)
            if log:
                log(f"gt_refine: {v}: offset ({st.off[0]:+.2f}, {st.off[1]:+.2f}) px, scale {100 * st.reg[2]:+.2f} %, "
                    f"roll {np.degrees(st.reg[3]):+.2f} deg, {info['seconds']:.0f} s; "
                    f"wrote {Path(args.out) / v}")
        if args.report:
            cmd = args.command or "python -m render_scripts.gt_refine " + " ".join(argv if argv else sys.argv[1:])
            checks = []
            for path in args.twin_check:
                try:
                    checks.append(json.loads(Path(path).read_text()))
                except (OSError, json.JSONDecodeError) as e:
                    raise ycb.DataError(f"--twin-check {path}: cannot read ({e})") from None
            write_report(Path(args.report), summaries, cmd, checks)
            if log:
                log(f"gt_refine: wrote {args.report}")
        if args.json:
            Path(args.json).write_text(json.dumps(summaries, indent=1))
        return 0
    except (ycb.DataError, ValueError) as e:
        print(f"gt_refine: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
