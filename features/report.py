"""`make features-eval`'s report: the runs of each feature extractor side by side -> results/features.md.

Reads, under --runs: `real_<reloc>/<kind>_<mode>/frames.csv` (the real clips, one folder per protocol),
`twin_none/<kind>_<mode>/frames.csv` (their twins) and `paper/<kind>_<mode>_<object>/frames.csv` (the paper-table
twins) (pixtrack eval), the per-clip tables `<data>_clips.md` (pixtrack table --clips), `basin_<kind>.md`
(pixtrack basin) and `bench_<kind>.md` (pixtrack bench-track). Writes one summary table per data set
(clip-object x kind x mode: failed frames, median rotation error, median PRJ, median ADD; a failed frame counts as
infinite in the medians, as in the project's tables), the paper-table cells of the paper twins (fraction of frames
with ADD / ADD-S below 15 % and 20 % of the diameter, a failed frame a miss), the targets checked against the
gradient descriptor, and the source reports appended.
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
    """The summary table of `runs/data/<kind>_<mode>/frames.csv`, and its numbers per (kind, mode)."""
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


PROTOCOLS = {
    "none": "one window from the first frame's GT, no relocalisation (the real protocol of results/real.md)",
    "oracle": "oracle relocalisation: a failed frame is followed by a restart from the GT",
}


def diameters(ycb_root: Path) -> dict[str, float]:
    """BOP diameters (mm) of the objects, from `models/model_frames.json`."""
    import json

    frames = json.loads((ycb_root / "models/model_frames.json").read_text())
    return {k: v["bop_diameter_mm"] for k, v in frames.items() if isinstance(v, dict) and "bop_diameter_mm" in v}


def paper_cells(runs: Path, kinds: list[str], diam: dict[str, float]) -> tuple[list[str], dict]:
    """The paper table's cells per (kind, mode, object): ADD 15 / 20 %, ADD-S 15 / 20 % of the diameter."""
    cells: dict = {}
    tracks: dict = {}
    for k in kinds:
        for m in ("rgb", "rgbd"):
            for p in sorted((runs / "paper").glob(f"{k}_{m}_*/frames.csv")):
                for r in rows(p):
                    d = diam[r["object"]]
                    ok = r["status"] == "ok"
                    c = cells.setdefault((k, m, r["object"]), [0, 0, 0, 0, 0, []])
                    add, adds = float(r["add_mm"] or "inf"), float(r["adds_mm"] or "inf")
                    c[0] += 1
                    c[1] += ok and add < 0.15 * d
                    c[2] += ok and add < 0.20 * d
                    c[3] += ok and adds < 0.15 * d
                    c[4] += ok and adds < 0.20 * d
                    c[5].append(add if ok else math.inf)
                    tracks.setdefault(r["object"], set()).add(r["video"])
    objects = sorted({o for (_, _, o) in cells})
    head = "| object | mode | kind | frames | ADD 15% | ADD 20% | ADD-S 15% | ADD-S 20% | median ADD (mm) |"
    lines = [head, "|---|---|---|---|---|---|---|---|---|"]
    frac: dict = {}
    for o in objects:
        for m in ("rgb", "rgbd"):
            for k in kinds:
                c = cells.get((k, m, o))
                if not c:
                    continue
                f = [x / c[0] for x in c[1:5]]
                frac[(k, m, o)] = f
                lines.append(f"| {o} ({', '.join(sorted(tracks[o]))}) | {m.upper().replace('RGBD', 'RGB-D')} | {k} | "
                             f"{c[0]} | " + " | ".join(f"{x:.3f}" for x in f) + f" | {fmt(median_inf(c[5]))} |")
    return lines, frac


def paper_targets(frac: dict, base: str = "gradient", cand: str = "learned") -> list[str]:
    out = []
    worst = None
    for (k, m, o), f in sorted(frac.items()):
        if k != cand or (base, m, o) not in frac:
            continue
        for name, a, b in zip(("ADD 15%", "ADD 20%", "ADD-S 15%", "ADD-S 20%"), frac[(base, m, o)], f):
            d = b - a
            if worst is None or d < worst[0]:
                worst = (d, o, m, name)
    if worst is None:
        return ["(the paper-twin runs of both are needed)"]
    d, o, m, name = worst
    out.append(f"- lowest {cand} cell against {base}: {d:+.3f} ({o}, {m.upper().replace('RGBD', 'RGB-D')}, {name}); "
               f"target: none lower by more than 0.005: {'met' if d >= -0.005 else 'not met'}")
    return out


def bench_fps(path: Path) -> list[tuple[str, str, str, float]]:
    """(object, video, mode, fps with the cache on) of a `pixtrack bench-track` report's first table."""
    out, head = [], None
    for line in path.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if head is None and "fps cache on" in cells:
            head = cells
        elif head and len(cells) == len(head) and not set(cells[0]) <= set("-"):
            r = dict(zip(head, cells))
            try:
                out.append((r["object"], r["video"], r["mode"], float(r["fps cache on"])))
            except (KeyError, ValueError):
                pass
        elif head and not line.strip():
            if out:
                break
    return out


def md_rows(path: Path, marker: str) -> list[dict]:
    """The rows of the first Markdown table of `path` whose header has a cell `marker`, as dicts."""
    out, head = [], None
    for line in path.read_text().splitlines():
        if not line.startswith("|"):
            if head is not None and out:
                break
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if head is None:
            if marker in cells:
                head = cells
        elif len(cells) == len(head) and not set(cells[0]) <= set("-"):
            out.append(dict(zip(head, cells)))
    return out


def basin_table(runs: Path, kinds: list[str]) -> list[str]:
    """The real frames' basin side by side: trials with ADD < 5 % of the diameter / median ADD (mm) per kind."""
    per = {}
    for k in kinds:
        p = runs / f"basin_{k}.md"
        if p.is_file():
            per[k] = {(r["object"], r["frame"], r["mode"], r["template"], r["start"]): r
                      for r in md_rows(p, "ADD < 5 % d")}
    if not per:
        return []
    keys = list(next(iter(per.values())))
    lines = ["| object | frame | mode | template | start | " + " | ".join(per) + " |",
             "|---|---|---|---|---|" + "---|" * len(per)]
    for key in keys:
        cells = []
        for k in per:
            r = per[k].get(key)
            cells.append("–" if r is None else f"{r['ADD < 5 % d']} / {r['median ADD (mm)']}")
        lines.append("| " + " | ".join(key) + " | " + " | ".join(cells) + " |")
    return lines


def speed_table(runs: Path, kinds: list[str]) -> list[str]:
    """Per-stage medians (ms per frame) of each kind's bench-track report, cache on, side by side."""
    lines = ["| object | mode | kind | fps | render | ref. features | query features | LM | total |",
             "|---|---|---|---|---|---|---|---|---|"]
    rows_by = {}
    for k in kinds:
        p = runs / f"bench_{k}.md"
        if not p.is_file():
            continue
        fps = {(o, m): f for (o, _, m, f) in bench_fps(p)}
        for r in md_rows(p, "query features"):
            if r.get("cache") != "on":
                continue
            med = {c: r[c].split(" ")[0] for c in ("render", "ref. features", "query features", "LM", "total")}
            rows_by.setdefault((r["object"], r["mode"]), []).append(
                f"| {r['object']} | {r['mode']} | {k} | {fps.get((r['object'], r['mode']), math.nan):.1f} | "
                + " | ".join(med.values()) + " |")
    for key in sorted(rows_by, key=lambda t: (t[1], t[0])):
        lines += rows_by[key]
    return lines if len(lines) > 2 else []


def speed_targets(runs: Path, kinds: list[str], target: float = 20.0) -> list[str]:
    lines = []
    for k in kinds:
        p = runs / f"bench_{k}.md"
        if not p.is_file():
            continue
        rgb = [(o, v, f) for (o, v, m, f) in bench_fps(p) if m == "rgb"]
        if rgb:
            slow = [f"{o} {v} {f:.1f}" for (o, v, f) in rgb if f < target]
            lines.append(f"- {k}: RGB fps with the cache on " + ", ".join(f"{o} {v} {f:.1f}" for (o, v, f) in rgb)
                         + f"; at least {target:.0f} for every object: {'yes' if not slow else 'no'}")
    return lines or ["(no speed reports)"]


def targets(res: dict, base: str = "gradient", cand: str = "learned") -> list[str]:
    a, b = res.get((base, "rgb"), {}), res.get((cand, "rgb"), {})
    if not a or not b:
        return ["(the RGB runs of both are needed)"]
    failed = sum(v["failed"] for v in b.values())
    lines = [f"- failed frames in RGB, {cand}: {failed} (target 0); {base}: {sum(v['failed'] for v in a.values())}"]
    for key in sorted(a):
        if key in b:
            ra, rb = a[key]["rot"], b[key]["rot"]
            ok = math.isfinite(rb) and rb <= ra / 2
            lines.append(f"- {key[0]} {key[1]}: median rotation {fmt(rb)}° ({cand}) vs {fmt(ra)}° ({base}); "
                         f"at most half: {'yes' if ok else 'no'}")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=Path, required=True)
    ap.add_argument("--kinds", default="gradient learned rgb")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--relocs", default="none oracle", help="protocols of the real clips (real_<reloc>/)")
    ap.add_argument("--ycb-root", type=Path, required=True, help="for the objects' diameters")
    ap.add_argument("--note", default="")
    args = ap.parse_args(argv)
    kinds = args.kinds.split()
    out = ["# Features: the gradient descriptor, the learned U-Net and raw colour, side by side", ""]
    if args.note:
        out += [args.note, ""]
    out += ["Cells: failed frames / median rotation error (°) / median PRJ (px) / median ADD (mm) of each clip-object; "
            "a failed frame (more than 10 cm or 10° off, or not refined) counts as infinite in the medians.", ""]
    sections = [(f"real_{r}", f"Real clips, {PROTOCOLS.get(r, r)}") for r in args.relocs.split()]
    sections.append(("twin_none", f"Twins of the same frames, {PROTOCOLS['none']}"))
    for data, title in sections:
        lines, res = table(args.runs, data, kinds)
        if not res:
            continue
        out += [f"## {title}", ""] + lines + [""]
        if data.startswith("real_"):
            out += ["Targets (RGB):", ""] + targets(res) + [""]
    lines, frac = paper_cells(args.runs, kinds, diameters(args.ycb_root))
    if frac:
        out += ["## Paper-table twins, oracle relocalisation (the protocol of results/paper_table.md)", "",
                "Fraction of frames with ADD / ADD-S below 15 % and 20 % of the object diameter (a failed frame is a "
                "miss); the tracks and frames are those of the runs under `paper/`.", ""] + lines + [""]
        out += ["Target:", ""] + paper_targets(frac) + [""]
    basin = basin_table(args.runs, kinds)
    if basin:
        out += ["## Basin of convergence, real single frames (0050; `pixtrack basin`, sections below)", "",
                "Cells: trials ending with ADD below 5 % of the diameter (✓/✗: the 80 % target at 2 cm / 5°) / "
                "median final ADD (mm).", ""] + basin + [""]
    out += ["## Speed target (RGB, cache on, the paper twins' tracks at 640×480; sections below)", ""]
    out += speed_targets(args.runs, kinds) + [""]
    st = speed_table(args.runs, kinds)
    if st:
        out += ["Per stage, cache on: ms per frame (medians; `pixtrack bench-track`, one run per kind, one after the "
                "other on the same shared machine: compare kinds, not absolute numbers across days).", ""] + st + [""]
    for data, title in sections:
        p = args.runs / f"{data}_clips.md"
        if p.is_file():
            body = p.read_text().split("\n", 1)[1] if p.read_text().startswith("# ") else p.read_text()
            out += [f"## Per-clip tables: {title} (`pixtrack table --clips`)", "", body.replace("\n## ", "\n### "), ""]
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
