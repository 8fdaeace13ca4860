"""Pose errors, as in the project's tables (``harness::metrics``): argument order ``(T_est, T_gt, ...)``, poses
4x4 float64 ``T_cam_obj``, points (N, 3) float64 in the object frame, metres.
"""

from ._native import add, adds, prj, rotation_error_deg, translation_error

__all__ = ["add", "adds", "prj", "rotation_error_deg", "translation_error"]
