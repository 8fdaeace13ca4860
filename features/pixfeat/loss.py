"""The dense correspondence objective on rendered pairs (see `data`): per pyramid level, each template point's
feature should pick its true match in the realistic image among the (2R+1)^2 level-pixel offsets around it, with a
soft target (a Gaussian of the offset, sigma 0.7 level pixels): a cost that is lowest at the match and rises
smoothly away from it, which is what the tracker's Levenberg-Marquardt needs at every level of its
coarse-to-fine pyramid.

Why this and not PixLoc's objective (pose error after the unrolled optimizer): the same pairs give the exact
correspondence of every pixel, so each step supervises thousands of points at four levels at the cost of two
forward passes; PixLoc's loss needs the unrolled LM through a pose parameterisation per sample and converges in
far more steps than the 2-core training budget of `make features` allows.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F


def level_coords(x: torch.Tensor, stride: int) -> torch.Tensor:
    """Full-resolution pixel coordinates -> the stride-`stride` level's (pixel j centred at s*j + (s-1)/2)."""
    return (x - (stride - 1) / 2) / stride


def sample(fmap: torch.Tensor, xy_level: torch.Tensor) -> torch.Tensor:
    """Bilinear samples of `fmap` (N, C, h, w) at level coordinates `xy_level` (N, ..., 2) -> (N, C, ...)."""
    n, c, h, w = fmap.shape
    shape = xy_level.shape[1:-1]
    g = xy_level.reshape(n, -1, 1, 2)
    grid = torch.stack([(2 * g[..., 0] + 1) / w - 1, (2 * g[..., 1] + 1) / h - 1], -1)
    out = F.grid_sample(fmap, grid, mode="bilinear", padding_mode="border", align_corners=False)
    return out.reshape(n, c, *shape)


def sample_points(g: torch.Generator, visible: torch.Tensor, k: int) -> torch.Tensor:
    """(N, k, 2) full-resolution pixel coordinates drawn uniformly from each sample's `visible` mask."""
    pts = []
    for v in visible:
        ys, xs = torch.nonzero(v, as_tuple=True)
        if len(ys) == 0:
            ys = torch.tensor([v.shape[0] // 2])
            xs = torch.tensor([v.shape[1] // 2])
        idx = torch.randint(len(ys), (k,), generator=g)
        pts.append(torch.stack([xs[idx], ys[idx]], -1).float())
    return torch.stack(pts)


def correspondence_loss(fa: torch.Tensor, fb: torch.Tensor, stride: int, pts_a: torch.Tensor, wi: torch.Tensor,
                        radius: int = 4, tau: float = 0.1, sigma: float = 0.7):
    """Soft-target cross-entropy of one level; returns (loss, top-1 accuracy at offset 0)."""
    n, _, h, w = fb.shape
    ones = torch.ones_like(pts_a[..., :1])
    q = torch.einsum("nij,nkj->nki", wi, torch.cat([pts_a, ones], -1))       # B's full-res coordinates
    r = torch.arange(-radius, radius + 1, dtype=torch.float32)
    dy, dx = torch.meshgrid(r, r, indexing="ij")
    d = torch.stack([dx.reshape(-1), dy.reshape(-1)], -1)                      # (D, 2), level pixels
    cand = level_coords(q, stride)[:, :, None, :] + d[None, None]              # (N, K, D, 2)
    a = sample(fa, level_coords(pts_a, stride)[:, :, None, :])                 # (N, C, K, 1)
    b = sample(fb, cand)                                                       # (N, C, K, D)
    dist = ((a - b) ** 2).sum(1)                                               # (N, K, D)
    inside = (cand[..., 0] >= 0) & (cand[..., 0] <= w - 1) & (cand[..., 1] >= 0) & (cand[..., 1] <= h - 1)
    logits = (-dist / tau).masked_fill(~inside, -1e4)
    target = torch.softmax(-(d * d).sum(-1) / (2 * sigma * sigma), 0)[None, None].expand_as(logits)
    target = target * inside
    target = target / target.sum(-1, keepdim=True).clamp_min(1e-8)
    ok = inside[..., (len(d) - 1) // 2]
    ce = -(target * torch.log_softmax(logits, -1)).sum(-1)
    loss = (ce * ok).sum() / ok.sum().clamp_min(1)
    acc = ((logits.argmax(-1) == (len(d) - 1) // 2) & ok).sum() / ok.sum().clamp_min(1)
    return loss, acc
