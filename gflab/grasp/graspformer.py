"""GraspFormer: an encoder–decoder grasp detector with Grasp Transformer blocks (GTB) and deep channel modulators.

Input: B×C_in×H×W float32 (C_in = 4 for RGB-D normalised as in :mod:`gflab.grasp.preprocess`), H and W
divisible by 32. Output: dict of four B×1×H×W raw (linear) maps ``quality``, ``cos``, ``sin``, ``width``
(trained against quality ∈ [0, 1], cos 2θ, sin 2θ and width / width_norm ∈ [0, 1]).

Architecture (paper §Method; "Retinexformer" = Cai et al., ICCV 2023, whose illumination-guided attention the
paper's HIGSA follows term for term)::

    (H_f, I_f) = ε(x)                               hierarchical information estimator, full resolution
    F_1 = LN(PatchEmbed_4×4/4(I_f))                 non-overlapping patches → 1/4, C_1
    h_1 = Conv4×4/2(Conv4×4/2(H_f))                 H_f brought to 1/4 with 4×4 stride-2 convs
    F_s = GTB^{d_s}(F_s, h_s),  s = 1..4            scales 1/4, 1/8, 1/16, 1/32; C = 32/64/128/256, heads 1/2/4/8
    F_{s+1} = PatchMerge_2×2/2(F_s), h_{s+1} = Conv4×4/2(h_s)
    U_s = DCM(ConvT2×2/2^(s-1)(F_s))                 every level up-sampled to 1/4 at width D = 256
    U = DCM(Conv1×1(concat U_s))                     fused at width D                    (DCM 1 of 3)
    U = DCM(GELU(ConvT4×4/2(U)))  → 1/2              (DCM 2 of 3)
    U = DCM(GELU(ConvT4×4/2(U)))  → 1/1              (DCM 3 of 3)
    quality, cos, sin, width = four 1×1 conv heads on U

Where the paper is ambiguous, this is the reading implemented (each is a constructor option where it matters):

1. Estimator ε. The paper only says "convolutional operators" producing H_f and I_f. We follow Retinexformer's
   illumination estimator: concat(x, mean_c(x)) → 1×1 conv → depthwise 5×5 conv = H_f (``hf_chans`` channels,
   full resolution); a 1×1 conv of H_f gives a per-pixel modulation map M and I_f = x + x ⊙ M (same channels as x).
2. Scale of H_f. Eq. 3 gives H_f at the input's H×W but HIGSA's largest scale is 1/4 (after the patch embedding);
   the paper says smaller scales use 4×4 stride-2 convs, so we use two of them to go from 1/1 to 1/4 (the
   second maps to C_1 channels), then one per further scale (C_s → C_{s+1}). They are plain linear convs, as in
   Retinexformer.
3. Patch embedding: a 4×4 stride-4 conv + LayerNorm (non-overlapping patches). Down-sampling between stages is
   not specified; we use non-overlapping 2×2 stride-2 patch merging (conv) + LayerNorm.
4. Blocks per stage: not given in the paper. Default ``depths=(1, 2, 2, 2)`` for the full model.
5. HIGSA projections: Eq. 7 gives one d_k×d_k matrix per head (block-diagonal over C); we implement that
   (grouped 1×1 conv). ``per_head_proj=False`` gives Retinexformer's full C×C projection.
6. HIGSA attention: ``softmax(K_iᵀ Q_i / α_i)`` with α_i learnable per head (stored as log α, init α = 1).
   Like Retinexformer/Restormer we L2-normalise Q and K along the pixel axis first — the paper does not
   mention it, but without it the d_k×d_k logits scale with the number of pixels and the softmax saturates at
   640×480. The softmax runs over the input-channel axis so each output channel mixes value channels with
   weights summing to 1 (Retinexformer's ``attn @ v``). The attention matrix is d_k×d_k whatever H×W is;
   ``HIGSA.forward(..., return_attn=True)`` exposes it.
7. "P'_i · V_i" in Eq. 9 is called matrix multiplication in the text, but P'_i and V_i are both L×d_k, so it can
   only be the element-wise product (Retinexformer: ``v * illu_attn``); we use ⊙.
8. Positional encoding "of learnable parameters": Retinexformer's ``pos_emb`` — depthwise 3×3 conv, GELU,
   depthwise 3×3 conv applied to V, added after the output projection (resolution-agnostic, unlike a table).
9. MLP of the GTB: Retinexformer's conv feed-forward (1×1 conv C→rC, GELU, depthwise 3×3, GELU, 1×1 conv rC→C),
   ``mlp_ratio`` r = 4 (full). LN is LayerNorm over channels at every pixel.
10. Decoder. Level s is up-sampled to 1/4 by s-1 transposed 2×2 stride-2 convs (level 1: a 1×1 conv), the last
    one mapping to width D (a single 8×8 stride-8 transposed conv for level 4 would hold 4.2 M weights), then
    calibrated by a DCM; the four levels are concatenated and fused by a 1×1 conv (+GELU) to width D (paper: 256).
    The two transposed convs to full resolution are 4×4 stride-2 (GR-ConvNet style) and shrink the width to D/4
    and D/8 — keeping 256 channels at full resolution would cost ~13 GMAC per 224² image for one layer; the
    paper does not give these widths. The "three DCMs" sit after the fusion and after each transposed conv.
    Heads: four 1×1 convs (raw linear outputs).
11. DCM (deep channel modulator), paper: ``F_i = α·NF(G(F)_i) + F_i + β`` with ``G(F)_i = ||F_i||_2`` over space and
    ``NF = g_i / Σ_j g_j``. Taken literally, α·NF adds a per-channel constant that does not depend on the pixel,
    which cannot "calibrate" a channel; we read it as ConvNeXt-V2's GRN: ``out = F + α·(F·NF) + β``, α, β zero
    initialised per channel (so a DCM is the identity at init). Ablations (paper Table 4) as options:
    ``norm="l1"`` (||F_i||_1), ``relative=False`` (NF = 1/Σ_j g_j — 1/mean_j g_j with ``reduce="mean"`` — the
    same for every channel), ``skip=False``
    (out = α·(F·NF) + β; there α is initialised to 1, since α = 0 would output the constant β and pass no gradient
    to the layers below). ``reduce="mean"`` (default) divides by the mean over channels instead of the sum,
    i.e. NF·C, as GRN does: the paper's sum makes NF ≈ 1/C, so a zero-initialised α would need to grow to ~C to
    have an effect, which AdamW at lr 1e-4 does not do in a training run. It is the same function family (α
    rescaled by C); ``reduce="sum"`` gives the paper's literal normalisation.
12. ``attn="msa"`` replaces HIGSA with standard softmax multi-head self-attention over pixels (no H_f guidance),
    the "transformer" row of the paper's Table 1.
"""

from __future__ import annotations

from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from gflab.grasp.attention import HIGSA, MSA
from gflab.grasp.registry import register_model

OUTPUT_KEYS = ("quality", "cos", "sin", "width")


class LayerNorm2d(nn.LayerNorm):
    """LayerNorm over the channel axis of a B×C×H×W tensor (per pixel)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x.permute(0, 2, 3, 1)
        x = F.layer_norm(x, self.normalized_shape, self.weight, self.bias, self.eps)
        return x.permute(0, 3, 1, 2)


class DCM(nn.Module):
    """Deep channel modulator (see the module docstring, point 11).

    Args:
        channels: C. norm: "l2" | "l1" aggregation over space. relative: NF = g_i/Σg (True) or 1/Σg (False).
        skip: add the input back. reduce: "mean" (GRN, default) or "sum" (paper's literal denominator).
        eps: added to the denominator.

    Input/output: B×C×H×W.
    """

    def __init__(self, channels: int, norm: str = "l2", relative: bool = True, skip: bool = True,
                 reduce: str = "mean", eps: float = 1e-6) -> None:
        super().__init__()
        if norm not in ("l2", "l1"):
            raise ValueError(f"DCM: norm must be 'l2' or 'l1', got {norm!r}")
        if reduce not in ("mean", "sum"):
            raise ValueError(f"DCM: reduce must be 'mean' or 'sum', got {reduce!r}")
        self.norm, self.relative, self.skip, self.reduce, self.eps = norm, relative, skip, reduce, eps
        self.alpha = nn.Parameter(torch.full((1, channels, 1, 1), 0.0 if skip else 1.0))
        self.beta = nn.Parameter(torch.zeros(1, channels, 1, 1))

    def normalised_importance(self, x: torch.Tensor) -> torch.Tensor:
        """NF, B×C×1×1 (or B×1×1×1 when ``relative=False``)."""
        if self.norm == "l2":
            g = torch.linalg.vector_norm(x, ord=2, dim=(2, 3), keepdim=True)
        else:
            g = x.abs().sum(dim=(2, 3), keepdim=True)
        denom = g.mean(dim=1, keepdim=True) if self.reduce == "mean" else g.sum(dim=1, keepdim=True)
        denom = denom + self.eps
        return g / denom if self.relative else 1.0 / denom

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.alpha * (x * self.normalised_importance(x)) + self.beta
        return x + out if self.skip else out


class FeedForward(nn.Module):
    """GTB MLP: 1×1 conv C→rC, GELU, depthwise 3×3, GELU, 1×1 conv rC→C. B×C×H×W → B×C×H×W."""

    def __init__(self, dim: int, ratio: float = 4.0) -> None:
        super().__init__()
        hidden = int(dim * ratio)
        self.net = nn.Sequential(
            nn.Conv2d(dim, hidden, 1, bias=False),
            nn.GELU(),
            nn.Conv2d(hidden, hidden, 3, padding=1, groups=hidden, bias=False),
            nn.GELU(),
            nn.Conv2d(hidden, dim, 1, bias=False),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class GraspTransformerBlock(nn.Module):
    """GTB: ``S = F + Attn(LN(F), H_f)``, ``F' = S + MLP(LN(S))``. F, H_f: B×C×H×W → B×C×H×W."""

    def __init__(self, dim: int, heads: int, mlp_ratio: float = 4.0, attn: str = "higsa",
                 per_head_proj: bool = True) -> None:
        super().__init__()
        self.norm1 = LayerNorm2d(dim)
        if attn == "higsa":
            self.attn: nn.Module = HIGSA(dim, heads, per_head_proj=per_head_proj)
        elif attn == "msa":
            self.attn = MSA(dim, heads)
        else:
            raise ValueError(f"attn must be 'higsa' or 'msa', got {attn!r}")
        self.norm2 = LayerNorm2d(dim)
        self.mlp = FeedForward(dim, mlp_ratio)

    def forward(self, x: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(self.norm1(x), h)
        return x + self.mlp(self.norm2(x))


class HierarchicalEstimator(nn.Module):
    """ε: x (B×C_in×H×W) → (H_f: B×hf_chans×H×W, I_f: B×C_in×H×W). See module docstring, point 1."""

    def __init__(self, in_chans: int, hf_chans: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(in_chans + 1, hf_chans, 1)
        self.depth_conv = nn.Conv2d(hf_chans, hf_chans, 5, padding=2, groups=hf_chans)
        self.to_map = nn.Conv2d(hf_chans, in_chans, 1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h_f = self.depth_conv(self.conv1(torch.cat([x, x.mean(dim=1, keepdim=True)], dim=1)))
        i_f = x + x * self.to_map(h_f)
        return h_f, i_f


class GraspFormer(nn.Module):
    """GraspFormer grasp detector.

    Args:
        in_chans: input channels (4 = RGB-D). dims: encoder channels per scale (1/4..1/32).
        heads: attention heads per scale. depths: GTBs per scale. mlp_ratio: GTB MLP expansion.
        decoder_dim: fused decoder width D (paper 256); the two full-resolution transposed convs use
            ``up_dims`` (default (D/4, D/8)). hf_chans: channels of H_f at full resolution (default dims[0]/2).
        attn: "higsa" | "msa". per_head_proj: see module docstring point 5.
        dcm_norm, dcm_relative, dcm_skip, dcm_reduce: DCM options (point 11).

    forward: B×in_chans×H×W (H, W divisible by 32) → {"quality","cos","sin","width"}: B×1×H×W each.
    """

    def __init__(self, in_chans: int = 4, dims: Sequence[int] = (32, 64, 128, 256),
                 heads: Sequence[int] = (1, 2, 4, 8), depths: Sequence[int] = (1, 2, 2, 2),
                 mlp_ratio: float = 4.0, decoder_dim: int = 256, up_dims: Sequence[int] | None = None,
                 hf_chans: int | None = None, attn: str = "higsa", per_head_proj: bool = True,
                 dcm_norm: str = "l2", dcm_relative: bool = True, dcm_skip: bool = True,
                 dcm_reduce: str = "mean") -> None:
        super().__init__()
        dims, heads, depths = tuple(dims), tuple(heads), tuple(depths)
        if not (len(dims) == len(heads) == len(depths) == 4):
            raise ValueError("GraspFormer: dims, heads and depths need 4 entries (scales 1/4..1/32)")
        self.in_chans = in_chans
        hf_chans = hf_chans or max(dims[0] // 2, 4)
        up_dims = tuple(up_dims) if up_dims is not None else (max(decoder_dim // 4, 8), max(decoder_dim // 8, 8))

        def dcm(c: int) -> DCM:
            return DCM(c, norm=dcm_norm, relative=dcm_relative, skip=dcm_skip, reduce=dcm_reduce)

        self.estimator = HierarchicalEstimator(in_chans, hf_chans)
        # H_f: full resolution → 1/4 (two 4×4 stride-2 convs), then one per scale.
        self.hf_to_quarter = nn.Sequential(
            nn.Conv2d(hf_chans, hf_chans, 4, stride=2, padding=1, bias=False),
            nn.Conv2d(hf_chans, dims[0], 4, stride=2, padding=1, bias=False),
        )
        self.hf_down = nn.ModuleList(
            nn.Conv2d(dims[i], dims[i + 1], 4, stride=2, padding=1, bias=False) for i in range(3)
        )
        self.patch_embed = nn.Sequential(nn.Conv2d(in_chans, dims[0], 4, stride=4), LayerNorm2d(dims[0]))
        self.merges = nn.ModuleList(
            nn.Sequential(nn.Conv2d(dims[i], dims[i + 1], 2, stride=2), LayerNorm2d(dims[i + 1])) for i in range(3)
        )
        self.stages = nn.ModuleList(
            nn.ModuleList(
                GraspTransformerBlock(dims[i], heads[i], mlp_ratio, attn=attn, per_head_proj=per_head_proj)
                for _ in range(depths[i])
            )
            for i in range(4)
        )
        # Decoder: every level to 1/4 at width D, DCM-calibrated, fused.
        lateral: list[nn.Module] = [nn.Conv2d(dims[0], decoder_dim, 1)]
        for i in range(1, 4):
            # i transposed 2×2 stride-2 convs (×2^i); the last one maps to width D.
            chans = [dims[i]] * i + [decoder_dim]
            lateral.append(nn.Sequential(*(nn.ConvTranspose2d(chans[j], chans[j + 1], 2, stride=2) for j in range(i))))
        self.lateral = nn.ModuleList(lateral)
        self.lateral_dcm = nn.ModuleList(dcm(decoder_dim) for _ in range(4))
        self.fuse = nn.Sequential(nn.Conv2d(4 * decoder_dim, decoder_dim, 1), nn.GELU())
        self.fuse_dcm = dcm(decoder_dim)
        self.up1 = nn.Sequential(nn.ConvTranspose2d(decoder_dim, up_dims[0], 4, stride=2, padding=1), nn.GELU())
        self.up1_dcm = dcm(up_dims[0])
        self.up2 = nn.Sequential(nn.ConvTranspose2d(up_dims[0], up_dims[1], 4, stride=2, padding=1), nn.GELU())
        self.up2_dcm = dcm(up_dims[1])
        self.heads = nn.ModuleDict({k: nn.Conv2d(up_dims[1], 1, 1) for k in OUTPUT_KEYS})

    def forward_features(self, x: torch.Tensor) -> list[torch.Tensor]:
        """Encoder: B×C_in×H×W → four feature maps B×C_s×H/2^(s+1)×W/2^(s+1), s = 1..4."""
        if x.shape[-2] % 32 or x.shape[-1] % 32:
            raise ValueError(f"GraspFormer: H and W must be divisible by 32, got {tuple(x.shape[-2:])}")
        h_f, i_f = self.estimator(x)
        h = self.hf_to_quarter(h_f)
        f = self.patch_embed(i_f)
        feats = []
        for s in range(4):
            if s > 0:
                f = self.merges[s - 1](f)
                h = self.hf_down[s - 1](h)
            for block in self.stages[s]:
                f = block(f, h)
            feats.append(f)
        return feats

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        feats = self.forward_features(x)
        ups = [dcm(lat(f)) for f, lat, dcm in zip(feats, self.lateral, self.lateral_dcm)]
        u = self.fuse_dcm(self.fuse(torch.cat(ups, dim=1)))
        u = self.up1_dcm(self.up1(u))
        u = self.up2_dcm(self.up2(u))
        return {k: head(u) for k, head in self.heads.items()}


@register_model
def graspformer(in_chans: int = 4, **kwargs) -> GraspFormer:
    """The paper's configuration: channels 32/64/128/256, heads 1/2/4/8, decoder width 256."""
    cfg = dict(dims=(32, 64, 128, 256), heads=(1, 2, 4, 8), depths=(1, 2, 2, 2), mlp_ratio=4.0, decoder_dim=256)
    cfg.update(kwargs)
    return GraspFormer(in_chans=in_chans, **cfg)


@register_model
def graspformer_s(in_chans: int = 4, **kwargs) -> GraspFormer:
    """Small GraspFormer for CPU training: channels 16/32/64/128, heads 1/2/4/8, decoder width 64."""
    cfg = dict(dims=(16, 32, 64, 128), heads=(1, 2, 4, 8), depths=(1, 1, 2, 1), mlp_ratio=2.0, decoder_dim=64,
               up_dims=(32, 16), hf_chans=8)
    cfg.update(kwargs)
    return GraspFormer(in_chans=in_chans, **cfg)


@register_model
def graspformer_test(in_chans: int = 4, **kwargs) -> GraspFormer:
    """Tiny random-init GraspFormer for tests (not a usable detector)."""
    cfg = dict(dims=(8, 16, 16, 32), heads=(1, 2, 2, 4), depths=(1, 1, 1, 1), mlp_ratio=1.0, decoder_dim=16,
               up_dims=(8, 8), hf_chans=4)
    cfg.update(kwargs)
    return GraspFormer(in_chans=in_chans, **cfg)
