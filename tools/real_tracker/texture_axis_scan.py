"""Independent check of a GT rotation about an object's long axis: renders the textured YCB mesh (pyrender,
ambient light) at the dataset's GT rotated about the axis through the centroid, and scores each angle by the
normalised cross-correlation of the high-passed render with the high-passed real colour image inside the object's
label; then jointly over angle x image shift of the real frame (+-8 px). Uses no tracker output.

usage: .venv/bin/python tools/real_tracker/texture_axis_scan.py VIDEO FRAME OBJECT   (YCB data: ../shared/ycb)
"""
import sys, numpy as np, scipy.io
from pathlib import Path
from PIL import Image
from scipy.ndimage import gaussian_filter
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from render_scripts import ycb, lighting
from render_scripts.pyrender_backend import PyrenderRenderer
root = Path(__file__).resolve().parents[3] / 'shared/ycb'; video, frame, obj = sys.argv[1], int(sys.argv[2]), sys.argv[3]
m = scipy.io.loadmat(root / f'data/{video}/{frame:06d}-meta.mat')
cls = ycb.class_index(root, obj)
k = list(np.asarray(m['cls_indexes']).reshape(-1)).index(cls)
T = np.eye(4); T[:3, :4] = m['poses'][:, :, k]
K = m['intrinsic_matrix'].copy(); K[0, 2] += 0.5; K[1, 2] += 0.5
mesh = ycb.load_object_mesh(root, obj)
pts = np.loadtxt(root / f'models/{obj}/points.xyz')
c = pts.mean(0); u, s, vt = np.linalg.svd(pts - c); axis = vt[0]
real = np.array(Image.open(root / f'data/{video}/{frame:06d}-color.png'))[:, :, :3].astype(float) / 255
lab = np.array(Image.open(root / f'data/{video}/{frame:06d}-label.png'))
r = PyrenderRenderer(640, 480); r.add_mesh(mesh, 1); r.set_lighting(lighting.preset('ambient'), None)
def rot(ax, a):
    ax = ax / np.linalg.norm(ax); Kx = np.array([[0, -ax[2], ax[1]], [ax[2], 0, -ax[0]], [-ax[1], ax[0], 0]])
    return np.eye(3) + np.sin(a) * Kx + (1 - np.cos(a)) * Kx @ Kx
def ncc(a, b, mask):
    a = a[mask]; b = b[mask]; a = a - a.mean(0); b = b - b.mean(0)
    return float((a * b).sum() / np.sqrt((a * a).sum() * (b * b).sum()))
# visible pixels: label says the object is there
mask = lab == cls
hp = lambda im: im - gaussian_filter(im, (4, 4, 0))
best = []
for deg in range(-40, 41, 5):
    Tr = T.copy()
    R = rot(axis, np.radians(deg))
    # rotate about the object's own axis through its centroid
    Tr[:3, :3] = T[:3, :3] @ R
    Tr[:3, 3] = T[:3, 3] + T[:3, :3] @ (c - R @ c)
    r.set_pose(0, Tr); out = r.render(K)
    rgb = (out['color'] if isinstance(out, dict) else out[0])[:, :, :3].astype(float) / 255
    m2 = mask & ((out['depth'] if isinstance(out, dict) else out[1]) > 0)
    best.append((deg, ncc(hp(gaussian_filter(rgb, (1, 1, 0))), hp(gaussian_filter(real, (1, 1, 0))), m2)))
print(obj, video, frame, "axis", np.round(axis, 3))
print(" ".join(f"{d:+d}:{v:.3f}" for d, v in best))
# joint search: rotation about the axis x image shift of the real frame
res = []
for deg in range(-30, 31, 5):
    Tr = T.copy(); R = rot(axis, np.radians(deg))
    Tr[:3, :3] = T[:3, :3] @ R; Tr[:3, 3] = T[:3, 3] + T[:3, :3] @ (c - R @ c)
    r.set_pose(0, Tr); out = r.render(K)
    rgb = (out['color'] if isinstance(out, dict) else out[0])[:, :, :3].astype(float) / 255
    d = (out['depth'] if isinstance(out, dict) else out[1])
    hr = hp(gaussian_filter(rgb, (1, 1, 0)))
    hq = hp(gaussian_filter(real, (1, 1, 0)))
    for dy in range(-8, 9, 1):
        for dx in range(-8, 9, 1):
            sh = np.roll(np.roll(hq, -dy, 0), -dx, 1)   # real pixel (x+dx, y+dy) compared with render (x, y)
            m2 = (d > 0) & np.roll(np.roll(mask, 0, 0), 0, 1)
            res.append((ncc(hr, sh, m2), deg, dx, dy))
res.sort(reverse=True)
print("best (ncc, deg, dx, dy):", [tuple(round(v, 3) for v in x) for x in res[:5]])
