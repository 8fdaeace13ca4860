"""YCB-Video frames as ``pixtrack eval`` reads them: :func:`load_frame`."""

import os

from . import _native

__all__ = ["load_frame", "read_points"]


def load_frame(root, video, frame):
    """Frame ``frame`` (1-based file number) of video ``video`` of the YCB-Video root ``root`` (the folder
    holding ``data/<video>/``).

    Returns a dict: ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 metres (0 = no measurement; None without
    a depth file), ``label`` (H, W) uint8 or None, ``K`` (3, 3) float64, ``depth_factor``, ``poses`` (object
    name -> 4x4 float64 ground-truth ``T_cam_obj`` in the YCB-Video model frame), ``video``, ``frame``.
    """
    return _native.load_frame(os.fspath(root), str(video), int(frame))


def read_points(root, obj):
    """The evaluation points of ``obj`` (``<root>/models/<obj>/points.xyz``, the YCB-Video model frame), (N, 3)
    float64 metres: the points ``pixtrack eval`` scores ADD, ADD-S and PRJ with."""
    return _native.read_points(os.fspath(root), obj)
