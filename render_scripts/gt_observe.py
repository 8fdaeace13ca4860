"""What the GT refinement (:mod:`render_scripts.gt_refine`) measures in a frame, and the model points it measures.

* :class:`EdgeMap`: the colour edges of an image (sub-pixel, with direction and polarity) and the nearest edge of
  every pixel;
* :class:`DepthEdgeMap`: the occluding edges of a sensor depth image, the same way;
* :class:`MeshContour`: a mesh's occluding contour, sampled off the pixel grid, kept where a render shows it as
  the object's visible outer outline;
* :func:`interior_points`: depth samples inside an object's visible mask; :func:`crease_mask`: where its surface
  folds;
* :class:`SceneRenderer`: a clip's objects in one pyrender scene (albedo, z-depth, labels, camera normals).

Pixel coordinates are OpenCV's (x right, y down, pixel centres at integers), as everywhere in render_scripts.
"""
from __future__ import annotations

import numpy as np

from . import edge_fit

#: The 4-neighbour directions (dx, dy).
DIRS = ((1, 0), (-1, 0), (0, 1), (0, -1))


class EdgeMap:
    """The colour edges of one image, each located to a sub-pixel along its gradient, with the distance transform
    (px) and, per pixel, the nearest edge.

    Edges are Canny's (non-maximum suppression, hysteresis ``canny`` on the gradient magnitude) on the colour
    gradient of Di Zenzo (the principal direction of the sum over R, G, B of the channels' gradient outer
    products, each channel smoothed by :func:`edge_fit.smoothed`), so an outline between two colours of equal
    brightness is found too; the sub-pixel position is the vertex of the parabola through the gradient magnitude
    one pixel either side along the gradient. ``pdir`` is the direction signed towards the brighter side (grey =
    channel mean): a print edge keeps its polarity between the model's texture and the image."""

    def __init__(self, img: np.ndarray, canny=(30, 80)):
        import cv2
        from scipy.ndimage import distance_transform_edt, map_coordinates
        sm = edge_fit.smoothed(img).astype(np.float32)
        gxx = gyy = gxy = 0.0
        for c in range(3):
            # Sobel 3x3 / 4: the derivative per pixel of the smoothed channel (grey levels / px)
            gx = cv2.Sobel(sm[..., c], cv2.CV_32F, 1, 0, ksize=3) / 4
            gy = cv2.Sobel(sm[..., c], cv2.CV_32F, 0, 1, ksize=3) / 4
            gxx, gyy, gxy = gxx + gx * gx, gyy + gy * gy, gxy + gx * gy
        lam = 0.5 * (gxx + gyy + np.sqrt((gxx - gyy) ** 2 + 4 * gxy * gxy))
        mag = np.sqrt(lam / 3)                      # rms over the channels along the principal direction
        ang = 0.5 * np.arctan2(2 * gxy, gxx - gyy)
        dx, dy = np.cos(ang), np.sin(ang)
        # cv2.Canny on given derivatives expects Sobel-3 scale (4x the per-pixel derivative)
        edges = cv2.Canny(np.rint(4 * mag * dx).astype(np.int16), np.rint(4 * mag * dy).astype(np.int16),
                          canny[0], canny[1], L2gradient=True) > 0
        ys, xs = np.nonzero(edges)
        d = np.stack([dx[ys, xs], dy[ys, xs]], 1)
        m = [map_coordinates(mag, [ys + s * d[:, 1], xs + s * d[:, 0]], order=1, mode="nearest")
             for s in (-1.0, 0.0, 1.0)]
        den = m[0] - 2 * m[1] + m[2]
        delta = np.where(den < -1e-6, 0.5 * (m[0] - m[2]) / np.where(den < -1e-6, den, -1.0), 0.0)
        delta = np.clip(delta, -0.5, 0.5)
        self.edges = edges
        self.pos = np.stack([xs, ys], 1) + delta[:, None] * d
        self.dir = d
        # the direction signed towards brighter (grey = channel mean), for matching a print edge's polarity
        grey = sm.mean(axis=2)
        sx = cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3)[ys, xs]
        sy = cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3)[ys, xs]
        self.pdir = np.where((sx * d[:, 0] + sy * d[:, 1] < 0)[:, None], -d, d)
        self.dist, inds = distance_transform_edt(~edges, return_indices=True)
        ids = np.full(edges.shape, -1, np.int64)
        ids[ys, xs] = np.arange(len(ys))
        self.nearest = ids[inds[0], inds[1]]
        self.shape = edges.shape

    def associate(self, u: np.ndarray):
        """For image points (n, 2): (valid, nearest edge position (n, 2), its unit gradient (n, 2), distance,
        the edge's index)."""
        h, w = self.shape
        q = np.rint(u).astype(np.int64)
        ok = (q[:, 0] >= 0) & (q[:, 0] < w) & (q[:, 1] >= 0) & (q[:, 1] < h)
        qx, qy = np.clip(q[:, 0], 0, w - 1), np.clip(q[:, 1], 0, h - 1)
        i = self.nearest[qy, qx]
        ok &= i >= 0
        i = np.maximum(i, 0)
        return ok, self.pos[i], self.dir[i], self.dist[qy, qx], i


class DepthEdgeMap:
    """The occluding edges of a sensor depth image: between a pixel with depth and its 4-neighbour that has none or
    lies more than ``jump_m`` farther, half a pixel out of the near pixel, with the outward direction (a unit axis);
    distance transform and nearest edge as :class:`EdgeMap` (the same :meth:`associate`)."""

    def __init__(self, depth: np.ndarray, jump_m: float = 0.02):
        from scipy.ndimage import distance_transform_edt
        valid = depth > 0
        h, w = depth.shape
        inner = np.zeros_like(valid)
        inner[1:-1, 1:-1] = True
        pos, dirs, pix = [], [], []
        for dx, dy in DIRS:
            nd = _neighbour(depth, dx, dy, 0.0)
            ys, xs = np.nonzero(valid & inner & ((nd <= 0) | (nd > depth + jump_m)))
            pos.append(np.stack([xs + 0.5 * dx, ys + 0.5 * dy], 1).astype(float))
            dirs.append(np.tile(np.array([dx, dy], float), (len(xs), 1)))
            pix.append(np.stack([ys, xs], 1))
        self.pos, self.dir, pix = np.concatenate(pos), np.concatenate(dirs), np.concatenate(pix)
        ids = np.full((h, w), -1, np.int64)
        ids[pix[:, 0], pix[:, 1]] = np.arange(len(pix))
        self.edges = ids >= 0
        self.dist, inds = distance_transform_edt(~self.edges, return_indices=True)
        self.nearest = ids[inds[0], inds[1]]
        self.shape = (h, w)

    associate = EdgeMap.associate


def _neighbour(a: np.ndarray, dx: int, dy: int, fill) -> np.ndarray:
    """b[y, x] = a[y + dy, x + dx] (``fill`` outside)."""
    b = np.full_like(a, fill)
    h, w = a.shape
    b[max(0, -dy):h - max(0, dy), max(0, -dx):w - max(0, dx)] = \
        a[max(0, dy):h - max(0, -dy), max(0, dx):w - max(0, -dx)]
    return b


def backproject(K: np.ndarray, u: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Camera points (n, 3) of pixels (n, 2) at z-depths (n,)."""
    return np.stack([(u[:, 0] - K[0, 2]) / K[0, 0] * z, (u[:, 1] - K[1, 2]) / K[1, 1] * z, z], 1)


class MeshContour:
    """The occluding contour of a triangle mesh seen from a camera, sampled continuously (not on the pixel grid).

    Contour generators are the mesh edges between a front-facing and a back-facing triangle; each gives
    ``per_edge`` points. Seen in a rendered frame, a point is kept when it lies on the object's *visible outer*
    outline: 0.55 px outward (along the projected edge's normal, away from the front triangle) the render shows
    background or a surface more than 1 cm farther, and 0.55 px inward it shows this object within 2 cm (a true
    outline point passes whatever its sub-pixel phase; contour generators inside the outline, which a scanned
    mesh has in numbers on surfaces seen edge-on, mostly do not)."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, per_edge: int = 2):
        self.V = np.asarray(vertices, float)
        F = np.asarray(faces, np.int64)
        e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
        opp = np.concatenate([F[:, 2], F[:, 0], F[:, 1]])
        face = np.tile(np.arange(len(F)), 3)
        key = np.sort(e, 1)
        order = np.lexsort((key[:, 1], key[:, 0]))
        key, opp, face = key[order], opp[order], face[order]
        same = np.all(key[1:] == key[:-1], 1)
        i = np.flatnonzero(same)                    # manifold edges: consecutive pairs with the same key
        self.edge = key[i]
        self.face = np.stack([face[i], face[i + 1]], 1)
        self.opp = np.stack([opp[i], opp[i + 1]], 1)
        self.F = F
        self.s = (np.arange(per_edge) + 0.5) / per_edge

    def samples(self, T: np.ndarray, K: np.ndarray, label: np.ndarray, depth: np.ndarray, me: int,
                normals: np.ndarray | None = None):
        """Object-frame points (n, 3) of the visible outer outline at pose ``T``, their outward image normals (n, 2)
        and whether the surface 0.7, 1.5 and 2.5 px inside faces the camera within 60 deg (``firm``: a crease, not
        a grazing surface; needs the rendered camera ``normals``, else all False)."""
        Vc = self.V @ T[:3, :3].T + T[:3, 3]
        A, B, C = Vc[self.F[:, 0]], Vc[self.F[:, 1]], Vc[self.F[:, 2]]
        front = np.einsum("ij,ij->i", np.cross(B - A, C - A), A) < 0
        sil = front[self.face[:, 0]] != front[self.face[:, 1]]
        e, fo = self.edge[sil], self.opp[sil]
        third = np.where(front[self.face[sil, 0]], fo[:, 0], fo[:, 1])   # the front triangle's third vertex
        P0, P1 = self.V[e[:, 0]], self.V[e[:, 1]]
        X = (P0[:, None, :] + self.s[None, :, None] * (P1 - P0)[:, None, :]).reshape(-1, 3)

        def proj(P):
            Q = P @ T[:3, :3].T + T[:3, 3]
            return np.stack([K[0, 0] * Q[:, 0] / Q[:, 2] + K[0, 2], K[1, 1] * Q[:, 1] / Q[:, 2] + K[1, 2]], 1), Q[:, 2]
        u0, _ = proj(P0)
        u1, _ = proj(P1)
        uc, _ = proj(self.V[third])
        d = u1 - u0
        n = np.stack([d[:, 1], -d[:, 0]], 1)
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        n = np.where((np.einsum("ij,ij->i", n, uc - u0) > 0)[:, None], -n, n)
        n = np.repeat(n, len(self.s), 0)
        u, z = proj(X)
        h, w = label.shape

        def look(q):
            qi = np.rint(q).astype(np.int64)
            ok = (qi[:, 0] >= 0) & (qi[:, 0] < w) & (qi[:, 1] >= 0) & (qi[:, 1] < h)
            qx, qy = np.clip(qi[:, 0], 0, w - 1), np.clip(qi[:, 1], 0, h - 1)
            return ok, label[qy, qx], depth[qy, qx]
        ok_o, lo, do = look(u + 0.55 * n)
        ok_i, li, di = look(u - 0.55 * n)
        keep = ok_o & ok_i & (lo != me) & ((lo == 0) | (do <= 0) | (do > z + 0.01)) & (li == me) & \
            (np.abs(di - z) < 0.02)
        X, n, u = X[keep], n[keep], u[keep]
        firm = np.zeros(len(X), bool)
        if normals is not None and len(X):
            Zc = X @ T[:3, :3].T + T[:3, 3]
            firm = np.ones(len(X), bool)
            for step in (0.7, 1.5, 2.5):
                q = np.clip(np.rint(u - step * n).astype(np.int64), 0, [w - 1, h - 1])
                nc = normals[q[:, 1], q[:, 0]]
                cos_t = np.abs(np.sum(nc * Zc, 1)) / np.maximum(np.linalg.norm(Zc, axis=1), 1e-9)
                firm &= (label[q[:, 1], q[:, 0]] == me) & (cos_t > 0.5)
        return X, n, firm


def interior_points(label: np.ndarray, depth: np.ndarray, normals: np.ndarray, me: int, erode: int, stride: int):
    """Pixels (n, 2), depths and camera normals of object ``me``'s visible mask eroded by ``erode`` px, on a
    ``stride`` grid, off depth steps and grazing surfaces."""
    import cv2
    mine = (label == me).astype(np.uint8)
    mine = cv2.erode(mine, np.ones((2 * erode + 1, 2 * erode + 1), np.uint8)) > 0
    grid = np.zeros_like(mine)
    grid[::stride, ::stride] = True
    dz = np.maximum(np.abs(np.gradient(depth)[0]), np.abs(np.gradient(depth)[1]))
    sel = mine & grid & (dz < 0.01) & (np.abs(normals[..., 2]) > 0.3)
    ys, xs = np.nonzero(sel)
    return np.stack([xs, ys], 1).astype(float), depth[ys, xs].astype(float), normals[ys, xs].astype(float)


def crease_mask(normals: np.ndarray, label: np.ndarray, max_deg: float = 20.0, reach: int = 2) -> np.ndarray:
    """Pixels within ``reach`` px of a crease: a surface normal turning by more than ``max_deg`` between pixels
    ``reach`` apart of the same label (box edges, a lid's rim)."""
    import cv2
    cos_max = np.cos(np.radians(max_deg))
    crease = np.zeros(label.shape, bool)
    for dx, dy in ((reach, 0), (0, reach)):
        nn = np.stack([_neighbour(normals[..., k], dx, dy, 0.0) for k in range(3)], -1)
        same = (_neighbour(label, dx, dy, 0) == label) & (label > 0)
        crease |= same & (np.sum(nn * normals, -1) < cos_max)
    return cv2.dilate(crease.astype(np.uint8), np.ones((2 * reach + 1,) * 2, np.uint8)) > 0


class SceneRenderer:
    """The clip's objects in one pyrender scene (label = object index + 1): albedo, depth, labels and normals."""

    def __init__(self, meshes, width: int, height: int):
        from .pyrender_backend import PyrenderRenderer
        self.r = PyrenderRenderer(width, height, znear=0.05, zfar=10.0)
        for i, m in enumerate(meshes):
            self.r.add_mesh(m, i + 1)

    def render(self, K: np.ndarray, poses: np.ndarray):
        """(albedo (H, W, 3) uint8, z-depth (H, W) m, label (H, W), camera-frame normals (H, W, 3)) at ``poses``."""
        for i, T in enumerate(poses):
            self.r.set_pose(i, T)
        rgb, depth, label, normals = self.r.render(K, with_normals=True)
        # the normal pass holds each mesh's own-frame normals (no world rotation given): turn them into the camera
        out = np.zeros_like(normals)
        for i, T in enumerate(poses):
            m = label == i + 1
            out[m] = normals[m] @ np.asarray(T[:3, :3], np.float32).T
        return rgb, depth, label, out

    def close(self):
        self.r.close()
