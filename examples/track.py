"""Track one object through a real YCB-Video clip with the `pixtrack` Python package and print each frame's errors.

    make python                       # builds the package into .venv
    .venv/bin/python examples/track.py                    # 006_mustard_bottle in 0001, RGB-D
    .venv/bin/python examples/track.py --mode rgb --object 003_cracker_box

The template is the object's NeRF asset (work/objects/<object>, from `make nerf OBJ=<object>`) where it exists,
else the textured YCB mesh (`--asset` picks another folder). The track starts at the first frame's ground truth
and never restarts (the command line's `--reloc none`); the errors are those of the project's tables.
"""

import argparse
import os
import pathlib
import time

import pixtrack


def main():
    repo = pathlib.Path(__file__).resolve().parents[1]
    # $YCB_ROOT, else the first ../shared/ycb from the repository upwards (as the command line looks)
    found = [d.parent / "shared" / "ycb" for d in [repo, *repo.parents] if (d.parent / "shared" / "ycb" / "models").is_dir()]
    default_root = os.environ.get("YCB_ROOT") or str(found[0] if found else repo.parent / "shared" / "ycb")
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ycb-root", default=default_root, help="YCB root holding data/<video>/ and models/ (default: %(default)s)")
    ap.add_argument("--video", default="0001")
    ap.add_argument("--object", default="006_mustard_bottle")
    ap.add_argument("--mode", default="rgbd", choices=["rgb", "rgbd"])
    ap.add_argument("--frames", type=int, default=20, help="frames 1..N of the clip (default: %(default)s)")
    ap.add_argument("--asset", help="asset folder (default: work/objects/<object>, else the YCB mesh)")
    args = ap.parse_args()

    root = pathlib.Path(args.ycb_root)
    asset = pathlib.Path(args.asset) if args.asset else repo / "work" / "objects" / args.object
    if not args.asset and not (asset / "manifest.json").is_file():
        asset = root / "models" / args.object
    points = pixtrack.ycb.read_points(root, args.object)

    first = pixtrack.ycb.load_frame(root, args.video, 1)
    tracker = pixtrack.Tracker(asset, first["K"], mode=args.mode)
    tracker.reset(first["poses"][args.object])
    print(f"{args.object} in {args.video}, {args.mode}, template {tracker.config['template']} ({asset})")
    print(f"{'frame':>5} {'ADD mm':>8} {'ADD-S mm':>8} {'rot °':>6} {'PRJ px':>7} {'iter':>4} {'ms':>6}  status")
    adds = []
    t0 = time.perf_counter()
    for n in range(1, args.frames + 1):
        f = first if n == 1 else pixtrack.ycb.load_frame(root, args.video, n)
        T, info = tracker.track(f["rgb"], f["depth"] if args.mode == "rgbd" else None)
        gt = f["poses"][args.object]
        add = pixtrack.metrics.add(T, gt, points) * 1000
        adds.append(add)
        print(
            f"{n:5d} {add:8.2f} {pixtrack.metrics.adds(T, gt, points) * 1000:8.2f} "
            f"{pixtrack.metrics.rotation_error_deg(T, gt):6.2f} {pixtrack.metrics.prj(T, gt, points, f['K']):7.2f} "
            f"{info['iterations']:4d} {info['timings']['total_ms']:6.0f}  {info['status']}"
            + (f" ({info['reason']})" if info["reason"] else "")
        )
    wall = time.perf_counter() - t0
    adds.sort()
    print(f"median ADD {adds[len(adds) // 2]:.2f} mm over {len(adds)} frames; {len(adds) / wall:.1f} frames/s with frame reading")


if __name__ == "__main__":
    main()
