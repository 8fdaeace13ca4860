"""`python -m pixfeat.train`: the seeded training run of `make features`, then the ONNX export and its record.

Steps: the bank of renders (`pixfeat.bank`, in a child process, kept under --work when it matches the settings);
`--steps` Adam steps on batches of `data.make_batch` pairs with the `loss` objective, one thread for the network
and one data worker process (the batches are seeded by (seed, step), so the result does not depend on the worker);
a checkpoint every 100 steps (a killed run resumes from it); a held-out validation set (another seed) scored at the
end; `export` writes the ONNX model, the fixture the Rust test compares against, and the training record.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

from . import data, loss, model


def load_bank(path: Path) -> dict:
    z = np.load(path, allow_pickle=True)
    b = {k: z[k] for k in z.files}
    b["textures"] = list(b["textures"])
    return b


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


class Batches(torch.utils.data.Dataset):
    """Batch `i` of the run: `data.make_batch` with a generator seeded by (seed, i)."""

    def __init__(self, bank: dict, seed: int, start: int, steps: int, batch: int, crop: int, points: int):
        self.bank, self.seed, self.start, self.steps = bank, seed, start, steps
        self.batch, self.crop, self.points = batch, crop, points

    def __len__(self):
        return self.steps - self.start

    def __getitem__(self, i):
        torch.set_num_threads(1)
        g = torch.Generator().manual_seed(self.seed * 1_000_003 + self.start + i)
        A, B, vis, Wi = data.make_batch(g, self.bank, self.batch, self.crop)
        pts = loss.sample_points(g, vis, self.points)
        return A, B, pts, Wi


def step_loss(net, A, B, pts, Wi):
    FA, FB = net(A), net(B)
    per = [loss.correspondence_loss(fa, fb, s, pts, Wi) for fa, fb, s in zip(FA, FB, model.STRIDES)]
    return sum(p[0] for p in per), [float(p[0]) for p in per], [float(p[1]) for p in per]


def validate(net, bank: dict, seed: int, n: int, crop: int, points: int) -> dict:
    g = torch.Generator().manual_seed(seed)
    losses, accs = [], []
    with torch.no_grad():
        for _ in range(n):
            A, B, vis, Wi = data.make_batch(g, bank, 4, crop)
            pts = loss.sample_points(g, vis, points)
            _, l, a = step_loss(net, A, B, pts, Wi)
            losses.append(l)
            accs.append(a)
    return {"loss_per_level": dict(zip(map(str, model.STRIDES), np.mean(losses, 0).round(4).tolist())),
            "top1_per_level": dict(zip(map(str, model.STRIDES), np.mean(accs, 0).round(4).tolist()))}


def loadavg() -> list[float]:
    try:
        return [float(x) for x in open("/proc/loadavg").read().split()[:3]]
    except OSError:
        return []


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ycb-root", type=Path, required=True)
    ap.add_argument("--work", type=Path, default=Path("work/features"), help="bank and checkpoints")
    ap.add_argument("--out", type=Path, default=Path("features/model"), help="ONNX, fixture and record")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--batch", type=int, default=6, help="pairs per step")
    ap.add_argument("--crop", type=int, default=128, help="training window, pixels")
    ap.add_argument("--points", type=int, default=128, help="template points per pair")
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--views", type=int, default=48, help="bank: views per object")
    ap.add_argument("--size", type=int, default=192, help="bank: render window")
    ap.add_argument("--channels", type=int, default=8)
    ap.add_argument("--width", type=int, default=16)
    args = ap.parse_args(argv)
    t_start = time.time()
    load_start = loadavg()
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    args.work.mkdir(parents=True, exist_ok=True)

    # 1. bank
    bank_path = args.work / f"bank_v{args.views}_s{args.size}_seed{args.seed}.npz"
    t0 = time.time()
    if not bank_path.is_file():
        cmd = [sys.executable, "-m", "pixfeat.bank", "--ycb-root", str(args.ycb_root), "--out", str(bank_path),
               "--views", str(args.views), "--size", str(args.size), "--seed", str(args.seed)]
        env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
        if subprocess.call(cmd, env=env) != 0:
            print("train: rendering the bank failed", file=sys.stderr)
            return 1
    bank_s = time.time() - t0
    bank = load_bank(bank_path)
    objects = [str(o) for o in bank["objects"]]
    print(f"train: bank {bank_path} ({len(objects)} objects, {bank['albedo'].shape[0]} views)", flush=True)

    # 2. training (resumable)
    net = model.FeatureUNet(channels=args.channels, width=args.width)
    opt = torch.optim.Adam(net.parameters(), lr=args.lr)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=args.lr, total_steps=args.steps, pct_start=0.05)
    ckpt = args.work / f"ckpt_seed{args.seed}.pt"
    settings = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()
                if k not in ("work", "out", "ycb_root")}
    start, history, train_s = 0, [], 0.0
    if ckpt.is_file():
        c = torch.load(ckpt, weights_only=False)
        if c["settings"] == settings:
            net.load_state_dict(c["net"])
            opt.load_state_dict(c["opt"])
            sched.load_state_dict(c["sched"])
            start, history, train_s = c["step"], c["history"], c["train_s"]
            torch.set_rng_state(c["rng"])
            print(f"train: resuming at step {start} from {ckpt}", flush=True)
    loader = torch.utils.data.DataLoader(
        Batches(bank, args.seed, start, args.steps, args.batch, args.crop, args.points),
        batch_size=None, shuffle=False, num_workers=1, prefetch_factor=2, persistent_workers=False)
    window, t_step = [], time.time()
    net.train()
    for i, (A, B, pts, Wi) in enumerate(loader, start=start):
        total, per, acc = step_loss(net, A, B, pts, Wi)
        opt.zero_grad()
        total.backward()
        opt.step()
        sched.step()
        window.append(per + acc)
        if (i + 1) % 25 == 0 or i + 1 == args.steps:
            m = np.mean(window, 0)
            history.append({"step": i + 1, "loss": round(float(m[:4].sum()), 4),
                            "loss_per_level": [round(float(x), 4) for x in m[:4]],
                            "top1_per_level": [round(float(x), 4) for x in m[4:]]})
            window = []
            now = time.time()
            train_s += now - t_step
            t_step = now
            print(f"train: step {i + 1}/{args.steps} loss {history[-1]['loss']:.3f} top1 s8..s1 "
                  f"{history[-1]['top1_per_level']} ({train_s:.0f} s, load {loadavg()[:1]})", flush=True)
        if (i + 1) % 100 == 0 or i + 1 == args.steps:
            tmp = ckpt.with_suffix(".tmp")
            torch.save({"settings": settings, "net": net.state_dict(), "opt": opt.state_dict(),
                        "sched": sched.state_dict(), "step": i + 1, "history": history, "train_s": train_s,
                        "rng": torch.get_rng_state()}, tmp)
            tmp.replace(ckpt)
    net.eval()
    val = validate(net, bank, seed=10_000 + args.seed, n=8, crop=args.crop, points=args.points)
    print(f"train: validation {val}", flush=True)

    # 3. export
    from .export import export
    args.out.mkdir(parents=True, exist_ok=True)
    onnx_path = args.out / "pixfeat.onnx"
    fixture = export(net, onnx_path, args.out / "fixture", bank)
    import onnxruntime
    record = {
        "model": {"file": onnx_path.name, "sha256": sha256(onnx_path), "bytes": onnx_path.stat().st_size,
                  "parameters": model.parameter_count(net), "channels": args.channels, "width": args.width,
                  "strides": list(model.STRIDES), "inputs": "image (N, 3, H, W) RGB in [0, 1], H, W multiples of 8",
                  "outputs": ["s8", "s4", "s2", "s1"]},
        "objective": "dense correspondence, soft-target cross-entropy over (2R+1)^2 level-pixel offsets, R = 4, "
                     "tau = 0.1, sigma = 0.7 (pixfeat/loss.py)",
        "seed": args.seed,
        "settings": settings,
        "data": {"objects": objects, "views_per_object": int(bank["views"]), "render_size": args.size,
                 "excluded (the paper's table)": list(data.PAPER_OBJECTS), "real frames": "none",
                 "bank_sha256": sha256(bank_path)},
        "steps": args.steps,
        "history": history,
        "validation": val,
        "fixture": fixture,
        "time_s": {"bank": round(bank_s, 1), "train": round(train_s, 1), "total": round(time.time() - t_start, 1)},
        "machine": {"cores": os.cpu_count(), "torch_threads": 1, "data_workers": 1, "load_at_start": load_start,
                    "load_at_end": loadavg(), "platform": platform.platform()},
        "versions": {"torch": torch.__version__, "onnxruntime": onnxruntime.__version__, "numpy": np.__version__,
                     "python": platform.python_version()},
    }
    (args.out / "training.json").write_text(json.dumps(record, indent=1) + "\n")
    print(f"train: {onnx_path} ({record['model']['bytes']} bytes), record {args.out / 'training.json'}, "
          f"{record['time_s']['total']:.0f} s in all")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
