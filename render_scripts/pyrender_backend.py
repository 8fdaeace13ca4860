"""pyrender (OpenGL via OSMesa) backend: colour, exact z-depth and per-object labels.

pyrender is used as a rasteriser only, in up to three unlit passes per frame:

1. ``FLAT`` with the textured meshes: the albedo (texel exactly, sRGB) and the depth buffer;
2. ``FLAT`` with twin meshes whose vertex colours are their normals in a *world* frame (only when
   there are directional lights or normals are asked for): one rotation ``R_cam_world`` brings
   them into the camera. Meshes are static in the world (the object frame for training views, the
   reference camera for twins, where objects are static in YCB-Video; the sub-degree GT jitter of
   their relative poses is ignored for shading only -- geometry uses each mesh's own pose);
3. ``SEG``: which mesh each pixel sees (mesh index + 1), mapped to labels.

Shading is then done here in numpy, in linear RGB: ``albedo * (ambient + sum_i E_i / pi *
max(0, n . -d_i) * c_i)`` (for white lights through one 256 x 1024 lookup table of
(texel, shade quantised to 1/256)) (Lambert, the same model mitsuba's ``diffuse`` BSDF gives under a uniform
environment plus directional emitters; no shadows), encoded to sRGB. We do not use pyrender's
PBR shader: its ambient term comes out ~20x too dark on textured meshes under OSMesa
(measured: texel 136 -> 11 at ambient 1), and its lit pass costs 3x a flat one.

Exactness: pyrender's ``IntrinsicsCamera`` builds the OpenGL projection from (fx, fy, cx, cy) where
window pixel centres are at i + 0.5, so an OpenCV K is passed as ``cx + 0.5, cy + 0.5``; the image is
read top row first. The depth buffer is linearised by pyrender into z along the optical axis (not ray
length), sampled at pixel centres; 0 = no surface. Textures are the albedo with base colour factor
1.0 (never the MTL's Kd). Needs ``PYOPENGL_PLATFORM=osmesa`` (set here if unset) without a display.
"""
from __future__ import annotations

import os

import numpy as np

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

import pyrender  # noqa: E402

from pyrender.shader_program import ShaderProgram, ShaderProgramCache  # noqa: E402

from .cameras import CV_TO_GL, invert  # noqa: E402
from .ycb import ObjectMesh  # noqa: E402


def _srgb_encode(linear: np.ndarray) -> np.ndarray:
    """Linear 0..1 -> sRGB 0..1 (IEC 61966-2-1)."""
    linear = np.clip(linear, 0.0, 1.0)
    return np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * np.power(linear, 1 / 2.4) - 0.055)


def _srgb_decode(srgb: np.ndarray) -> np.ndarray:
    return np.where(srgb <= 0.04045, srgb / 12.92, np.power((srgb + 0.055) / 1.055, 2.4))


#: uint8 sRGB texel -> linear albedo (what pyrender's shader does to a base colour texture).
_LIN_FROM_SRGB8 = _srgb_decode(np.arange(256) / 255.0).astype(np.float32)
#: linear radiance quantised to 1/4095 -> uint8 sRGB.
_SRGB8_FROM_LIN = np.round(255 * _srgb_encode(np.arange(4096) / 4095.0)).astype(np.uint8)
#: (texel, shade) -> uint8 sRGB of lin(texel) * shade, shade = q / 256 for q in 0..1023.
_SHADE_LUT = np.round(255 * _srgb_encode(_LIN_FROM_SRGB8[:, None].astype(np.float64)
                                         * (np.arange(1024)[None, :] / 256.0))).astype(np.uint8).reshape(-1)


def _pyrender_mesh(mesh: ObjectMesh) -> pyrender.Mesh:
    """A pyrender mesh whose base colour is the texture with factor 1.0 (MTL Kd ignored on purpose).

    The factor must be given as floats: pyrender reads an all-int colour [1, 1, 1, 1] as 0..255
    and would dim the texture to 1/255.

    Untextured meshes get a 2x2 texture of their colour so every mesh takes the same shader path.
    """
    if mesh.texture is not None and mesh.uv is not None:
        texture, uv = mesh.texture, mesh.uv
    else:
        c = np.round(255 * _srgb_encode(np.asarray(mesh.color, float))).astype(np.uint8)
        texture = np.tile(c, (4, 4, 1))
        uv = np.full((len(mesh.vertices), 2), 0.5)
    # RGBA (opaque): 4 bytes per texel, so rows never hit GL's 4-byte unpack alignment (an RGB
    # texture whose width is not a multiple of 4 is read skewed).
    rgba = np.concatenate([texture, np.full(texture.shape[:2] + (1,), 255, np.uint8)], axis=2)
    tex = pyrender.Texture(source=rgba, source_channels="RGBA")
    mat = pyrender.MetallicRoughnessMaterial(baseColorTexture=tex, baseColorFactor=[1.0, 1.0, 1.0, 1.0],
                                             metallicFactor=0.0, roughnessFactor=1.0)
    prim = pyrender.Primitive(positions=mesh.vertices.astype(np.float32),
                              normals=mesh.normals.astype(np.float32),
                              texcoord_0=uv.astype(np.float32),
                              indices=mesh.faces.astype(np.uint32), material=mat)
    return pyrender.Mesh([prim], name=mesh.name)


def _normal_mesh(mesh: ObjectMesh, R_world_mesh: np.ndarray) -> pyrender.Mesh:
    """The same geometry with vertex colour = world-frame normal * 0.5 + 0.5 (for the FLAT normal pass)."""
    n = mesh.normals @ np.asarray(R_world_mesh, float).T
    n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    col = np.concatenate([0.5 * n + 0.5, np.ones((len(n), 1))], axis=1).astype(np.float32)
    mat = pyrender.MetallicRoughnessMaterial(baseColorFactor=[1.0, 1.0, 1.0, 1.0], metallicFactor=0.0,
                                             roughnessFactor=1.0)
    prim = pyrender.Primitive(positions=mesh.vertices.astype(np.float32), color_0=col,
                              indices=mesh.faces.astype(np.uint32), material=mat)
    return pyrender.Mesh([prim], name=mesh.name + "_normals")


class _OneContextProgramCache(ShaderProgramCache):
    """pyrender's shader cache keyed without the GL context id.

    Under OSMesa, ``OpenGL.contextdata.getContext()`` returns a new id at every ``make_current``,
    so pyrender's own cache misses on every draw: each frame recompiled ~20 shader programs
    (+50 ms) and leaked them (252 programs after 12 frames). A renderer owns one context, so the
    context id is not needed in the key.
    """

    def get_program(self, vertex_shader, fragment_shader, geometry_shader=None, defines=None):
        defines = defines or {}
        names = [os.path.basename(f) for f in (vertex_shader, fragment_shader, geometry_shader) if f]
        key = tuple(sorted([(n, 1) for n in names] + list(defines.items())))
        if key not in self._program_cache:
            vs, fs, gs = (os.path.join(self.shader_dir, f) if f else None
                          for f in (vertex_shader, fragment_shader, geometry_shader))
            self._program_cache[key] = ShaderProgram(vertex_shader=vs, fragment_shader=fs,
                                                     geometry_shader=gs, defines=defines)
        return self._program_cache[key]


class PyrenderRenderer:
    """A persistent pyrender scene: add meshes once, then move them and render many frames.

    Poses are OpenCV ``T_cam_obj`` per mesh; the camera sits at the pyrender world origin.
    """

    def __init__(self, width: int, height: int, znear: float = 0.01, zfar: float = 20.0):
        self.width, self.height = int(width), int(height)
        self.znear, self.zfar = znear, zfar
        self.scene = pyrender.Scene(bg_color=[0.0, 0.0, 0.0, 0.0], ambient_light=[0.0, 0.0, 0.0])
        self.renderer = pyrender.OffscreenRenderer(self.width, self.height)
        self.renderer._renderer._program_cache = _OneContextProgramCache()  # see the class doc
        # Draw order. pyrender sorts opaque meshes by their node's distance to the camera and leaves ties in the
        # order of a Python set, i.e. of memory addresses. Meshes that share a pose (a twin's table and wall) then
        # drew in an order that changed from run to run, and the pixels of their seam, at equal depth under
        # GL_LESS, took either surface's colour and normal (found as a single-pixel difference between two renders
        # of twin 0056 frame 18, which the sensor model's incidence term turned into a dropout or not). Ties now
        # go by the order the meshes were added: the first added wins an equal-depth pixel.
        self._draw_rank: dict = {}
        self.renderer._renderer._sorted_mesh_nodes = self._sorted_mesh_nodes
        self.nodes: list = []           # textured mesh nodes, in add order
        self.normal_nodes: list = []    # their normal-colour twins (hidden except in pass 2)
        self.labels: list[int] = []
        self.poses: list[np.ndarray] = []
        self.visible: list[bool] = []
        self.cam_node = None
        self.ambient = 1.0
        self.R_cam_world = np.eye(3)
        self.lights: list = []          # (direction in camera frame, irradiance * colour)
        self._seg_colors = [np.array([i + 1] * 3, np.uint8) for i in range(255)]

    def add_mesh(self, mesh: ObjectMesh, label: int, R_world_mesh: np.ndarray | None = None) -> int:
        """Add a mesh with a label (0 = not an object, e.g. table); returns its index (< 255).

        ``R_world_mesh``: the mesh's (static) orientation in the world frame of the lights, used
        for shading normals only (default identity: the mesh frame is the world).
        """
        if len(self.nodes) >= 254:
            raise ValueError("PyrenderRenderer: at most 254 meshes")
        node = self.scene.add(_pyrender_mesh(mesh), pose=np.eye(4))
        nnode = self.scene.add(_normal_mesh(mesh, np.eye(3) if R_world_mesh is None else R_world_mesh),
                               pose=np.eye(4))
        nnode.mesh.is_visible = False
        self._draw_rank[node] = len(self._draw_rank)
        self._draw_rank[nnode] = len(self._draw_rank)
        self.nodes.append(node)
        self.normal_nodes.append(nnode)
        self.labels.append(int(label))
        self.poses.append(np.eye(4))
        self.visible.append(True)
        return len(self.nodes) - 1

    def _sorted_mesh_nodes(self, scene):
        """pyrender's draw order (opaque before transparent, far to near), ties broken by add order."""
        cam = scene.get_pose(scene.main_camera_node)[:3, 3]
        rank = self._draw_rank
        return sorted(scene.mesh_nodes, key=lambda n: (bool(n.mesh.is_transparent),
                                                      -float(np.linalg.norm(scene.get_pose(n)[:3, 3] - cam)),
                                                      rank.get(n, len(rank))))

    def set_pose(self, i: int, T_cam_obj: np.ndarray) -> None:
        # pyrender world = OpenGL camera frame: p_gl = CV_TO_GL @ T_cam_obj @ p_obj
        self.poses[i] = np.asarray(T_cam_obj, float)
        self.scene.set_pose(self.nodes[i], CV_TO_GL @ T_cam_obj)
        self.scene.set_pose(self.normal_nodes[i], CV_TO_GL @ T_cam_obj)

    def set_visible(self, i: int, visible: bool) -> None:
        self.visible[i] = bool(visible)
        self.nodes[i].mesh.is_visible = bool(visible)

    def set_lighting(self, spec: dict, R_cam_world: np.ndarray | None = None) -> None:
        """Apply a :mod:`lighting` spec given in the world frame; ``R_cam_world`` rotates the world
        (light directions and the meshes' world normals) into the current camera. Call per frame."""
        self.ambient = float(spec.get("ambient", 0.0))
        R = np.eye(3) if R_cam_world is None else np.asarray(R_cam_world)
        self.R_cam_world = R
        self.lights = []
        for d in spec.get("directional", []):
            dir_cam = R @ np.asarray(d["direction"], float)
            e = float(d["intensity"]) * np.asarray(d.get("color", [1, 1, 1]), float)
            self.lights.append((dir_cam / np.linalg.norm(dir_cam), e))

    def set_camera(self, K: np.ndarray) -> None:
        cam = pyrender.IntrinsicsCamera(fx=K[0, 0], fy=K[1, 1], cx=K[0, 2] + 0.5, cy=K[1, 2] + 0.5,
                                        znear=self.znear, zfar=self.zfar)
        if self.cam_node is not None:
            self.scene.remove_node(self.cam_node)
        self.cam_node = self.scene.add(cam, pose=np.eye(4))

    def _ids(self):
        seg_map = {n: self._seg_colors[i] for i, n in enumerate(self.nodes) if self.visible[i]}
        seg, _ = self.renderer.render(self.scene, flags=pyrender.RenderFlags.SEG, seg_node_map=seg_map)
        return seg[..., 0]

    def _normals_cam(self, depth):
        """Camera-frame normals (H, W, 3), unit to 8-bit precision; 0 where no mesh."""
        for i, n in enumerate(self.nodes):
            n.mesh.is_visible = False
            self.normal_nodes[i].mesh.is_visible = self.visible[i]
        col, _ = self.renderer.render(self.scene, flags=pyrender.RenderFlags.FLAT)
        for i, n in enumerate(self.nodes):
            n.mesh.is_visible = self.visible[i]
            self.normal_nodes[i].mesh.is_visible = False
        # colour c = 255 (n_world / 2 + 1/2)  ->  n_cam = R_cam_world n_world; 0 where no surface.
        # Written channel by channel: tiny-matrix matmuls on 300k rows go through BLAS and were
        # 5-10x slower (and multi-threaded) on our shared machines.
        R = self.R_cam_world.astype(np.float32)
        c = [col[..., k].astype(np.float32) * np.float32(2.0 / 255.0) - np.float32(1.0) for k in range(3)]
        n_cam = np.empty(col.shape, np.float32)
        for r in range(3):
            n_cam[..., r] = R[r, 0] * c[0] + R[r, 1] * c[1] + R[r, 2] * c[2]
        n_cam[depth <= 0] = 0.0
        return n_cam

    def render(self, K: np.ndarray, with_labels: bool = True, with_normals: bool = False):
        """Returns ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 z metres, ``label`` (H, W) uint8.

        ``label`` is None when ``with_labels`` is False. With ``with_normals`` a fourth item, the
        camera-frame normals (H, W, 3), is returned.
        """
        self.set_camera(K)
        albedo, depth = self.renderer.render(self.scene, flags=pyrender.RenderFlags.FLAT)
        normals = self._normals_cam(depth) if (self.lights or with_normals) else None
        if self.ambient == 1.0 and not self.lights:
            rgb = albedo
        elif all(np.ptp(e) == 0 for _, e in self.lights):
            # white lights: shade is one number per pixel -> rgb = LUT[texel, round(256 shade)]
            shade = np.full(depth.shape, np.float32(self.ambient), np.float32)
            for d, e in self.lights:
                d = d.astype(np.float32)
                cos = -(normals[..., 0] * d[0] + normals[..., 1] * d[1] + normals[..., 2] * d[2])
                shade += np.maximum(cos, np.float32(0.0)) * np.float32(e[0] / np.pi)
            q = np.minimum(shade * np.float32(256.0) + np.float32(0.5), np.float32(1023)).astype(np.uint32)
            rgb = _SHADE_LUT[albedo.astype(np.uint32) * 1024 + q[..., None]]
        else:
            D = np.stack([d for d, _ in self.lights]).astype(np.float32)         # (L, 3)
            E = np.stack([e for _, e in self.lights]).astype(np.float32) / np.float32(np.pi)
            cos = np.maximum(normals.reshape(-1, 3) @ -D.T, np.float32(0.0))      # (HW, L)
            shade = (cos @ E).reshape(depth.shape + (3,)) + np.float32(self.ambient)
            lin = _LIN_FROM_SRGB8[albedo] * shade
            idx = np.minimum(lin * np.float32(4095) + np.float32(0.5), np.float32(4095)).astype(np.int32)
            rgb = _SRGB8_FROM_LIN[idx]
        label = None
        if with_labels:
            lut = np.array([0] + self.labels + [0] * (255 - len(self.labels)), np.uint8)
            label = lut[self._ids()]
        out = (np.ascontiguousarray(rgb), np.ascontiguousarray(depth, dtype=np.float32), label)
        return out + (normals,) if with_normals else out

    def close(self):
        self.renderer.delete()


def render_single(mesh: ObjectMesh, K, T_cam_obj, width, height, lighting: dict):
    """One view of one mesh (convenience for tests)."""
    r = PyrenderRenderer(width, height)
    r.add_mesh(mesh, 1)
    r.set_pose(0, T_cam_obj)
    R = T_cam_obj[:3, :3] if lighting.get("frame") == "object" else None
    r.set_lighting(lighting, R)
    out = r.render(K)
    r.close()
    return out


__all__ = ["PyrenderRenderer", "render_single", "invert"]
