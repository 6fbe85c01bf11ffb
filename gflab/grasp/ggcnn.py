"""GG-CNN (Morrison, Corke, Leitner, RSS 2018): a small fully-convolutional generative grasping network.

Layers as in the authors' ``ggcnn.py``: convs 9×9/3 (32), 5×5/2 (16), 3×3/2 (8), transposed convs 3×3/2 (8),
5×5/2 (16), 9×9/3 (32), four 2×2 conv heads; ReLU after every hidden layer. With one (depth) input channel it has
62 420 parameters (the paper's "62k"); with RGB-D input (4 channels) 70 196.

Input B×C_in×H×W (H, W divisible by 32; the original used 300×300). The stride-3 layers do not divide such
sizes exactly, so the decoded maps (a few pixels off) are bilinearly resized to H×W before the heads' output is
returned — a documented deviation from the original, which padded for 300×300 only.
Output: {"quality","cos","sin","width"} B×1×H×W raw maps.
"""

from __future__ import annotations

from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from gflab.grasp.registry import register_model

OUTPUT_KEYS = ("quality", "cos", "sin", "width")


class GGCNN(nn.Module):
    """GG-CNN. ``filters``: channels of the 6 hidden layers; ``kernels``/``strides``: their kernel sizes/strides."""

    def __init__(self, in_chans: int = 4, filters: Sequence[int] = (32, 16, 8, 8, 16, 32),
                 kernels: Sequence[int] = (9, 5, 3, 3, 5, 9), strides: Sequence[int] = (3, 2, 2, 2, 2, 3)) -> None:
        super().__init__()
        f, k, s = list(filters), list(kernels), list(strides)
        self.in_chans = in_chans
        self.encoder = nn.Sequential(
            nn.Conv2d(in_chans, f[0], k[0], stride=s[0], padding=3), nn.ReLU(inplace=True),
            nn.Conv2d(f[0], f[1], k[1], stride=s[1], padding=2), nn.ReLU(inplace=True),
            nn.Conv2d(f[1], f[2], k[2], stride=s[2], padding=1), nn.ReLU(inplace=True),
        )
        self.decoder = nn.Sequential(
            nn.ConvTranspose2d(f[2], f[3], k[3], stride=s[3], padding=1, output_padding=1), nn.ReLU(inplace=True),
            nn.ConvTranspose2d(f[3], f[4], k[4], stride=s[4], padding=2, output_padding=1), nn.ReLU(inplace=True),
            nn.ConvTranspose2d(f[4], f[5], k[5], stride=s[5], padding=3, output_padding=1), nn.ReLU(inplace=True),
        )
        self.heads = nn.ModuleDict({key: nn.Conv2d(f[5], 1, kernel_size=2) for key in OUTPUT_KEYS})

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        h, w = x.shape[-2:]
        y = self.decoder(self.encoder(x))
        if y.shape[-2:] != (h + 1, w + 1):  # 2×2 heads take one pixel off
            y = F.interpolate(y, size=(h + 1, w + 1), mode="bilinear", align_corners=False)
        return {key: head(y) for key, head in self.heads.items()}


@register_model
def ggcnn(in_chans: int = 4, **kwargs) -> GGCNN:
    """GG-CNN with the original layer sizes (62k parameters for depth-only input)."""
    return GGCNN(in_chans=in_chans, **kwargs)


@register_model
def ggcnn_test(in_chans: int = 4, **kwargs) -> GGCNN:
    """Tiny random-init GG-CNN for tests."""
    kwargs.setdefault("filters", (8, 4, 4, 4, 4, 8))
    return GGCNN(in_chans=in_chans, **kwargs)
