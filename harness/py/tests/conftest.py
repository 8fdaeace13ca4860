"""Fixtures of the baseline tests: a short digital-twin clip and training views made here with render_scripts.

CI has no work/ directory, so the data is rendered by the tests themselves (small textures, a few frames): the
twin of YCB-Video 0050 frames 1-6 (cracker box, mustard bottle, power drill, ...) with its sensor noise, and 100
training views of the cracker box. Everything skips when the YCB data (../shared/ycb or $YCB_ROOT) is missing.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve()
sys.path.insert(0, str(HERE.parents[1]))  # harness/py: pixtrack_baselines
sys.path.insert(0, str(HERE.parents[3]))  # repo root: render_scripts
os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

from baseline_data import CLIP  # noqa: E402


@pytest.fixture(scope="session")
def ycb_root():
    from render_scripts import ycb

    try:
        return ycb.find_ycb_root()
    except ycb.DataError as e:
        pytest.skip(f"YCB data missing: {e}")


@pytest.fixture(scope="session")
def twin_clip(ycb_root, tmp_path_factory):
    """Twin root with video 0050 frames CLIP (native YCB-Video format)."""
    from render_scripts import twin

    out = tmp_path_factory.mktemp("twin")
    argv = ["--video", "0050", "--frames", f"{CLIP[0]}:{CLIP[1]}", "--out", str(out), "--max-texture", "512",
            "--quiet", "--ycb-root", str(ycb_root)]
    assert twin.main(argv) == 0
    return out


@pytest.fixture(scope="session")
def cracker_views(ycb_root, tmp_path_factory):
    """100 training views of the cracker box (256², rgb/ mask/ depth/ transforms.json)."""
    from render_scripts import views

    out = tmp_path_factory.mktemp("views") / "003_cracker_box"
    # 256² pinned: the bounds of the PnP test were measured on views of this size (views' default is 512² now)
    argv = ["--object", "003_cracker_box", "--out", str(out), "--n-views", "100", "--max-texture", "512",
            "--width", "256", "--height", "256", "--ycb-root", str(ycb_root)]
    assert views.main(argv) == 0
    return out
