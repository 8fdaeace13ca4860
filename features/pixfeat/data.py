"""Training data: a bank of renders of YCB objects, and randomised template / "realistic" pairs drawn from it.

Bank (`render_bank`, pyrender through `render_scripts`): per object, `views` random rotations at a random
distance (its bounding sphere 40-110 px in radius under the YCB-Video focal length), principal point jittered
about the window centre; stored per view: the albedo (sRGB uint8, the texture as the NeRF template shows it),
camera-frame normals and the object mask. Objects: the YCB-Video models *outside* the five of the paper's
table, so no evaluated object is seen in training; no real frame is read.

Pairs (`make_pairs`, torch, seeded): for a view,
- the *realistic* image B: the albedo with a texture difference (a near-identity colour matrix, a little blur)
  shaded in linear RGB by an ambient term and 1-3 directional lights through the normals, with soft random
  shadows, over a textured background (another object's texture map, or smooth noise) with its own shading; an
  occluding object pasted in front (sometimes); white balance, exposure, gamma, blur, sensor noise and 8-bit
  quantisation; then warped by a small similarity (scale, rotation, a translation of a few pixels: the
  colour-depth offset and the pose error);
- the template A: the albedo (lightly blurred and colour-jittered, the NeRF's softness) composited over B's
  pixels at the same image coordinates, as the tracker composites its reference over the frame.
The correspondence is exact: A's pixel p is B's pixel W^-1(p).
"""
from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

PAPER_OBJECTS = ("003_cracker_box", "004_sugar_box", "006_mustard_bottle", "021_bleach_cleanser", "035_power_drill")
FX, FY = 1066.778, 1067.487  # the YCB-Video camera's focal lengths


def training_objects(root: Path) -> list[str]:
    """Every model folder of `root/models` with a mesh, minus the paper's five."""
    out = []
    for d in sorted((root / "models").iterdir()):
        if d.is_dir() and (d / "textured.obj").is_file() and d.name not in PAPER_OBJECTS:
            out.append(d.name)
    return out


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def render_bank(root: Path, objects: list[str], views: int, size: int, seed: int, log=print) -> dict:
    """Renders `views` views of each object into arrays (see the module doc)."""
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    repo = Path(__file__).resolve().parents[2]
    if str(repo) not in sys.path:
        sys.path.insert(0, str(repo))
    from render_scripts.pyrender_backend import PyrenderRenderer
    from render_scripts.ycb import load_mesh_file

    rng = np.random.default_rng(seed)
    albedo = np.zeros((len(objects) * views, size, size, 3), np.uint8)
    normals = np.zeros((len(objects) * views, size, size, 3), np.int8)
    mask = np.zeros((len(objects) * views, size, size), bool)
    textures = []
    r = PyrenderRenderer(size, size)
    r.set_lighting({"ambient": 1.0, "directional": []})
    for oi, obj in enumerate(objects):
        mesh = load_mesh_file(root / "models" / obj / "textured.obj", name=obj, max_texture=1024)
        centre = mesh.vertices.mean(0)
        mesh.vertices = mesh.vertices - centre
        radius = float(np.linalg.norm(mesh.vertices, axis=1).max())
        if mesh.texture is not None:
            textures.append(mesh.texture[::2, ::2].copy())
        if oi > 0:
            r.scene.remove_node(r.nodes[0])
            r.scene.remove_node(r.normal_nodes[0])
            r.nodes, r.normal_nodes, r.labels, r.poses, r.visible = [], [], [], [], []
        r.add_mesh(mesh, 1)
        for v in range(views):
            R = _random_rotation(rng)
            r_px = rng.uniform(40, 110)
            z = FX * radius / r_px
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = [0, 0, z]
            r.set_pose(0, T)
            r.R_cam_world = R
            c = (size - 1) / 2 + rng.uniform(-12, 12, size=2)
            K = np.array([[FX, 0, c[0]], [0, FY, c[1]], [0, 0, 1.0]])
            rgb, depth, _, n = r.render(K, with_labels=False, with_normals=True)
            i = oi * views + v
            albedo[i] = rgb
            normals[i] = np.round(np.clip(n, -1, 1) * 127).astype(np.int8)
            mask[i] = depth > 0
        log(f"bank: {obj}: {views} views")
    r.close()
    return {"albedo": albedo, "normals": normals, "mask": mask, "objects": np.array(objects),
            "views": views, "textures": textures}


# --- pairs --------------------------------------------------------------------------------------------------

def srgb_decode(x: torch.Tensor) -> torch.Tensor:
    return torch.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055).clamp_min(0) ** 2.4)


def srgb_encode(x: torch.Tensor) -> torch.Tensor:
    x = x.clamp(0, 1)
    return torch.where(x <= 0.0031308, 12.92 * x, 1.055 * x.clamp_min(1e-8) ** (1 / 2.4) - 0.055)


def gaussian_blur(img: torch.Tensor, sigma: float) -> torch.Tensor:
    """(C, H, W) blurred by a Gaussian of `sigma` pixels (none below 0.2)."""
    if sigma < 0.2:
        return img
    r = max(1, int(math.ceil(3 * sigma)))
    x = torch.arange(-r, r + 1, dtype=torch.float32)
    k = torch.exp(-x * x / (2 * sigma * sigma))
    k = k / k.sum()
    c = img.shape[0]
    out = F.conv2d(F.pad(img[None], (r, r, 0, 0), mode="replicate"), k.view(1, 1, 1, -1).repeat(c, 1, 1, 1),
                   groups=c)
    out = F.conv2d(F.pad(out, (0, 0, r, r), mode="replicate"), k.view(1, 1, -1, 1).repeat(c, 1, 1, 1), groups=c)
    return out[0]


def smooth_noise(g: torch.Generator, h: int, w: int, cells: int, channels: int = 1) -> torch.Tensor:
    """Smooth random field in [0, 1]: a `cells`-cell grid of uniform values, bicubically upsampled."""
    base = torch.rand(1, channels, cells + 1, cells + 1, generator=g)
    return F.interpolate(base, size=(h, w), mode="bicubic", align_corners=True)[0].clamp(0, 1)


def _u(g: torch.Generator, a: float, b: float) -> float:
    return a + (b - a) * float(torch.rand((), generator=g))


def background(g: torch.Generator, textures: list[np.ndarray], h: int, w: int) -> torch.Tensor:
    """A (3, H, W) sRGB background: a crop of a texture map (scaled, flipped), or smooth coloured noise."""
    if textures and _u(g, 0, 1) < 0.7:
        t = textures[int(torch.randint(len(textures), (), generator=g))]
        th, tw = t.shape[:2]
        s = _u(g, 0.5, 2.0)
        ch, cw = min(th, max(8, int(h / s))), min(tw, max(8, int(w / s)))
        y0 = int(torch.randint(th - ch + 1, (), generator=g))
        x0 = int(torch.randint(tw - cw + 1, (), generator=g))
        crop = torch.from_numpy(np.ascontiguousarray(t[y0:y0 + ch, x0:x0 + cw])).permute(2, 0, 1).float() / 255
        img = F.interpolate(crop[None], size=(h, w), mode="bilinear", align_corners=False)[0]
        if _u(g, 0, 1) < 0.5:
            img = img.flip(2)
        if _u(g, 0, 1) < 0.5:
            img = img.transpose(1, 2) if h == w else img.flip(1)
        # desaturate / tint: backgrounds are not only printed packaging
        grey = img.mean(0, keepdim=True)
        a = _u(g, 0.0, 1.0)
        return (a * img + (1 - a) * grey).clamp(0, 1)
    cells = int(torch.randint(2, 24, (), generator=g))
    base = smooth_noise(g, h, w, cells, 3)
    tone = torch.rand(3, 1, 1, generator=g)
    return (0.5 * tone + 0.5 * base * _u(g, 0.2, 1.0) + _u(g, -0.2, 0.2)).clamp(0, 1)


def shade(g: torch.Generator, normals: torch.Tensor) -> torch.Tensor:
    """Per-pixel (3, H, W) irradiance of an ambient term plus 1-3 directional lights (some tinted), with soft
    random shadows on the directional part."""
    _, h, w = normals.shape
    amb = _u(g, 0.15, 0.7)
    out = torch.full((3, h, w), amb)
    for _ in range(int(torch.randint(1, 4, (), generator=g))):
        # from the camera's side of the object, anywhere within ~75 deg of the optical axis
        d = torch.randn(3, generator=g)
        d[2] = abs(float(d[2])) + 0.3
        d = d / d.norm()
        cos = (-(normals * -d.view(3, 1, 1)).sum(0)).clamp_min(0)  # light travels along +d towards the scene
        e = _u(g, 0.6, 3.0)
        tint = 1 + 0.15 * (torch.rand(3, generator=g) - 0.5)
        lit = cos * e / math.pi
        if _u(g, 0, 1) < 0.5:
            s = smooth_noise(g, h, w, int(torch.randint(2, 10, (), generator=g)))[0]
            lit = lit * ((s - _u(g, 0.3, 0.7)) * 8).sigmoid().clamp(0.15, 1)
        out = out + tint.view(3, 1, 1) * lit
    return out


def warp_similarity(g: torch.Generator, h: int, w: int, max_shift: float, max_scale: float, max_rot_deg: float):
    """A random similarity W (2x3, pixel coordinates) about the image centre, and its inverse."""
    k = math.exp(_u(g, -max_scale, max_scale))
    a = math.radians(_u(g, -max_rot_deg, max_rot_deg))
    t = np.array([_u(g, -max_shift, max_shift), _u(g, -max_shift, max_shift)])
    c = np.array([(w - 1) / 2, (h - 1) / 2])
    R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    M = k * R
    W = np.concatenate([M, (c + t - M @ c)[:, None]], 1)           # x_real = W(x_final)
    Mi = np.linalg.inv(M)
    Wi = np.concatenate([Mi, (-Mi @ W[:, 2])[:, None]], 1)          # x_final = W^-1(x_real)
    return W, Wi


def apply_warp(img: torch.Tensor, W: np.ndarray) -> torch.Tensor:
    """out(x) = img(W x), bilinear, border replicated; (C, H, W)."""
    c, h, w = img.shape
    ys, xs = torch.meshgrid(torch.arange(h, dtype=torch.float64), torch.arange(w, dtype=torch.float64),
                            indexing="ij")
    W = torch.from_numpy(W)
    sx = W[0, 0] * xs + W[0, 1] * ys + W[0, 2]
    sy = W[1, 0] * xs + W[1, 1] * ys + W[1, 2]
    grid = torch.stack([(2 * sx + 1) / w - 1, (2 * sy + 1) / h - 1], -1).float()[None]
    return F.grid_sample(img[None], grid, mode="bilinear", padding_mode="border", align_corners=False)[0]


def make_pair(g: torch.Generator, bank: dict, i: int, crop: int, occluder: int | None):
    """One (A, B, valid, Wi) sample of view `i`, cropped to `crop` x `crop` around the object (module doc).

    Returns A, B: (3, crop, crop) in [0, 1]; `obj`: (crop, crop) A's object mask with occluded pixels off;
    Wi: 2x3 map from A's pixel to B's."""
    size = bank["albedo"].shape[1]
    alb = torch.from_numpy(bank["albedo"][i]).permute(2, 0, 1).float() / 255
    nrm = torch.from_numpy(bank["normals"][i]).permute(2, 0, 1).float() / 127
    m = torch.from_numpy(bank["mask"][i]).float()[None]
    # crop window: centred on a random object pixel, inside the render
    ys, xs = np.nonzero(bank["mask"][i])
    j = int(torch.randint(len(ys), (), generator=g))
    y0 = int(np.clip(ys[j] - crop // 2 + _u(g, -16, 16), 0, size - crop))
    x0 = int(np.clip(xs[j] - crop // 2 + _u(g, -16, 16), 0, size - crop))
    sl = (slice(None), slice(y0, y0 + crop), slice(x0, x0 + crop))
    alb, nrm, m = alb[sl], nrm[sl], m[sl]
    # texture difference of the real object: near-identity colour matrix, bias, a little blur
    cm = torch.eye(3) + 0.08 * torch.randn(3, 3, generator=g)
    tex = (torch.einsum("ij,jhw->ihw", cm, alb) + 0.04 * torch.randn(3, 1, 1, generator=g)).clamp(0, 1)
    tex = gaussian_blur(tex, _u(g, 0.0, 1.0))
    lin = srgb_decode(tex) * shade(g, nrm)
    bg = srgb_decode(background(g, bank["textures"], crop, crop))
    bg = bg * (_u(g, 0.3, 1.3) * (0.6 + 0.8 * smooth_noise(g, crop, crop, 3)))
    real = m * lin + (1 - m) * bg
    occ = torch.zeros_like(m)
    if occluder is not None:
        oa = torch.from_numpy(bank["albedo"][occluder]).permute(2, 0, 1).float() / 255
        om = torch.from_numpy(bank["mask"][occluder]).float()[None]
        dy, dx = [int(_u(g, -size // 2, size // 2)) for _ in range(2)]
        oa = torch.roll(oa, (dy, dx), (1, 2))[sl]
        om = torch.roll(om, (dy, dx), (1, 2))[sl]
        occ = om
        real = om * srgb_decode(oa) * _u(g, 0.3, 1.2) + (1 - om) * real
    # camera: white balance, exposure, gamma, blur, noise, 8 bits
    wb = torch.exp(0.25 * (torch.rand(3, 1, 1, generator=g) - 0.5) * 2)
    real = real * wb * _u(g, 0.6, 1.6)
    b = srgb_encode(real) ** _u(g, 0.8, 1.25)
    b = gaussian_blur(b, _u(g, 0.0, 1.5))
    b = b + _u(g, 0.003, 0.03) * torch.randn(b.shape, generator=g) + 0.01 * torch.randn(3, 1, 1, generator=g)
    b = (b.clamp(0, 1) * 255).round() / 255
    # warp: the pose error and the colour-depth offset, as a similarity with exact correspondence
    W, Wi = warp_similarity(g, crop, crop, max_shift=4.0, max_scale=0.08, max_rot_deg=6.0)
    B = apply_warp(b, W)
    # template: albedo (NeRF-soft, colour-jittered) over the frame's pixels at the same coordinates
    a = gaussian_blur(alb, _u(g, 0.0, 0.8))
    a = (a * (1 + 0.04 * torch.randn(3, 1, 1, generator=g)) + 0.02 * torch.randn(3, 1, 1, generator=g)).clamp(0, 1)
    A = m * a + (1 - m) * B
    visible = (m[0] > 0.5) & (occ[0] < 0.5)
    return A, B, visible, Wi


def make_batch(g: torch.Generator, bank: dict, n: int, crop: int):
    """`n` pairs of random views (an occluder pasted into a third of them)."""
    total = bank["albedo"].shape[0]
    out = []
    for _ in range(n):
        i = int(torch.randint(total, (), generator=g))
        occ = int(torch.randint(total, (), generator=g)) if _u(g, 0, 1) < 0.33 else None
        out.append(make_pair(g, bank, i, crop, occ))
    A = torch.stack([o[0] for o in out])
    B = torch.stack([o[1] for o in out])
    vis = torch.stack([o[2] for o in out])
    Wi = torch.from_numpy(np.stack([o[3] for o in out])).float()
    return A, B, vis, Wi
