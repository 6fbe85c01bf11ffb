"""GR-ConvNet (Kumra, Joshi, Sahin, IROS 2020): generative residual convolutional grasp network.

As the authors' ``GenerativeResnet``: conv 9×9 (32) → conv 4×4/2 (64) → conv 4×4/2 (128), each + BatchNorm + ReLU;
five residual blocks (two 3×3 convs + BN at 128 channels); transposed convs 4×4/2 (64), 4×4/2 (32), 9×9/1 (32),
each + BN + ReLU (the last without BN, as in the original); four 2×2 conv heads with optional dropout.
About 1.9 M parameters for RGB-D input.

Input B×C_in×H×W (H, W divisible by 4; the registry promises divisible by 32). Output:
{"quality","cos","sin","width"} B×1×H×W raw maps.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from gflab.grasp.registry import register_model

OUTPUT_KEYS = ("quality", "cos", "sin", "width")


class ResidualBlock(nn.Module):
    """x + BN(conv3×3(ReLU(BN(conv3×3(x))))). B×C×H×W → B×C×H×W."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(channels, channels, 3, padding=1)
        self.bn1 = nn.BatchNorm2d(channels)
        self.conv2 = nn.Conv2d(channels, channels, 3, padding=1)
        self.bn2 = nn.BatchNorm2d(channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.bn1(self.conv1(x)))
        return x + self.bn2(self.conv2(y))


class GRConvNet(nn.Module):
    """GR-ConvNet. ``channels``: width of the first layer (32 in the paper); ``n_res``: residual blocks (5)."""

    def __init__(self, in_chans: int = 4, channels: int = 32, n_res: int = 5, dropout: float = 0.0) -> None:
        super().__init__()
        c = channels
        self.in_chans = in_chans

        def cbr(conv: nn.Module, out: int) -> nn.Sequential:
            return nn.Sequential(conv, nn.BatchNorm2d(out), nn.ReLU(inplace=True))

        self.down = nn.Sequential(
            cbr(nn.Conv2d(in_chans, c, 9, stride=1, padding=4), c),
            cbr(nn.Conv2d(c, 2 * c, 4, stride=2, padding=1), 2 * c),
            cbr(nn.Conv2d(2 * c, 4 * c, 4, stride=2, padding=1), 4 * c),
        )
        self.res = nn.Sequential(*[ResidualBlock(4 * c) for _ in range(n_res)])
        self.up = nn.Sequential(
            cbr(nn.ConvTranspose2d(4 * c, 2 * c, 4, stride=2, padding=1, output_padding=1), 2 * c),
            cbr(nn.ConvTranspose2d(2 * c, c, 4, stride=2, padding=2, output_padding=1), c),
            nn.ConvTranspose2d(c, c, 9, stride=1, padding=4),
        )
        self.dropout = nn.Dropout(dropout) if dropout > 0 else nn.Identity()
        self.heads = nn.ModuleDict({key: nn.Conv2d(c, 1, kernel_size=2) for key in OUTPUT_KEYS})

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        y = self.up(self.res(self.down(x)))  # B×c×(H+1)×(W+1)
        return {key: head(self.dropout(y)) for key, head in self.heads.items()}


@register_model
def grconvnet(in_chans: int = 4, **kwargs) -> GRConvNet:
    """GR-ConvNet with the paper's width 32 and 5 residual blocks (~1.9 M parameters)."""
    return GRConvNet(in_chans=in_chans, **kwargs)


@register_model
def grconvnet_test(in_chans: int = 4, **kwargs) -> GRConvNet:
    """Tiny random-init GR-ConvNet for tests."""
    kwargs.setdefault("channels", 4)
    kwargs.setdefault("n_res", 1)
    return GRConvNet(in_chans=in_chans, **kwargs)
