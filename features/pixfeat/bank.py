"""`python -m pixfeat.bank`: renders the training bank (`data.render_bank`) into one .npz file.

Its own process: pyrender's OSMesa and torch's optional compiler stack (triton) do not share a process here
(importing triton after OSMesa crashed), so the renders are made apart from the training.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ycb-root", type=Path, required=True, help="YCB root with models/<object>/textured.obj")
    ap.add_argument("--out", type=Path, required=True, help="output .npz")
    ap.add_argument("--views", type=int, default=48, help="views per object")
    ap.add_argument("--size", type=int, default=192, help="render window, pixels")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    from . import data

    objects = data.training_objects(args.ycb_root)
    if not objects:
        print(f"bank: no training objects under {args.ycb_root / 'models'}", file=sys.stderr)
        return 1
    t0 = time.time()
    b = data.render_bank(args.ycb_root, objects, args.views, args.size, args.seed,
                         log=lambda m: print(m, flush=True))
    tex = np.empty(len(b["textures"]), object)
    tex[:] = b["textures"]
    b["textures"] = tex
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_name(args.out.name + ".tmp.npz")
    np.savez(tmp, **b)
    tmp.replace(args.out)
    print(f"bank: {len(objects)} objects x {args.views} views in {time.time() - t0:.0f} s -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
