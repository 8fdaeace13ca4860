"""PixTrack-rs from Python: NeRF-template 6-DoF object tracking over numpy arrays.

The tracker is the one of ``pixtrack eval --method pixtrack`` (the same inputs give the same poses), driven one
frame at a time::

    import pixtrack
    f = pixtrack.ycb.load_frame("../shared/ycb", "0001", 1)
    tracker = pixtrack.Tracker("work/objects/006_mustard_bottle", f["K"], mode="rgbd")
    tracker.reset(f["poses"]["006_mustard_bottle"])
    T, info = tracker.track(f["rgb"], f["depth"])

Modules: :mod:`pixtrack.metrics` (ADD, ADD-S, PRJ, rotation and translation errors), :mod:`pixtrack.ycb`
(YCB-Video frames). Conventions: ``T_cam_obj`` 4x4 float64 in metres (object -> OpenCV camera), ``K`` 3x3
float64 with pixel (0, 0) the centre of the top-left pixel, colour (H, W, 3) uint8, depth (H, W) float32 metres
with 0 = no measurement. Errors of the libraries raise :class:`PixTrackError` with the command line's message;
arrays of the wrong shape, dtype or memory layout raise ``ValueError``.
"""

import json
import os

from . import _native, metrics, ycb
from ._native import BUILD, PixTrackError, __version__

__all__ = ["Tracker", "render", "metrics", "ycb", "PixTrackError", "BUILD", "__version__"]


class Tracker:
    """One object tracked frame after frame by PixTrack (feature-metric alignment against its template).

    ``asset_dir`` is a NeRF asset folder (``work/objects/<object>``, made by ``make nerf OBJ=<object>``: the
    paper's template) or a YCB model folder (``<ycb root>/models/<object>``: the textured-mesh template).
    ``K`` is the camera (3x3 float64), ``mode`` ``"rgbd"`` (colour and depth) or ``"rgb"``. Keyword arguments
    are fields of the method's configuration (``harness::pixtrack::PixTrackConfig``, as ``pixtrack eval
    --method-json``), merged field by field into its defaults, e.g. ``velocity_factor=0.5`` or
    ``align={"passes": 3}``; :attr:`config` shows the result.
    """

    def __init__(self, asset_dir, K, mode="rgbd", **config):
        self._t = _native.Tracker(
            os.fspath(asset_dir), K, mode, json.dumps(config) if config else None
        )

    def reset(self, T_init):
        """Starts (or restarts) the track at ``T_init`` (4x4 float64 ``T_cam_obj``, metres)."""
        self._t.reset(T_init)

    def track(self, rgb, depth=None):
        """Estimates the pose in the next frame from the previous estimate.

        ``rgb``: (H, W, 3) uint8; ``depth``: (H, W) float32 metres, needed in mode rgbd (ignored in rgb).
        Returns ``(T, info)``: ``T`` the 4x4 float64 estimate, ``info`` a dict with ``status`` (``"ok"``, or
        ``"failed"`` when the tracker could not refine the frame and kept its previous pose; ``reason`` says
        why), ``iterations``, ``cost`` and ``initial_cost`` (the robust cost at the end of the finest level
        that ran and at the start of the first), ``levels`` (per pass and pyramid level: stride, iterations,
        costs, points, termination), ``termination``, ``cache_hit`` and ``timings`` (render, features, optimize
        and total, milliseconds).
        """
        return self._t.track(rgb, depth)

    @property
    def config(self):
        """The resolved configuration, as a dict."""
        return json.loads(self._t.config_json)

    @property
    def mode(self):
        return self._t.mode

    @property
    def frames(self):
        """Frames tracked so far."""
        return self._t.frames

    def __repr__(self):
        return f"pixtrack.Tracker({str(self._t.asset_dir)!r}, mode={self.mode!r}, frames={self.frames})"


def render(asset_dir, K, T, size, scale=None):
    """Renders the template of ``asset_dir`` at ``T`` (4x4 float64) with camera ``K`` into ``size = (width,
    height)``.

    Returns a dict of ``rgb`` (H, W, 3) float32 in [0, 1] premultiplied by ``alpha``, ``depth`` (H, W) float32
    z-depth in metres (0 where the object is absent) and ``alpha`` (H, W) float32. A NeRF is drawn at its
    calibrated scale, or at ``scale`` (1 = as trained).
    """
    return _native.render(os.fspath(asset_dir), K, T, tuple(size), scale)
