"""Exactness of both renderers against analytic geometry (small images).

* projection: the renderers' effective intrinsics, estimated from their own depth of a box's faces
  (known planes), put known 3D points within 0.05 px of ``K X``; fx != fy is honoured;
* depth is z along the optical axis within 0.5 mm of an analytic ray cast (not ray length);
* the mask equals an analytic ray cast through the pixel centres, except at pixels whose centre
  lies within 1e-3 px of the silhouette (where either answer is right);
* mitsuba's anti-aliased colour of a fronto-parallel square has its centroid at ``K X_centre``;
* textures are not dimmed by the MTL's Kd, and keep their orientation (OBJ v = 0 at image bottom).
"""
from __future__ import annotations

import numpy as np
import pytest

from render_scripts import cameras, lighting, ycb
from render_scripts.tests.conftest import box_mesh, quad_mesh

RENDERERS = ["pyrender", "mitsuba"]
W, H = 96, 72
HALF = np.array([0.10, 0.07, 0.05])


def render(renderer, meshes, K, T_cam_obj, width, height, light=None, spp=16, seed=0):
    """(rgb, depth, label) of ``meshes`` (all in one world frame) seen with ``T_cam_obj``."""
    light = light or lighting.preset("ambient")
    labels = list(range(1, len(meshes) + 1))
    if renderer == "pyrender":
        from render_scripts.pyrender_backend import PyrenderRenderer
        r = PyrenderRenderer(width, height)
        for m, lab in zip(meshes, labels):
            i = r.add_mesh(m, lab)
            r.set_pose(i, T_cam_obj)
        r.set_lighting(light, T_cam_obj[:3, :3])
        out = r.render(K)
        r.close()
        return out
    from render_scripts.mitsuba_backend import MitsubaRenderer
    return MitsubaRenderer(meshes, labels, light).render(K, T_cam_obj, width, height, spp=spp, seed=seed)


def ray_box(K, T_cam_obj, half, u, v):
    """Analytic cast of the OpenCV rays through (u, v) against the box |p_i| <= half_i.

    Returns (hit, z, face) with z = depth along the optical axis and face = 2 * axis + (sign > 0).
    """
    d_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    R, t = T_cam_obj[:3, :3], T_cam_obj[:3, 3]
    o = -R.T @ t
    d = d_cam @ R  # = (R^T d_cam) row-wise; ray parameter s along d_cam equals z
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-half - o) / d
        t2 = (half - o) / d
    tmin = np.minimum(t1, t2)
    tmax = np.maximum(t1, t2)
    near = tmin.max(-1)
    far = tmax.min(-1)
    axis = tmin.argmax(-1)
    hit = (near <= far) & (far > 0)
    sign_pos = np.take_along_axis(d, axis[..., None], -1)[..., 0] < 0
    return hit, np.where(hit, near, 0.0), 2 * axis + sign_pos


def box_view(fx=110.0, fy=82.0, cx=47.3, cy=34.6):
    K = ycb.K_matrix(fx, fy, cx, cy)
    T = cameras.look_at_T_cam_obj([0.32, -0.23, 0.27], [0.01, -0.005, 0.0], [0, 0, 1])
    return K, T


def pixel_grid(w, h):
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    return u, v


def fit_intrinsics(K, T, depth, half):
    """Least-squares (fx, fy, cx, cy) that make the rendered depth lie on the box's face planes.

    A pixel (u, v) with depth z back-projects to z ((u - cx)/fx, (v - cy)/fy, 1); on a face plane
    n . p = d (camera frame) that is linear in (1/fx, cx/fx, 1/fy, cy/fy). Only pixels at least 1.5 px
    inside a face (by the analytic cast with the true K) are used.
    """
    u, v = pixel_grid(depth.shape[1], depth.shape[0])
    hit, _, face = ray_box(K, T, half, u, v)
    inner = hit.copy()
    for du, dv in ((1.5, 0), (-1.5, 0), (0, 1.5), (0, -1.5)):
        h2, _, f2 = ray_box(K, T, half, u + du, v + dv)
        inner &= h2 & (f2 == face)
    inner &= depth > 0
    R, t = T[:3, :3], T[:3, 3]
    rows, rhs = [], []
    for f in np.unique(face[inner]):
        axis, pos = divmod(int(f), 2)
        n_obj = np.zeros(3)
        n_obj[axis] = 1.0 if pos else -1.0
        d_obj = half[axis]
        n = R @ n_obj
        d = d_obj + n @ t  # n . p_cam = d for p_cam on the face
        sel = inner & (face == f)
        z, uu, vv = depth[sel].astype(np.float64), u[sel], v[sel]
        rows.append(np.stack([n[0] * z * uu, -n[0] * z, n[1] * z * vv, -n[1] * z], 1))
        rhs.append(d - n[2] * z)
    A = np.concatenate(rows)
    b = np.concatenate(rhs)
    a, bx, c, by = np.linalg.lstsq(A, b, rcond=None)[0]
    fx, fy = 1 / a, 1 / c
    return ycb.K_matrix(fx, fy, bx * fx, by * fy), int(inner.sum())


@pytest.mark.parametrize("renderer", RENDERERS)
def test_known_points_land_on_K_X(renderer):
    K, T = box_view()
    _, depth, _ = render(renderer, [box_mesh(HALF)], K, T, W, H)
    K_eff, n = fit_intrinsics(K, T, depth, HALF)
    assert n > 500
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * HALF
    pts = np.concatenate([corners, [[0.0, 0.0, 0.0], [0.05, -0.03, 0.02]]])
    err = np.linalg.norm(cameras.project(K_eff, T, pts) - cameras.project(K, T, pts), axis=1)
    assert err.max() < 0.05, f"{renderer}: projection off by {err.max():.4f} px (K_eff {K_eff.tolist()})"


@pytest.mark.parametrize("renderer", RENDERERS)
def test_fx_ne_fy_is_honoured(renderer):
    K, T = box_view(fx=130.0, fy=80.0)
    _, depth, _ = render(renderer, [box_mesh(HALF)], K, T, W, H)
    K_eff, _ = fit_intrinsics(K, T, depth, HALF)
    assert abs(K_eff[0, 0] - 130.0) < 0.05 * 130 / W and abs(K_eff[1, 1] - 80.0) < 0.05 * 80 / H, \
        f"{renderer}: fitted fx, fy = {K_eff[0, 0]:.3f}, {K_eff[1, 1]:.3f}, want 130, 80"


@pytest.mark.parametrize("renderer", RENDERERS)
def test_depth_is_z_within_half_mm(renderer):
    K, T = box_view()
    _, depth, _ = render(renderer, [box_mesh(HALF)], K, T, W, H)
    u, v = pixel_grid(W, H)
    hit, z, _ = ray_box(K, T, HALF, u, v)
    both = hit & (depth > 0)
    assert both.sum() > 0.9 * hit.sum()
    err = np.abs(depth[both] - z[both])
    assert err.max() < 5e-4, f"{renderer}: depth off by {err.max() * 1e3:.3f} mm"
    # and it is z, not the ray length (which differs by > 0.5 mm off-axis here)
    ray_len = z * np.sqrt(1 + ((u - K[0, 2]) / K[0, 0]) ** 2 + ((v - K[1, 2]) / K[1, 1]) ** 2)
    assert np.abs(depth[both] - ray_len[both]).max() > 5e-3


@pytest.mark.parametrize("renderer", RENDERERS)
def test_mask_matches_analytic_box(renderer):
    K, T = box_view()
    _, depth, label = render(renderer, [box_mesh(HALF)], K, T, W, H)
    u, v = pixel_grid(W, H)
    hit, _, _ = ray_box(K, T, HALF, u, v)
    ambiguous = np.zeros_like(hit)
    for du, dv in ((1e-3, 0), (-1e-3, 0), (0, 1e-3), (0, -1e-3)):
        ambiguous |= ray_box(K, T, HALF, u + du, v + dv)[0] != hit
    mask = label > 0
    wrong = (mask != hit) & ~ambiguous
    assert hit.sum() > 1000
    assert wrong.sum() == 0, f"{renderer}: {wrong.sum()} mask pixels differ from the analytic cast"
    assert ((depth > 0) == mask).all()


def test_mitsuba_colour_centroid_is_K_X():
    """Anti-aliased colour: a white fronto-parallel square's intensity centroid projects its centre."""
    K = ycb.K_matrix(40.0, 34.0, 15.3, 16.8)
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.0, 1.0]
    c = np.array([0.03, -0.02, 0.0])
    s = 0.16
    sq = quad_mesh([c + [-s, -s, 0], c + [-s, s, 0], c + [s, s, 0], c + [s, -s, 0]], color=(1.0, 1.0, 1.0))
    rgb, _, _ = render("mitsuba", [sq], K, T, 32, 32, spp=256, seed=3)
    g = rgb[..., 1].astype(float) / 255
    lin = np.where(g <= 0.04045, g / 12.92, ((g + 0.055) / 1.055) ** 2.4)
    u, v = pixel_grid(32, 32)
    cen = np.array([(lin * u).sum(), (lin * v).sum()]) / lin.sum()
    want = cameras.project(K, T, c[None])[0]
    assert np.linalg.norm(cen - want) < 0.05, f"centroid {cen} vs K X {want}"


def _write_textured_quad(tmp_path, kd):
    """An OBJ quad facing +z with a 2-colour texture: image top half A, bottom half B."""
    from PIL import Image
    A, B = (200, 120, 60), (40, 160, 220)
    img = np.zeros((64, 64, 3), np.uint8)
    img[:32] = A
    img[32:] = B
    Image.fromarray(img).save(tmp_path / "tex.png")
    (tmp_path / "q.mtl").write_text(f"newmtl m\nKa 1 1 1\nKd {kd} {kd} {kd}\nmap_Kd tex.png\n")
    (tmp_path / "q.obj").write_text(
        "mtllib q.mtl\nv -0.1 -0.1 0\nv 0.1 -0.1 0\nv 0.1 0.1 0\nv -0.1 0.1 0\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\nusemtl m\nf 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n")
    return tmp_path / "q.obj", np.array(A), np.array(B)


@pytest.mark.parametrize("renderer", RENDERERS)
def test_texture_not_dimmed_by_kd(renderer, tmp_path):
    path, A, B = _write_textured_quad(tmp_path, 0.5)
    mesh = ycb.load_mesh_file(path)
    assert mesh.mtl_kd == (0.5, 0.5, 0.5)
    K = ycb.K_matrix(60.0, 60.0, 23.5, 23.5)
    # camera on +z looking down -z, image up = object +y (OpenCV y down = object -y)
    T = np.diag([1.0, -1.0, -1.0, 1.0])
    T[2, 3] = 0.5
    rgb, _, label = render(renderer, [mesh], K, T, 48, 48)
    top, bottom = rgb[23 - 6, 23].astype(int), rgb[23 + 6, 23].astype(int)
    assert label[23 - 6, 23] == 1 and label[23 + 6, 23] == 1
    assert np.abs(top - A).max() <= 3, f"{renderer}: top half {top}, texture {A} (dimmed or flipped?)"
    assert np.abs(bottom - B).max() <= 3, f"{renderer}: bottom half {bottom}, texture {B}"


def test_renderers_agree_on_depth_and_labels():
    """pyrender and mitsuba see the same geometry (two boxes, one occluding the other)."""
    K, T = box_view()
    b1 = box_mesh(HALF)
    b2 = box_mesh([0.03, 0.03, 0.03])
    b2.vertices = b2.vertices + [0.08, -0.06, 0.07]
    out = {r: render(r, [b1, b2], K, T, W, H) for r in RENDERERS}
    d1, l1 = out["pyrender"][1], out["pyrender"][2]
    d2, l2 = out["mitsuba"][1], out["mitsuba"][2]
    assert set(np.unique(l1)) == {0, 1, 2}
    assert (l1 != l2).mean() < 0.005
    both = (l1 == l2) & (l1 > 0)
    assert np.abs(d1[both] - d2[both]).max() < 5e-4


def test_renderers_agree_on_lit_colour():
    """Studio lighting (ambient + 2 directional lights) on a convex grey box: pyrender's numpy
    Lambert shading and mitsuba's path tracer give the same colour on each face."""
    K, T = box_view()
    light = lighting.preset("studio")
    box = box_mesh(HALF, color=(0.5, 0.4, 0.3))
    rgb1, _, l1 = render("pyrender", [box], K, T, W, H, light)
    rgb2, _, l2 = render("mitsuba", [box], K, T, W, H, light, spp=64)
    u, v = pixel_grid(W, H)
    hit, _, face = ray_box(K, T, HALF, u, v)
    compared = 0
    for f in np.unique(face[hit]):
        sel = hit & (face == f) & (l1 > 0) & (l2 > 0)
        if sel.sum() < 50:
            continue
        c1, c2 = rgb1[sel].mean(0), rgb2[sel].mean(0)
        assert np.abs(c1 - c2).max() < 4, f"face {f}: pyrender {c1}, mitsuba {c2}"
        compared += 1
    assert compared >= 2


def test_pyrender_equal_depth_goes_to_the_mesh_added_first():
    """Two coincident quads (equal depth at every pixel, like a twin's table/wall seam): the first added wins,
    in every renderer. pyrender alone orders such ties by a set's iteration order (memory addresses), which
    changed between runs of the same twin frame."""
    from render_scripts.pyrender_backend import PyrenderRenderer
    K = np.array([[80.0, 0, (W - 1) / 2], [0, 80.0, (H - 1) / 2], [0, 0, 1]])
    corners = [[-0.2, -0.2, 0.0], [0.2, -0.2, 0.0], [0.2, 0.2, 0.0], [-0.2, 0.2, 0.0]]
    red, blue = quad_mesh(corners, color=(0.9, 0.1, 0.1)), quad_mesh(corners, color=(0.1, 0.1, 0.9))
    T = np.eye(4)
    T[2, 3] = 0.6
    keep = []  # renderers kept alive, so that each new scene's nodes get other addresses
    for trial in range(6):
        for first, second, lab in ((red, blue, 1), (blue, red, 1)):
            r = PyrenderRenderer(W, H)
            for m, label in ((first, 1), (second, 2)):
                r.set_pose(r.add_mesh(m, label), T)
            rgb, depth, label = r.render(K)
            keep.append(r)
            inside = depth > 0
            assert inside.sum() > 0.3 * W * H
            want = 0 if first is red else 2  # the dominant channel of the first-added quad
            assert (rgb[inside].argmax(-1) == want).all(), f"trial {trial}: the second-added quad showed"
            assert (label[inside] == lab).all()
    for r in keep:
        r.close()
