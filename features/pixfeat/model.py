"""The feature network: a small U-Net with one L2-normalised output per pyramid stride.

Contract (what `tracker/src/features/learned.rs` relies on):
- input `image`: (N, 3, H, W) float32 RGB in [0, 1], H and W multiples of 8 (the caller pads);
- outputs `s8`, `s4`, `s2`, `s1`: (N, C, H/s, W/s), each pixel's vector divided by sqrt(|f|^2 + eps^2),
  eps = 1e-3 (the tracker's `ops::l2_normalise`), so norms are <= 1;
- downsampling is 2x2 average pooling, so pixel j of the stride-s output is centred at full-resolution
  s*j + (s-1)/2, the block-averaging convention of the tracker's pyramids; upsampling is bilinear with
  half-pixel centres (align_corners=False), which keeps the same centres.
"""
from __future__ import annotations

import torch
from torch import nn
import torch.nn.functional as F

STRIDES = (8, 4, 2, 1)
L2_EPS = 1e-3


def conv(cin: int, cout: int, k: int = 3) -> nn.Sequential:
    # replicate padding: a tight reference crop's border does not look like a black frame
    return nn.Sequential(nn.Conv2d(cin, cout, k, padding=k // 2, padding_mode="replicate"), nn.ReLU(inplace=True))


def l2_normalise(f: torch.Tensor) -> torch.Tensor:
    return f / torch.sqrt((f * f).sum(1, keepdim=True) + L2_EPS * L2_EPS)


class FeatureUNet(nn.Module):
    def __init__(self, channels: int = 16, width: int = 32):
        super().__init__()
        w = width
        self.channels = channels
        self.e1 = conv(3, w // 2)                                        # s1
        self.e2 = conv(w // 2, w)                                        # s2
        self.e3 = nn.Sequential(conv(w, 2 * w), conv(2 * w, 2 * w))      # s4
        self.e4 = nn.Sequential(conv(2 * w, 4 * w), conv(4 * w, 4 * w), conv(4 * w, 4 * w))  # s8
        self.u4 = nn.Sequential(conv(6 * w, 2 * w, 1), conv(2 * w, 2 * w))
        self.u2 = nn.Sequential(conv(3 * w, w, 1), conv(w, w))
        self.u1 = nn.Sequential(conv(w + w // 2, w // 2, 1), conv(w // 2, w // 2))
        self.h8 = nn.Conv2d(4 * w, channels, 1)
        self.h4 = nn.Conv2d(2 * w, channels, 1)
        self.h2 = nn.Conv2d(w, channels, 1)
        self.h1 = nn.Conv2d(w // 2, channels, 1)

    def forward(self, image: torch.Tensor):
        x = image - 0.5
        e1 = self.e1(x)
        e2 = self.e2(F.avg_pool2d(e1, 2))
        e3 = self.e3(F.avg_pool2d(e2, 2))
        e4 = self.e4(F.avg_pool2d(e3, 2))
        up = lambda t: F.interpolate(t, scale_factor=2.0, mode="bilinear", align_corners=False)  # noqa: E731
        u4 = self.u4(torch.cat([up(e4), e3], 1))
        u2 = self.u2(torch.cat([up(u4), e2], 1))
        u1 = self.u1(torch.cat([up(u2), e1], 1))
        return tuple(l2_normalise(h(t)) for h, t in ((self.h8, e4), (self.h4, u4), (self.h2, u2), (self.h1, u1)))


def parameter_count(m: nn.Module) -> int:
    return sum(p.numel() for p in m.parameters())
