"""The GT audit's measures and its check on a twin (used by :mod:`render_scripts.gt_refine`).

* :func:`fit_measures`: how well poses fit a clip's colour edges (px) and sensor depth (mm);
* :func:`summarise` / :func:`write_report`: original vs refined GT of real clips, the markdown audit;
* :func:`twin_check`: known errors injected into a twin's GT, refined, and what is left of them.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from . import cameras, ycb
from .gt_observe import EdgeMap, MeshContour, SceneRenderer
from .gt_refine import (Clip, Settings, State, _tukey, colour_pixels, colour_project, exp_so3, load_clip, log_so3,
                        refine_clip, rot_deg, static_decomposition)


def symmetry_axis(mesh_vertices: np.ndarray, points: np.ndarray, tol_m: float = 0.002):
    """The axis (unit vector, through the centroid of ``points``) about which the object's shape is rotationally
    symmetric, or None: a principal axis of ``points`` such that ``points`` turned by 30, 90 and 150 deg about it
    are within ``tol_m`` (mean nearest-vertex distance) of the mesh as closely as the unturned points are."""
    from scipy.spatial import cKDTree
    tree = cKDTree(mesh_vertices)
    c = points.mean(0)
    base = tree.query(points)[0].mean()
    _, V = np.linalg.eigh(np.cov((points - c).T))
    for a in V.T:
        worst = max(tree.query((points - c) @ exp_so3(np.radians(ang) * a).T + c)[0].mean()
                    for ang in (30, 90, 150))
        if worst <= base + tol_m:
            return a
    return None


def fit_measures(clip: Clip, meshes, T: np.ndarray, reg, trunc: float = 8.0, canny=(30, 80), erode: int = 3,
                 edge_maps=None):
    """Per object: the edge fit (mean truncated / median px, n) and the depth fit (median |dz| mm, n), pooled over
    the clip's frames, of poses ``T[f, o]`` under the colour registration ``reg`` (see :func:`colour_project`).

    Edge fit: the distance (px) to the nearest colour edge (:class:`EdgeMap`) of every outline pixel
    (:func:`edge_fit.own_outline`) mapped into the colour image; depth fit: |rendered - sensor depth| on the
    visible mask eroded by ``erode`` px where the sensor has depth."""
    import cv2
    from scipy.ndimage import map_coordinates
    from . import edge_fit
    r = SceneRenderer(meshes, clip.shape[1], clip.shape[0])
    e = {o: [] for o in range(len(clip.objects))}
    d = {o: [] for o in range(len(clip.objects))}
    try:
        for f in range(len(clip.frames)):
            dist = (edge_maps[f] if edge_maps else EdgeMap(clip.color[f], canny)).dist
            _, depth, label, _ = r.render(clip.K, T[f])
            for o in range(len(clip.objects)):
                ys, xs = np.nonzero(edge_fit.own_outline(label, depth, o + 1))
                if len(ys):
                    uc = colour_pixels(clip.K, reg, np.stack([xs, ys], 1).astype(float))
                    e[o].append(map_coordinates(dist, [uc[:, 1], uc[:, 0]], order=1, mode="nearest"))
                m = cv2.erode((label == o + 1).astype(np.uint8), np.ones((2 * erode + 1,) * 2, np.uint8)) > 0
                m &= clip.depth[f] > 0
                d[o].append(1000 * np.abs(depth[m] - clip.depth[f][m]))
    finally:
        r.close()
    out = {}
    for o, name in enumerate(clip.objects):
        ee = np.concatenate(e[o]) if e[o] else np.zeros(0)
        dd = np.concatenate(d[o]) if d[o] else np.zeros(0)
        out[name] = {"edge_mean_trunc_px": float(np.minimum(ee, trunc).mean()) if ee.size else None,
                     "edge_median_px": float(np.median(ee)) if ee.size else None, "edge_n": int(ee.size),
                     "depth_median_mm": float(np.median(dd)) if dd.size else None, "depth_n": int(dd.size)}
    return out


def pose_change(Ta: np.ndarray, Tb: np.ndarray, centre: np.ndarray):
    """(rotation deg, translation mm of ``centre``) between two object poses."""
    dr = rot_deg(Tb[:3, :3] @ Ta[:3, :3].T)
    dt = 1000 * np.linalg.norm((Tb[:3, :3] - Ta[:3, :3]) @ centre + Tb[:3, 3] - Ta[:3, 3])
    return dr, dt


def summarise(clip: Clip, meshes, root: Path, st: State, info: dict, settings: Settings) -> dict:
    """Corrections and fit measures, original vs refined, of one refined clip (what ``refine.json`` holds)."""
    T_ref = st.T_cam_obj()
    start = info["start"]
    maps = [EdgeMap(c, settings.canny) for c in clip.color]
    before = fit_measures(clip, meshes, clip.T, np.zeros(4), canny=settings.canny, edge_maps=maps)
    offset_only = fit_measures(clip, meshes, clip.T, st.reg, canny=settings.canny, edge_maps=maps)
    after = fit_measures(clip, meshes, T_ref, st.reg, canny=settings.canny, edge_maps=maps)
    objs = {}
    for o, name in enumerate(clip.objects):
        pts = ycb.load_points(root, name)
        c = pts.mean(0)
        ax = symmetry_axis(meshes[o].vertices, pts)
        ch = np.array([pose_change(clip.T[k, o], T_ref[k, o], c) for k in range(len(clip.frames))])
        Rw = st.Rw[o] @ start.Rw[o].T
        w = log_so3(Rw)
        objs[name] = {
            "world_rotation_correction_deg": rot_deg(Rw),
            "world_rotation_correction_axis_cam1": (w / max(np.linalg.norm(w), 1e-12)).tolist(),
            "world_translation_correction_mm_cam1": (1000 * (st.Rw[o] @ c + st.tw[o] - start.Rw[o] @ c
                                                             - start.tw[o])).tolist(),
            "T_cam_obj_change_deg_median": float(np.median(ch[:, 0])),
            "T_cam_obj_change_deg_max": float(ch[:, 0].max()),
            "T_cam_obj_change_mm_median": float(np.median(ch[:, 1])),
            "T_cam_obj_change_mm_max": float(ch[:, 1].max()),
            "symmetric_axis": None if ax is None else ax.tolist(),
            "world_axis_tilt_deg": None if ax is None else float(np.degrees(np.arccos(np.clip(
                (st.Rw[o] @ ax) @ (start.Rw[o] @ ax), -1, 1)))),
            "before": before[name], "offset_only": offset_only[name], "after": after[name]}
    cams = []
    for k in range(len(clip.frames)):
        D = np.linalg.inv(start.T_cam_world()[k]) @ st.T_cam_world()[k]
        cams.append({"frame": clip.frames[k], "rotation_deg": rot_deg(D[:3, :3]),
                     "translation_mm": float(1000 * np.linalg.norm(D[:3, 3]))})

    def accel(Cw):
        if len(Cw) < 3:
            return None
        cen = np.array([-C[:3, :3].T @ C[:3, 3] for C in Cw])
        return float(np.median(1000 * np.linalg.norm(cen[2:] - 2 * cen[1:-1] + cen[:-2], axis=1)))
    per_frame = per_frame_offsets(clip, meshes, T_ref, st.reg, settings, maps)
    return {"video": clip.video, "source": clip.source, "frames": clip.frames, "objects": objs,
            "colour_registration": {"offset_px": st.off.tolist(), "scale": float(st.reg[2]),
                                    "roll_deg": float(np.degrees(st.reg[3])),
                                    "mean_shift_at_objects_px": np.mean([p["shift_at_objects_px"] for p in per_frame],
                                                                        0).tolist()},
            "per_frame_offset_px": [p["offset_px"] for p in per_frame], "cameras": cams,
            "camera_accel_mm_median": {"original": accel(start.T_cam_world()), "refined": accel(st.T_cam_world())},
            "start_offset_px": info["start_offset_px"], "static_residual_mm": info["static_residual_mm"],
            "static_residual_deg": info["static_residual_deg"], "iterations": info["history"],
            "seconds": info["seconds"], "settings": settings.as_dict()}


def per_frame_offsets(clip: Clip, meshes, T: np.ndarray, reg, settings: Settings, edge_maps=None) -> list:
    """Per frame: ``offset_px``, the colour offset fitted on the frame alone with the poses held at ``T`` and the
    scale and roll at ``reg`` (outline points, 3 px truncation, Tukey): how constant the registration is within the
    clip; and ``shift_at_objects_px``, the mean over the objects' outline points of colour pixel - GT pixel under
    ``reg`` (the registration as one image shift where the objects are)."""
    K = clip.K
    r = SceneRenderer(meshes, clip.shape[1], clip.shape[0])
    contours = [MeshContour(m.vertices, m.faces) for m in meshes]
    out = []
    try:
        for f in range(len(clip.frames)):
            em = edge_maps[f] if edge_maps else EdgeMap(clip.color[f], settings.canny)
            _, depth, label, _ = r.render(K, T[f])
            Zs, ns = [], []
            for o, mc in enumerate(contours):
                X, n2, _ = mc.samples(T[f, o], K, label, depth, o + 1)
                Zs.append(X @ T[f, o, :3, :3].T + T[f, o, :3, 3])
                ns.append(n2)
            Z, n = np.concatenate(Zs), np.concatenate(ns)
            rg = np.asarray(reg, float).copy()
            shift = (colour_project(K, Z, rg)[0] - colour_project(K, Z, np.zeros(4))[0]).mean(0)
            for _ in range(6):
                uc = colour_project(K, Z, rg)[0]
                ok, e, g, dist, _ = em.associate(uc)
                ok &= (dist <= 3.0) & (np.abs(np.sum(g * n, 1)) > np.cos(np.radians(45)))
                rr = np.sum(g[ok] * (uc[ok] - e[ok]), 1)
                w, _ = _tukey(rr / settings.sigma_outline_px)
                A = (g[ok] * w[:, None]).T @ g[ok]
                rg[:2] -= np.linalg.solve(A + 1e-9 * np.eye(2), (g[ok] * w[:, None]).T @ rr)
            out.append({"offset_px": rg[:2].tolist(), "shift_at_objects_px": shift.tolist()})
    finally:
        r.close()
    return out


def _f(v, p=2):
    return "–" if v is None else f"{v:.{p}f}"


def _pct(v):
    return "–" if v is None else f"{100 * v:.0f} %"


def write_report(path: Path, summaries: list, command: str, twin_checks: list | None = None) -> None:
    """The markdown audit (``results/gt_audit.md``): the twin checks, then original vs refined GT per real clip."""
    vids = ", ".join(s["video"] for s in summaries)
    L = [f"# GT audit of the real YCB-Video clips {vids}: made on the real frames with `{command}`", ""]
    L += ["The dataset's GT (`-meta.mat`) is the standard and stays so; the refined GT is a second reference, "
          "written beside the run (`<out>/<video>/NNNNNN-gt.json`, format in the module doc of "
          "`render_scripts/gt_refine.py`), never over the data. Each clip is refined jointly over its frames: one "
          "world pose per object, one camera pose per frame, and the colour-depth registration of the video (the "
          "colour camera = the depth / GT camera with its principal point moved by an offset, its focal lengths "
          "scaled and turned by a roll about the optical axis), against the colour image's edges (object outlines "
          "and the model texture's edges), the sensor depth (occluding edges and surfaces) and a smooth camera "
          "path; never against a tracker's estimate.", "",
          "Measures (the same for original and refined GT): *edge fit* = distance (px) from each object's visible "
          "outline pixels, mapped into the colour image by the registration, to the nearest colour edge, mean "
          "truncated at 8 px and median, pooled over the frames; *depth fit* = median |rendered − sensor depth| "
          "(mm) on the visible mask eroded by 3 px. *Before* = original GT, colour taken as registered to it; "
          "*registration only* = original GT with the refined registration; *after* = refined GT and registration.",
          ""]
    if twin_checks:
        L += ["## Validation on twins of the same frames", "",
              "A twin of each clip's frames (`render_scripts/twin.py`: the dataset's GT as the truth, sensor model, "
              "shading) with known errors injected into its GT: the colour image shifted by an offset, every "
              "object's world pose turned and moved, every frame's camera jittered; refined as the real clips are. "
              "Left: the worst over objects and frames of the error of the object's centre (mm), of its rotation "
              "(deg; for a shape symmetric about an axis, the axis's direction) and of PRJ (px), and the offset's "
              "error; scale and roll are 0 in truth.", "",
              "| video | frames | injected: offset px; objects; cameras per axis | start: mm / deg | left: mm / deg / "
              "PRJ px | offset found (error) px | scale %, roll deg found | depth edges matched | bounds | result |",
              "|---|---|---|---|---|---|---|---|---|---|"]
        for c in twin_checks:
            inj, rg, b = c["injected"], c["registration_found"], c.get("bounds_mm_deg_px", [1.0, 0.3, 0.5])
            bw = [max(v[k] for v in c["before"].values()) for k in ("trans_mm_max", "rot_deg_max")]
            aw = [max(v[k] for v in c["after"].values()) for k in ("trans_mm_max", "rot_deg_max", "prj_px_max")]
            L.append(f"| {c['video']} | {c['frames'][0]}–{c['frames'][-1]} | ({inj['offset_px'][0]:+.1f}, "
                     f"{inj['offset_px'][1]:+.1f}); {inj['object_rot_deg']:g} deg, {inj['object_trans_mm']:g} mm; "
                     f"{inj['frame_deg']:g} deg, {inj['frame_mm']:g} mm | {bw[0]:.1f} / {bw[1]:.2f} | "
                     f"{aw[0]:.2f} / {aw[1]:.2f} / {aw[2]:.2f} | ({rg['offset_px'][0]:+.2f}, "
                     f"{rg['offset_px'][1]:+.2f}) ({c['offset_error_px']:.2f}) | {100 * rg['scale']:+.3f}, "
                     f"{rg['roll_deg']:+.3f} | {_pct(c.get('depth_edges_matched'))} | "
                     f"{b[0]:g} mm, {b[1]:g} deg, {b[2]:g} px | {'pass' if c.get('pass') else 'FAIL'} |")
        L += ["", "Per object (max over the frames, left after refinement):", "",
              "| video | object | mm | deg | PRJ px |", "|---|---|---|---|---|"]
        for c in twin_checks:
            for name, a in c["after"].items():
                L.append(f"| {c['video']} | {name}{' (symmetric)' if a['symmetric'] else ''} | "
                         f"{a['trans_mm_max']:.3f} | {a['rot_deg_max']:.3f} | {a['prj_px_max']:.3f} |")
        L += ["", "Commands: " + "; ".join(f"`{c['command']}`" for c in twin_checks if c.get("command")), ""]
    L += ["## Colour-depth registration of the real clips", "",
          "Offset = where the colour image shows what the depth / GT camera sees at its principal point (colour "
          "pixel = GT pixel + offset near the image centre); scale and roll of the colour camera against the "
          "depth / GT camera; *mean shift at the objects* = the registration as one image shift where the objects "
          "are. *Start*: the integer shift that best puts the original GT's outlines on the colour edges (the "
          "search that starts the refinement). Per-frame offsets: the offset refitted on each frame alone with "
          "everything else held. What tells the offset apart from a common sideways shift of every object is the "
          "depth image: its occluding edges, and surfaces seen at a slant; *depth edges matched* is the share of "
          "the outline points (those on surfaces not seen edge-on) that found a sensor depth edge in the last "
          "iteration.", "",
          "| video | frames | start shift px | offset (du, dv) px | scale % | roll deg | "
          "mean shift at the objects px | per-frame offsets: du, dv range | depth edges matched | "
          "camera accel. median, original → refined (mm/frame²) | run time |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in summaries:
        pf = np.array(s["per_frame_offset_px"])
        acc = s["camera_accel_mm_median"]
        rg = s["colour_registration"]
        so = s.get("start_offset_px", [0, 0])
        de = s["iterations"][-1]["terms"].get("depth_edge", {}).get("associated") if s["iterations"] else None
        L.append(f"| {s['video']} | {s['frames'][0]}–{s['frames'][-1]} | ({so[0]:+.0f}, {so[1]:+.0f}) | "
                 f"({rg['offset_px'][0]:+.2f}, {rg['offset_px'][1]:+.2f}) | {100 * rg['scale']:+.2f} | "
                 f"{rg['roll_deg']:+.2f} | ({rg['mean_shift_at_objects_px'][0]:+.2f}, "
                 f"{rg['mean_shift_at_objects_px'][1]:+.2f}) | {pf[:, 0].min():+.2f}…{pf[:, 0].max():+.2f}, "
                 f"{pf[:, 1].min():+.2f}…{pf[:, 1].max():+.2f} | {_pct(de)} | "
                 f"{_f(acc['original'])} → {_f(acc['refined'])} | {s['seconds']:.0f} s |")
    L += ["", "## Per object: correction and fit, original → refined", "",
          "Correction of the object's world pose (world = the first frame's camera): rotation (deg) and "
          "translation of its centre (mm; x right, y down, z forward); and the change of `T_cam_obj` over the "
          "frames (median / max), cameras included. A shape symmetric about an axis (*symmetric*) shows its axis's "
          "turn too: its turn about the axis is seen only through its print. Edge fit: before → registration only "
          "→ after; depth fit: before → after.", "",
          "| video | object | world rotation deg | world translation mm (x, y, z) | T_cam_obj change deg med / max | "
          "mm med / max | edge mean px | edge median px | depth median mm |", "|---|---|---|---|---|---|---|---|---|"]
    for s in summaries:
        for name, o in s["objects"].items():
            t = o["world_translation_correction_mm_cam1"]
            b, x, a = o["before"], o["offset_only"], o["after"]
            rot = f"{o['world_rotation_correction_deg']:.2f}"
            if o["symmetric_axis"] is not None:
                rot += f" (axis {o['world_axis_tilt_deg']:.2f})"
            L.append(f"| {s['video']} | {name}{' (symmetric)' if o['symmetric_axis'] is not None else ''} | {rot} | "
                     f"{np.linalg.norm(t):.1f} ({t[0]:+.1f}, {t[1]:+.1f}, {t[2]:+.1f}) | "
                     f"{o['T_cam_obj_change_deg_median']:.2f} / {o['T_cam_obj_change_deg_max']:.2f} | "
                     f"{o['T_cam_obj_change_mm_median']:.1f} / {o['T_cam_obj_change_mm_max']:.1f} | "
                     f"{_f(b['edge_mean_trunc_px'])} → {_f(x['edge_mean_trunc_px'])} → "
                     f"{_f(a['edge_mean_trunc_px'])} | "
                     f"{_f(b['edge_median_px'])} → {_f(x['edge_median_px'])} → {_f(a['edge_median_px'])} | "
                     f"{_f(b['depth_median_mm'])} → {_f(a['depth_median_mm'])} |")
    L += ["", "## Per-frame camera corrections", "",
          "| video | rotation deg median / max | translation mm median / max |", "|---|---|---|"]
    for s in summaries:
        r = np.array([c["rotation_deg"] for c in s["cameras"][1:]] or [0.0])
        t = np.array([c["translation_mm"] for c in s["cameras"][1:]] or [0.0])
        L.append(f"| {s['video']} | {np.median(r):.3f} / {r.max():.3f} | {np.median(t):.2f} / {t.max():.2f} |")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(L) + "\n")


# ---------------------------------------------------------------------------------------- twin check

def inject_errors(clip: Clip, offset, rot_deg_: float, trans_mm: float, frame_deg: float, frame_mm: float,
                  seed: int):
    """(shifted colour images, perturbed T (F, N, 4, 4)): the twin's truth with the errors of the module doc."""
    import cv2
    rng = np.random.default_rng(seed)
    C, W, _, _ = static_decomposition(clip.T)
    Wp = W.copy()
    for o in range(len(W)):
        a = rng.normal(size=3)
        Wp[o, :3, :3] = exp_so3(np.radians(rot_deg_) * a / np.linalg.norm(a)) @ W[o, :3, :3]
        b = rng.normal(size=3)
        Wp[o, :3, 3] = W[o, :3, 3] + trans_mm / 1000 * b / np.linalg.norm(b)
    Cp = C.copy()
    for f in range(len(C)):
        Cp[f, :3, :3] = exp_so3(np.radians(frame_deg) * rng.normal(size=3)) @ C[f, :3, :3]
        Cp[f, :3, 3] = C[f, :3, 3] + frame_mm / 1000 * rng.normal(size=3)
    T = np.einsum("fij,ojk->foik", Cp, Wp)
    M = np.array([[1.0, 0.0, offset[0]], [0.0, 1.0, offset[1]]])
    h, w = clip.shape
    color = np.stack([cv2.warpAffine(c, M, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
                      for c in clip.color])
    return color, T


def pose_errors(clip: Clip, meshes, root: Path, T_true: np.ndarray, T_est: np.ndarray) -> dict:
    """Per object, max and median over the frames: the translation error of the object's centre (the mean of
    ``points.xyz``, mm); the rotation error (deg; for a shape rotationally symmetric about an axis,
    :func:`symmetry_axis`, the angle between the true and estimated axes, since nothing observes the turn about
    it); and PRJ, the mean distance (px) between the projections of ``points.xyz`` at the true and estimated
    poses (symmetric shapes: to the nearest projected true point)."""
    from scipy.spatial import cKDTree
    K = clip.K
    out = {}
    for o, name in enumerate(clip.objects):
        pts = ycb.load_points(root, name)
        c = pts.mean(0)
        ax = symmetry_axis(meshes[o].vertices, pts)
        rs, ts, prj = [], [], []
        for k in range(len(clip.frames)):
            A, B = T_true[k, o], T_est[k, o]
            ts.append(1000 * np.linalg.norm(B[:3, :3] @ c + B[:3, 3] - A[:3, :3] @ c - A[:3, 3]))
            ua, ub = (cameras.project(K, T, pts) for T in (A, B))
            if ax is None:
                rs.append(rot_deg(B[:3, :3] @ A[:3, :3].T))
                prj.append(float(np.linalg.norm(ua - ub, axis=1).mean()))
            else:
                rs.append(float(np.degrees(np.arccos(np.clip((A[:3, :3] @ ax) @ (B[:3, :3] @ ax), -1, 1)))))
                prj.append(float(cKDTree(ua).query(ub)[0].mean()))
        out[name] = {"symmetric": ax is not None, "trans_mm_max": float(max(ts)),
                     "trans_mm_median": float(np.median(ts)),
                     "rot_deg_max": float(max(rs)), "rot_deg_median": float(np.median(rs)),
                     "prj_px_max": float(max(prj)), "prj_px_median": float(np.median(prj))}
    return out


def twin_check(root: Path, video: str, frames: str, twin_dir: Path, offset=(-3.4, 2.6), rot_deg_: float = 3.0,
               trans_mm: float = 3.0, frame_deg: float = 0.1, frame_mm: float = 0.7, seed: int = 0,
               settings: Settings | None = None, max_texture: int = 256, log=None) -> dict:
    """Render (or reuse) a twin of ``video`` ``frames``, inject errors, refine, and measure what is left."""
    from . import twin
    settings = settings or Settings()
    argv = ["--video", video, "--frames", frames, "--out", str(twin_dir), "--ycb-root", str(root),
            "--max-texture", str(max_texture), "--quiet"]
    if twin.main(argv) != 0:
        raise ycb.DataError(f"twin: rendering {video} {frames} into {twin_dir} failed")
    clip = load_clip(Path(twin_dir) / "data" / video, root, frames)
    meshes = [ycb.load_object_mesh(root, o, max_texture=max_texture) for o in clip.objects]
    color, T_init = inject_errors(clip, offset, rot_deg_, trans_mm, frame_deg, frame_mm, seed)
    truth = clip.T
    work = Clip(clip.video, clip.frames, clip.K, clip.objects, clip.cls, color, clip.depth, T_init, clip.source)
    st, info = refine_clip(work, meshes, settings, log=log)
    before = pose_errors(clip, meshes, root, truth, T_init)
    after = pose_errors(clip, meshes, root, truth, st.T_cam_obj())
    return {"video": video, "frames": clip.frames, "twin": str(twin_dir),
            "injected": {"offset_px": list(offset), "object_rot_deg": rot_deg_, "object_trans_mm": trans_mm,
                         "frame_deg": frame_deg, "frame_mm": frame_mm, "seed": seed},
            "registration_found": {"offset_px": st.off.tolist(), "scale": float(st.reg[2]),
                                   "roll_deg": float(np.degrees(st.reg[3]))},
            "offset_error_px": float(np.linalg.norm(st.off - np.asarray(offset))),
            "before": before, "after": after, "seconds": info["seconds"], "iterations": len(info["history"]),
            "depth_edges_matched": info["history"][-1]["terms"].get("depth_edge", {}).get("associated")}
