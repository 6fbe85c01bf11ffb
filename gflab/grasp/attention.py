"""Attention operators used by GraspFormer: HIGSA (channel attention, linear in pixels) and plain MSA.

Both modules take a feature map ``x`` of shape B×C×H×W (float32) and return B×C×H×W, so they are
drop-in replacements for each other inside a Grasp Transformer block (the paper's Table 1 compares the two).

- :class:`HIGSA` — hierarchical information-guided self-attention (paper Eq. 6–9; the same construction as
  Retinexformer's illumination-guided MSA). Per head ``i`` with ``d_k = C / k`` channels::

      Q_i, K_i, V_i = P_i W_Qᵢᵀ, P_i W_Kᵢᵀ, P_i W_Vᵢᵀ                     (L × d_k each, W ∈ d_k × d_k)
      A_i  = softmax(K̂_iᵀ Q̂_i / α_i)                                      (d_k × d_k, whatever L is)
      out_i = (P'_i ⊙ V_i) · A_i                                         (L × d_k)
      out   = f_c(concat_i out_i) + pos(V)                               (L × C)

  Cost: 2·L·C²/k multiply-adds for the two products, linear in L = H·W.
- :class:`MSA` — standard multi-head softmax self-attention over pixels (L × L matrix per head, cost 2·L²·C).
  It accepts (and ignores) the hierarchical feature so the block code is identical.

See :mod:`gflab.grasp.graspformer` for the list of reading choices where the paper is ambiguous
(Q/K normalisation, per-head projections, softmax axis, positional term).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


class HIGSA(nn.Module):
    """Hierarchical information-guided self-attention over channels.

    Args:
        dim: channels C of the input feature map (and of the hierarchical feature H_f at this scale).
        heads: number of heads k; ``dim`` must be divisible by ``heads``.
        per_head_proj: True (paper Eq. 7) uses one d_k×d_k projection per head (a grouped 1×1 conv);
            False uses a full C×C projection as Retinexformer does.

    Input: ``x`` B×C×H×W (already layer-normalised), ``h`` B×C×H×W hierarchical feature at the same scale.
    Output: B×C×H×W. With ``return_attn=True`` also the attention matrices, B×k×d_k×d_k.
    """

    def __init__(self, dim: int, heads: int, per_head_proj: bool = True) -> None:
        super().__init__()
        if dim % heads:
            raise ValueError(f"HIGSA: dim {dim} is not divisible by heads {heads}")
        self.dim, self.heads, self.d_k = dim, heads, dim // heads
        groups = heads if per_head_proj else 1
        # Q, K, V: bias-free "connected layers" applied per token (1×1 convs), d_k×d_k per head.
        self.to_qkv = nn.Conv2d(dim, 3 * dim, 1, bias=False, groups=groups)
        # Learnable temperature α_i per head (the paper divides by α_i); stored as log α for positivity.
        self.log_alpha = nn.Parameter(torch.zeros(heads, 1, 1))
        self.proj = nn.Conv2d(dim, dim, 1, bias=True)
        # Learnable positional term (Retinexformer's pos_emb): two depthwise 3×3 convs on V.
        self.pos = nn.Sequential(
            nn.Conv2d(dim, dim, 3, padding=1, groups=dim, bias=False),
            nn.GELU(),
            nn.Conv2d(dim, dim, 3, padding=1, groups=dim, bias=False),
        )
        self.per_head_proj = per_head_proj

    def forward(self, x: torch.Tensor, h: torch.Tensor, return_attn: bool = False):
        b, c, hh, ww = x.shape
        qkv = self.to_qkv(x)
        if self.per_head_proj:
            # grouped conv output is ordered [head0: q,k,v | head1: q,k,v | ...]
            qkv = qkv.view(b, self.heads, 3, self.d_k, hh * ww)
            q, k, v = qkv[:, :, 0], qkv[:, :, 1], qkv[:, :, 2]  # B×k×d_k×L
        else:
            q, k, v = (t.reshape(b, self.heads, self.d_k, hh * ww) for t in qkv.chunk(3, dim=1))
        p = h.reshape(b, self.heads, self.d_k, hh * ww)  # P' split into heads
        # L2-normalise Q and K along the pixels so K̂ᵀQ̂ is a cosine similarity in [-1, 1]
        # whatever L is (Restormer/Retinexformer); without it the logits grow with the image size.
        q = F.normalize(q, dim=-1)
        k = F.normalize(k, dim=-1)
        # A[i, j] = Σ_l K[l, i] Q[l, j] / α  (d_k × d_k); softmax over the input channel i so each
        # output channel j is a convex combination of the guided value channels.
        logits = (k @ q.transpose(-2, -1)) / self.log_alpha.exp()  # B×k×d_k(i)×d_k(j)
        attn = logits.softmax(dim=-2)
        pv = p * v  # P'_i ⊙ V_i, B×k×d_k×L
        out = attn.transpose(-2, -1) @ pv  # out[j, l] = Σ_i A[i, j] (P'V)[i, l]
        out = self.proj(out.reshape(b, c, hh, ww))
        out = out + self.pos(v.reshape(b, c, hh, ww))
        if return_attn:
            return out, attn
        return out


class MSA(nn.Module):
    """Standard multi-head softmax self-attention over pixels (ViT), for the paper's Table-1 comparison.

    Args:
        dim: channels C; heads: number of heads; explicit: True materialises the L×L matrix
            (``softmax(QKᵀ/√d)V``), False calls ``F.scaled_dot_product_attention`` (a fused kernel, same maths).

    Input ``x`` B×C×H×W; ``h`` is accepted for interface compatibility and ignored. Output B×C×H×W.
    """

    def __init__(self, dim: int, heads: int, explicit: bool = False) -> None:
        super().__init__()
        if dim % heads:
            raise ValueError(f"MSA: dim {dim} is not divisible by heads {heads}")
        self.dim, self.heads, self.d_k = dim, heads, dim // heads
        self.to_qkv = nn.Linear(dim, 3 * dim, bias=False)
        self.proj = nn.Linear(dim, dim)
        self.explicit = explicit

    def forward(self, x: torch.Tensor, h: torch.Tensor | None = None, return_attn: bool = False):
        b, c, hh, ww = x.shape
        tokens = x.flatten(2).transpose(1, 2)  # B×L×C
        q, k, v = self.to_qkv(tokens).view(b, -1, 3, self.heads, self.d_k).permute(2, 0, 3, 1, 4)
        if self.explicit or return_attn:
            attn = ((q @ k.transpose(-2, -1)) / math.sqrt(self.d_k)).softmax(dim=-1)  # B×k×L×L
            out = attn @ v
        else:
            attn = None
            out = F.scaled_dot_product_attention(q, k, v)
        out = self.proj(out.transpose(1, 2).reshape(b, -1, c))
        out = out.transpose(1, 2).reshape(b, c, hh, ww)
        if return_attn:
            return out, attn
        return out
