"""Grasp model family: registry, output contract, gradients, HIGSA and DCM behaviour, parameter counts."""

from __future__ import annotations

import pytest
import torch

from gflab.errors import GflabError
from gflab.grasp.attention import HIGSA, MSA
from gflab.grasp.graspformer import DCM, GraspFormer
from gflab.grasp.registry import create_model, list_models

KEYS = {"quality", "cos", "sin", "width"}
TEST_MODELS = ["graspformer_test", "ggcnn_test", "grconvnet_test"]
REAL_MODELS = ["graspformer", "graspformer_s", "ggcnn", "grconvnet"]


def _n_params(model: torch.nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def test_list_models_hides_test_variants() -> None:
    assert set(REAL_MODELS) <= set(list_models())
    assert not [n for n in list_models() if n.endswith("_test")]
    assert set(TEST_MODELS) <= set(list_models(include_test=True))


def test_unknown_model_lists_known_names() -> None:
    with pytest.raises(ValueError) as info:
        create_model("graspformer_xxl")
    msg = str(info.value)
    assert "graspformer_xxl" in msg
    for name in REAL_MODELS:
        assert name in msg
    assert isinstance(info.value, GflabError)


@pytest.mark.parametrize("name", TEST_MODELS + REAL_MODELS)
def test_output_contract(name: str) -> None:
    torch.manual_seed(0)
    model = create_model(name).eval()
    sizes = [(64, 64), (64, 96)] if name.endswith("_test") or name == "ggcnn" else [(64, 64)]
    with torch.no_grad():
        for h, w in sizes:
            out = model(torch.randn(2 if name.endswith("_test") else 1, 4, h, w))
            assert set(out) == KEYS
            for key, value in out.items():
                assert value.shape[1:] == (1, h, w), (name, key, value.shape)
                assert value.dtype == torch.float32
                assert torch.isfinite(value).all()


@pytest.mark.parametrize("name", TEST_MODELS)
def test_full_frame_and_channels(name: str) -> None:
    """The full 640×480 frame, and a depth-only (1-channel) model."""
    with torch.no_grad():
        out = create_model(name).eval()(torch.randn(1, 4, 480, 640))
        assert all(v.shape == (1, 1, 480, 640) for v in out.values())
        out = create_model(name, in_chans=1).eval()(torch.randn(1, 1, 64, 96))
        assert all(v.shape == (1, 1, 64, 96) for v in out.values())


def _loss(out: dict[str, torch.Tensor], target: dict[str, torch.Tensor]) -> torch.Tensor:
    return sum(torch.nn.functional.smooth_l1_loss(out[k], target[k]) for k in KEYS)


@pytest.mark.parametrize("name", TEST_MODELS + ["graspformer_s"])
def test_gradients_reach_every_parameter(name: str) -> None:
    torch.manual_seed(1)
    model = create_model(name).train()
    x = torch.randn(2, 4, 64, 64)
    target = {"quality": torch.rand(2, 1, 64, 64), "cos": torch.rand(2, 1, 64, 64) * 2 - 1,
              "sin": torch.rand(2, 1, 64, 64) * 2 - 1, "width": torch.rand(2, 1, 64, 64)}
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    dcm_before = {n: p.detach().clone() for n, p in model.named_parameters() if ".alpha" in n or ".beta" in n}
    # one step moves the zero-initialised DCM α/β; then every gradient must be present and finite
    for _ in range(2):
        opt.zero_grad()
        loss = _loss(model(x), target)
        loss.backward()
        for pname, p in model.named_parameters():
            assert p.grad is not None, f"{name}: no gradient for {pname}"
            assert torch.isfinite(p.grad).all(), f"{name}: non-finite gradient for {pname}"
        opt.step()
    grads = {n: p.grad.abs().sum().item() for n, p in model.named_parameters()}
    if name.startswith("graspformer"):
        # GELU everywhere, no dead units: every parameter tensor gets a non-zero gradient
        assert all(g > 0 for g in grads.values()), [n for n, g in grads.items() if g == 0]
        assert dcm_before, "GraspFormer has DCM parameters"
        for n, before in dcm_before.items():
            assert not torch.equal(before, dict(model.named_parameters())[n].detach()), f"{n} did not move"
    else:
        assert sum(g > 0 for g in grads.values()) >= 0.9 * len(grads)


def test_graspformer_msa_variant_and_bad_size() -> None:
    model = create_model("graspformer_test", attn="msa").eval()
    assert any(isinstance(m, MSA) for m in model.modules())
    assert not any(isinstance(m, HIGSA) for m in model.modules())
    with torch.no_grad():
        out = model(torch.randn(1, 4, 64, 96))
    assert all(v.shape == (1, 1, 64, 96) for v in out.values())
    with pytest.raises(ValueError, match="divisible by 32"):
        model(torch.randn(1, 4, 60, 64))


@pytest.mark.parametrize("hw", [(8, 8), (16, 24), (40, 40)])
def test_higsa_attention_is_dk_by_dk(hw: tuple[int, int]) -> None:
    torch.manual_seed(0)
    attn_mod = HIGSA(dim=16, heads=2)
    x, h = torch.randn(3, 16, *hw), torch.randn(3, 16, *hw)
    out, attn = attn_mod(x, h, return_attn=True)
    assert out.shape == x.shape
    assert attn.shape == (3, 2, 8, 8)  # B × heads × d_k × d_k, independent of the number of pixels
    # softmax over the input-channel axis: each output channel's weights sum to one
    torch.testing.assert_close(attn.sum(dim=-2), torch.ones(3, 2, 8))


def test_higsa_matches_paper_formula() -> None:
    """Cross-check against a direct per-head transcription of Eq. 7–9 (tokens L × d_k)."""
    torch.manual_seed(0)
    dim, heads, hh, ww = 12, 3, 5, 7
    d = dim // heads
    mod = HIGSA(dim, heads)
    with torch.no_grad():
        mod.log_alpha.copy_(torch.randn(heads, 1, 1) * 0.3)
    x, hf = torch.randn(1, dim, hh, ww), torch.randn(1, dim, hh, ww)
    P = x[0].reshape(dim, -1).T  # L × C
    Pp = hf[0].reshape(dim, -1).T
    w = mod.to_qkv.weight[:, :, 0, 0]  # (3C) × d_k, grouped: [head i: Wq, Wk, Wv]
    outs, vs = [], []
    for i in range(heads):
        Pi, Ppi = P[:, i * d:(i + 1) * d], Pp[:, i * d:(i + 1) * d]
        Wq, Wk, Wv = w[3 * d * i:3 * d * i + d], w[3 * d * i + d:3 * d * i + 2 * d], w[3 * d * i + 2 * d:3 * d * (i + 1)]
        Q, K, V = Pi @ Wq.T, Pi @ Wk.T, Pi @ Wv.T  # L × d_k
        Q, K = Q / Q.norm(dim=0, keepdim=True), K / K.norm(dim=0, keepdim=True)
        A = torch.softmax((K.T @ Q) / mod.log_alpha[i].exp(), dim=0)  # d_k × d_k
        outs.append((Ppi * V) @ A)  # Eq. 9
        vs.append(V)
    cat = torch.cat(outs, dim=1)  # L × C
    ref = cat @ mod.proj.weight[:, :, 0, 0].T + mod.proj.bias
    ref = ref + mod.pos(torch.cat(vs, dim=1).T.reshape(1, dim, hh, ww))[0].reshape(dim, -1).T
    got = mod(x, hf)[0].reshape(dim, -1).T
    torch.testing.assert_close(got, ref, atol=1e-5, rtol=1e-5)


def test_msa_explicit_equals_fused() -> None:
    torch.manual_seed(0)
    a, b = MSA(16, 2, explicit=True), MSA(16, 2, explicit=False)
    b.load_state_dict(a.state_dict())
    x = torch.randn(2, 16, 6, 10)
    out, attn = a(x, None, return_attn=True)
    assert attn.shape == (2, 2, 60, 60)
    torch.testing.assert_close(out, b(x), atol=1e-5, rtol=1e-5)


def test_dcm_identity_at_init_and_variants_differ() -> None:
    torch.manual_seed(0)
    x = torch.randn(2, 6, 9, 11)
    variants = {
        "base": dict(), "l1": dict(norm="l1"), "absolute": dict(relative=False), "sum": dict(reduce="sum"),
    }
    mods = {k: DCM(6, **v) for k, v in variants.items()}
    for k, m in mods.items():
        torch.testing.assert_close(m(x), x, msg=f"DCM {k} is not the identity at init")
    noskip = DCM(6, skip=False)
    assert not torch.allclose(noskip(x), x)
    torch.manual_seed(1)
    alpha, beta = torch.randn(1, 6, 1, 1), torch.randn(1, 6, 1, 1)
    outs = {}
    for k, m in {**mods, "noskip": noskip}.items():
        with torch.no_grad():
            m.alpha.copy_(alpha)
            m.beta.copy_(beta)
        outs[k] = m(x)
    names = list(outs)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            assert not torch.allclose(outs[a], outs[b]), f"DCM variants {a} and {b} coincide"


def test_dcm_known_answer() -> None:
    """Channel c constant = c+1 over a 2×2 map: ||F_c||_2 = 2(c+1), mean over 3 channels = 4."""
    x = torch.arange(1.0, 4.0).view(1, 3, 1, 1).expand(1, 3, 2, 2).contiguous()
    m = DCM(3)
    with torch.no_grad():
        m.alpha.fill_(1.0)
        m.beta.fill_(0.5)
    nf = torch.tensor([2.0, 4.0, 6.0]) / 4.0
    expected = x + x * nf.view(1, 3, 1, 1) + 0.5
    torch.testing.assert_close(m(x), expected)
    m_sum = DCM(3, reduce="sum")
    with torch.no_grad():
        m_sum.alpha.fill_(1.0)
    torch.testing.assert_close(m_sum(x), x + x * (torch.tensor([2.0, 4.0, 6.0]) / 12.0).view(1, 3, 1, 1))


def test_parameter_counts() -> None:
    counts = {name: _n_params(create_model(name)) for name in REAL_MODELS}
    print("parameter counts (in_chans=4):", counts)
    assert abs(counts["grconvnet"] - 1.9e6) / 1.9e6 < 0.10
    assert _n_params(create_model("ggcnn", in_chans=1)) == 62420  # GG-CNN's "62k" (depth input)
    assert counts["graspformer_s"] < counts["graspformer"]
    gf = create_model("graspformer")
    assert isinstance(gf, GraspFormer)
    # paper configuration: channels 32/64/128/256 and heads 1/2/4/8 at the four scales
    dims = [stage[0].attn.dim for stage in gf.stages]
    heads = [stage[0].attn.heads for stage in gf.stages]
    assert dims == [32, 64, 128, 256] and heads == [1, 2, 4, 8]
    assert gf.fuse[0].out_channels == 256
