"""Peak memory of `pixtrack eval` over a long video against its peak over the first frames (`make memory`).

    python3 harness/py/peak_rss.py --pixtrack target/release/pixtrack --dataset work/twin --video 0049 \
        --object 004_sugar_box --frames 2400 --early 300 --report results/memory.md

For each method and mode (the pixtrack method with the NeRF template in RGB-D and RGB, and `hold`, the floor with
no tracker state), `pixtrack eval` runs twice on the same video: over frames 1..early and over frames 1..frames.
The peak resident set size of each run is the kernel's (`ru_maxrss` of the finished child, from `wait4`); during
the long run `/proc/<pid>/status` is sampled every 0.2 s (VmRSS, VmHWM) against the rows written so far, which
gives the high-water mark after 300, 600, ... frames. A bounded run's peak over the whole video is within
`--tolerance` (10 %) of its peak over the first frames. The report says which runs pass, with every number, the
command and the machine.
"""

import argparse
import datetime
import os
import platform
import shlex
import subprocess
import sys
import tempfile
import time


def kib_field(status, name):
    for line in status.splitlines():
        if line.startswith(name + ":"):
            return int(line.split()[1])
    return None


def rows_of(csv):
    try:
        with open(csv, "rb") as f:
            return max(sum(1 for _ in f) - 1, 0)
    except OSError:
        return 0


def run(cmd, csv):
    """Runs `cmd`, sampling its memory against the rows of `csv`; returns (peak KiB, samples, seconds)."""
    t0 = time.monotonic()
    log = tempfile.TemporaryFile()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=log)
    samples = []  # (rows, VmRSS KiB, VmHWM KiB)
    status_path = f"/proc/{p.pid}/status"
    while True:
        try:
            with open(status_path) as f:
                st = f.read()
            rss, hwm = kib_field(st, "VmRSS"), kib_field(st, "VmHWM")
            if rss is not None and hwm is not None:
                samples.append((rows_of(csv), rss, hwm))
        except OSError:
            pass
        pid, status, usage = os.wait4(p.pid, os.WNOHANG)
        if pid != 0:
            break
        time.sleep(0.2)
    log.seek(0)
    err = log.read().decode(errors="replace")
    code = os.waitstatus_to_exitcode(status)
    if code != 0:
        sys.exit(f"peak_rss: {' '.join(cmd)} failed ({code}):\n{err[-2000:]}")
    return usage.ru_maxrss, samples, time.monotonic() - t0


def hwm_after(samples, n):
    """The high-water mark sampled last while at most `n` rows were written (None before any sample)."""
    best = None
    for rows, _, hwm in samples:
        if rows <= n:
            best = hwm
    return best


def mib(kib):
    return "–" if kib is None else f"{kib / 1024:.1f}"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--pixtrack", required=True)
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--ycb-root", default=None)
    ap.add_argument("--assets", default="work/objects")
    ap.add_argument("--video", required=True)
    ap.add_argument("--object", required=True)
    ap.add_argument("--frames", type=int, default=2400)
    ap.add_argument("--early", type=int, default=300)
    ap.add_argument("--tolerance", type=float, default=0.10)
    ap.add_argument("--methods", default="pixtrack:rgbd,pixtrack:rgb,hold:rgbd",
                    help="method:mode pairs, comma-separated")
    ap.add_argument("--report", required=True)
    ap.add_argument("--note", default="")
    a = ap.parse_args()

    version = subprocess.run([a.pixtrack, "--version"], capture_output=True, text=True).stdout.strip()
    rows_md = []
    all_pass = True
    checkpoints = [n for n in (300, 600, 1200, 1800, 2400) if n < a.frames] + [a.frames]
    with tempfile.TemporaryDirectory() as tmp:
        for spec in a.methods.split(","):
            method, mode = spec.split(":")
            peaks = {}
            for n in (a.early, a.frames):
                out = os.path.join(tmp, f"{method}_{mode}_{n}")
                cmd = [a.pixtrack, "eval", "--method", method, "--dataset", a.dataset, "--objects", a.object,
                       "--videos", a.video, "--frames", f"1:{n}", "--mode", mode, "--assets", a.assets,
                       "--out", out]
                if a.ycb_root:
                    cmd += ["--ycb-root", a.ycb_root]
                peak, samples, secs = run(cmd, os.path.join(out, "frames.csv"))
                rows = rows_of(os.path.join(out, "frames.csv"))
                if rows != n:
                    sys.exit(f"peak_rss: {out}: {rows} rows, expected {n} (is the video rendered that far?)")
                peaks[n] = (peak, samples, secs)
                print(f"peak_rss: {method} {mode} frames 1:{n}: peak {mib(peak)} MiB, {secs:.0f} s", file=sys.stderr)
            early, full = peaks[a.early][0], peaks[a.frames][0]
            ratio = full / early
            ok = ratio <= 1 + a.tolerance
            all_pass &= ok
            curve = " / ".join([mib(hwm_after(peaks[a.frames][1], n)) for n in checkpoints[:-1]] + [mib(full)])
            rows_md.append(
                f"| {method} | {mode} | {mib(early)} | {mib(full)} | {ratio:.3f} | {curve} | "
                f"{a.frames / peaks[a.frames][2]:.1f} | {'yes' if ok else '**no**'} |"
            )
    when = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d")
    argv = sys.argv[1:]
    if "--note" in argv:  # the note is printed after the command, not inside it
        i = argv.index("--note")
        argv = argv[:i] + argv[i + 2:]
    cmdline = shlex.join(["python3", "harness/py/peak_rss.py"] + argv)
    md = [
        "# Memory over a long video",
        "",
        f"Peak resident set size of `pixtrack eval` over frames 1–{a.frames} of video {a.video} "
        f"({a.dataset}, object {a.object}) against its peak over frames 1–{a.early}, per method and mode; bounded "
        f"means within {a.tolerance:.0%}. Each peak is the kernel's `ru_maxrss` of a separate run (one over 1–{a.early}, "
        f"one over 1–{a.frames}); the high-water marks after "
        f"{', '.join(str(n) for n in checkpoints)} frames are sampled from `/proc/<pid>/status` during the long "
        "run (0.2 s apart, so a mark may include a few frames more; the last is the run's peak). fps: frames / wall "
        "time of the long run, start-up included, on a machine shared with other work (not a speed figure).",
        "",
        f"Command: `{cmdline}` ({when}, {os.cpu_count()} CPU cores, {platform.machine()}, `{version}`)."
        + (f" {a.note}" if a.note else ""),
        "",
        f"| method | mode | peak 1–{a.early} (MiB) | peak 1–{a.frames} (MiB) | ratio | high-water mark after "
        f"{' / '.join(str(n) for n in checkpoints)} frames (MiB) | fps | bounded |",
        "|---|---|---|---|---|---|---|---|",
        *rows_md,
        "",
        f"Verdict: {'every run is bounded' if all_pass else 'NOT bounded: see the rows marked no'} "
        f"(peak over {a.frames} frames ≤ {1 + a.tolerance:.2f} × the peak over {a.early}).",
        "",
    ]
    os.makedirs(os.path.dirname(os.path.abspath(a.report)), exist_ok=True)
    with open(a.report, "w") as f:
        f.write("\n".join(md))
    print("\n".join(md))
    sys.exit(0 if all_pass else 1)


if __name__ == "__main__":
    main()
