"""`make features-eval`'s report: the runs of each feature extractor side by side -> results/features.md.

Reads, under --runs: `real/<kind>_<mode>/frames.csv` and `twin/<kind>_<mode>/frames.csv` (pixtrack eval), the
per-clip tables `real_clips.md`, `twin_clips.md` (pixtrack table --clips), `basin_<kind>.md` (pixtrack basin) and
`bench_<kind>.md` (pixtrack bench-track). Writes one summary table per data set (clip-object x kind x mode: failed
frames, median rotation error, median PRJ, median ADD; a failed frame counts as infinite in the medians, as in
the project's tables), the targets checked against the gradient descriptor, and the source reports appended.
"""
from __future__ import annotations

import argparse
import csv
import math
import statistics
import sys
from pathlib import Path


def rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def median_inf(values: list[float]) -> float:
    return statistics.median(values) if values else math.nan


def summarise(frames: list[dict]) -> dict:
    """Per (video, object): frames, failed, median rot (deg), median PRJ (px), median ADD (mm)."""
    out: dict = {}
    for r in frames:
        key = (r["video"], r["object"])
        d = out.setdefault(key, {"n": 0, "failed": 0, "rot": [], "prj": [], "add": []})
        d["n"] += 1
        bad = r["status"] != "ok"
        d["failed"] += bad
        inf = math.inf
        d["rot"].append(inf if bad else float(r["rot_err_deg"]))
        d["prj"].append(inf if bad else float(r["prj_px"] or "nan"))
        d["add"].append(inf if bad else float(r["add_mm"]))
    return {k: {"n": v["n"], "failed": v["failed"], "rot": median_inf(v["rot"]), "prj": median_inf(v["prj"]),
                "add": median_inf(v["add"])} for k, v in out.items()}


def fmt(x: float, digits: int = 2) -> str:
    if math.isinf(x):
        return "∞"
    if math.isnan(x):
        return "–"
    return f"{x:.{digits}f}"


def table(runs: Path, data: str, kinds: list[str]) -> tuple[list[str], dict]:
    res: dict = {}
    for k in kinds:
        for m in ("rgb", "rgbd"):
            p = runs / data / f"{k}_{m}" / "frames.csv"
            if p.is_file():
                res[(k, m)] = summarise(rows(p))
    keys = sorted({key for v in res.values() for key in v})
    lines = ["| clip | object | mode | " + " | ".join(kinds) + " |", "|---|---|---|" + "---|" * len(kinds)]
    for m in ("rgb", "rgbd"):
        for key in keys:
            cells = []
            for k in kinds:
                s = res.get((k, m), {}).get(key)
                cells.append("–" if s is None else
                             f"{s['failed']} / {fmt(s['rot'])} / {fmt(s['prj'], 1)} / {fmt(s['add'], 1)}")
            lines.append(f"| {key[0]} | {key[1]} | {m.upper().replace('RGBD', 'RGB-D')} | " + " | ".join(cells) + " |")
    return lines, res


def targets(res: dict, base: str = "gradient", cand: str = "learned") -> list[str]:
    a, b = res.get((base, "rgb"), {}), res.get((cand, "rgb"), {})
    if not a or not b:
        return ["(the RGB runs of both are needed)"]
    failed = sum(v["failed"] for v in b.values())
    lines = [f"- failed frames in RGB, {cand}: {failed} (target 0); {base}: {sum(v['failed'] for v in a.values())}"]
    for key in sorted(a):
        if key in b:
            ra, rb = a[key]["rot"], b[key]["rot"]
            ok = rb <= ra / 2
            lines.append(f"- {key[0]} {key[1]}: median rotation {fmt(rb)}° ({cand}) vs {fmt(ra)}° ({base}); "
                         f"at most half: {'yes' if ok else 'no'}")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=Path, required=True)
    ap.add_argument("--kinds", default="gradient learned rgb")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--note", default="")
    args = ap.parse_args(argv)
    kinds = args.kinds.split()
    out = ["# Features: the gradient descriptor, the learned U-Net and raw colour, side by side", ""]
    if args.note:
        out += [args.note, ""]
    out += ["Cells: failed frames / median rotation error (°) / median PRJ (px) / median ADD (mm) of each clip-object, "
            "frames 1–20, one window from the first frame's GT, no relocalisation; a failed frame (more than 10 cm or "
            "10° off, or not refined) counts as infinite in the medians.", ""]
    for data, title in (("real", "Real clips"), ("twin", "Twins of the same frames")):
        lines, res = table(args.runs, data, kinds)
        if not res:
            continue
        out += [f"## {title}", ""] + lines + [""]
        if data == "real":
            out += ["Targets (RGB, real clips):", ""] + targets(res) + [""]
    for name, title in (("real_clips.md", "Per-clip tables, real"), ("twin_clips.md", "Per-clip tables, twins")):
        p = args.runs / name
        if p.is_file():
            body = p.read_text().split("\n", 1)[1] if p.read_text().startswith("# ") else p.read_text()
            out += [f"## {title} (`pixtrack table --clips`)", "", body.replace("\n## ", "\n### "), ""]
    for k in kinds:
        for stem, title in (("basin", "Basin of convergence, real frames"), ("bench", "Speed per stage")):
            p = args.runs / f"{stem}_{k}.md"
            if p.is_file():
                text = p.read_text()
                body = text.split("\n", 1)[1] if text.startswith("# ") else text
                out += [f"## {title}: {k}", "", body.replace("\n## ", "\n### ").replace("\n# ", "\n### "), ""]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(out).rstrip() + "\n")
    print(f"features report: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
