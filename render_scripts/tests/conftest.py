"""Shared fixtures of the render_scripts tests: small synthetic meshes with known geometry, the YCB root.

Exactness tests render tiny images (<= 96 x 72); only the real-data twin tests render 640 x 480.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

from render_scripts import ycb  # noqa: E402
from render_scripts.testing import missing_data  # noqa: E402,F401


def box_mesh(half, texture=None, color=(0.8, 0.8, 0.8)) -> ycb.ObjectMesh:
    """Axis-aligned box centred at the origin with half sizes ``half`` (flat-shaded, 24 vertices)."""
    hx, hy, hz = half
    verts, faces, normals, uvs = [], [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            u_ax, v_ax = [a for a in range(3) if a != axis]
            corners = []
            for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = np.zeros(3)
                p[axis] = sign
                p[u_ax] = su
                p[v_ax] = sv
                corners.append(p * np.array([hx, hy, hz]))
            base = len(verts)
            verts += corners
            normals += [n] * 4
            uvs += [(0, 0), (1, 0), (1, 1), (0, 1)]
            tri = [(0, 1, 2), (0, 2, 3)]
            # outward winding: counter-clockwise seen from outside
            if np.dot(np.cross(corners[1] - corners[0], corners[2] - corners[0]), n) < 0:
                tri = [(0, 2, 1), (0, 3, 2)]
            faces += [(base + a, base + b, base + c) for a, b, c in tri]
    return ycb.ObjectMesh("box", np.array(verts), np.array(faces), np.array(normals),
                          uv=np.array(uvs, float) if texture is not None else None, texture=texture,
                          color=color)


def quad_mesh(corners, uv=None, texture=None, color=(0.8, 0.8, 0.8)) -> ycb.ObjectMesh:
    """Two-sided planar quad through 4 corners (in order)."""
    c = np.asarray(corners, float)
    n = np.cross(c[1] - c[0], c[2] - c[0])
    n /= np.linalg.norm(n)
    verts = np.concatenate([c, c])
    normals = np.concatenate([np.tile(n, (4, 1)), np.tile(-n, (4, 1))])
    faces = np.array([[0, 1, 2], [0, 2, 3], [4, 6, 5], [4, 7, 6]])
    uvv = None if uv is None else np.concatenate([uv, uv]).astype(float)
    return ycb.ObjectMesh("quad", verts, faces, normals, uv=uvv, texture=texture, color=color)




@pytest.fixture(scope="session")
def ycb_root():
    try:
        return ycb.find_ycb_root()
    except ycb.DataError as e:
        missing_data(f"YCB data missing: {e}")
