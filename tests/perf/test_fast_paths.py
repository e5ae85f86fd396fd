"""The performance paths of liet.models.layers compute what the plain formulas compute.

The layers take shortcuts for speed and memory (group-norm kernels for MUNIT's layer norm,
batch-norm kernels for instance norm, padding that keeps nothing for its backward, each
activation applied after the next padding). These tests compare them, forward and
backward, with straightforward implementations of the formulas (docs/reference.md) in float64, and
check the memory they save. No timing here: speed is measured by benchmarks/bench.py.
"""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from torch import nn

import liet
from liet.models import layers
from liet.models.layers import (
    ConvBlock,
    LayerNorm2d,
    ResBlock,
    _MunitLayerNorm,
    instance_norm,
    pad_like_input,
    run_chain,
)

F64 = torch.float64


def _cl(x: torch.Tensor, cl: bool) -> torch.Tensor:
    return x.contiguous(memory_format=torch.channels_last) if cl else x


# --------------------------------------------------------------------------- formulas
def naive_layer_norm(x, gamma, beta, eps=1e-5):
    flat = x.reshape(x.shape[0], -1)
    mean = flat.mean(1).view(-1, 1, 1, 1)
    std = flat.std(1).view(-1, 1, 1, 1)
    return (x - mean) / (std + eps) * gamma.view(1, -1, 1, 1) + beta.view(1, -1, 1, 1)


def naive_block(block: ConvBlock, x, adain=None):
    pad = block.pad
    if isinstance(pad, nn.ReflectionPad2d):
        x = F.pad(x, pad.padding, mode="reflect")
    elif isinstance(pad, nn.ReplicationPad2d):
        x = F.pad(x, pad.padding, mode="replicate")
    elif isinstance(pad, nn.ZeroPad2d):
        x = F.pad(x, pad.padding)
    x = F.conv2d(x, block.conv.weight, block.conv.bias, block.conv.stride)
    norm = type(block.norm).__name__
    if norm == "InstanceNorm2d":
        x = F.instance_norm(x, eps=1e-5)
    elif norm == "AdaptiveInstanceNorm2d":
        w, b = adain
        x = F.instance_norm(x, eps=1e-5) * w[:, :, None, None] + b[:, :, None, None]
    elif norm == "LayerNorm2d":
        x = naive_layer_norm(x, block.norm.gamma, block.norm.beta)
    act = block.activ
    if isinstance(act, nn.ReLU):
        x = torch.relu(x)
    elif isinstance(act, nn.LeakyReLU):
        x = F.leaky_relu(x, 0.2)
    elif isinstance(act, nn.Tanh):
        x = torch.tanh(x)
    elif not isinstance(act, nn.Identity):
        x = act(x.clone())
    return x


def naive_resblocks(res, x, params=None):
    chunks = None if params is None else params.split(res.dim, dim=1)
    for i, blk in enumerate(res.blocks):
        a1 = a2 = None
        if chunks is not None:
            b1, w1, b2, w2 = chunks[4 * i: 4 * i + 4]
            a1, a2 = (w1, b1), (w2, b2)
        x = x + naive_block(blk.block2, naive_block(blk.block1, x, a1), a2)
    return x


def naive_decoder(g, content, style):
    x = naive_resblocks(g.res, content, g.mlp(style))
    for up in g.ups:
        x = naive_block(up, F.interpolate(x, scale_factor=2.0, mode="nearest"))
    return naive_block(g.out, x)


def naive_sequential(blocks, x):
    for b in blocks:
        x = naive_block(b, x)
    return x


# --------------------------------------------------------------------------- layer norm
@pytest.mark.parametrize("batch", [1, 3])
@pytest.mark.parametrize("cl", [False, True])
def test_layer_norm_matches_formula_forward_and_backward(batch, cl):
    ln = LayerNorm2d(5).double()
    with torch.no_grad():
        ln.beta.normal_()
    x = _cl(torch.randn(batch, 5, 6, 7, dtype=F64) * 0.3 + 2.0, cl).requires_grad_()
    y, ref = ln(x), naive_layer_norm(x, ln.gamma, ln.beta)
    torch.testing.assert_close(y, ref, rtol=0, atol=1e-11)
    gy = torch.randn_like(y)
    got = torch.autograd.grad(y, (x, ln.gamma, ln.beta), gy)
    want = torch.autograd.grad(ref, (x, ln.gamma, ln.beta), gy)
    for a, b in zip(got, want):
        torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-9)


def test_layer_norm_gradcheck_and_constant_map():
    x = torch.randn(2, 3, 4, 4, dtype=F64, requires_grad=True)
    g = torch.rand(3, dtype=F64, requires_grad=True)
    b = torch.randn(3, dtype=F64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda *a: _MunitLayerNorm.apply(*a, 1e-5), (x, g, b))
    with torch.no_grad():  # a constant map normalises to beta, as (x - mean) / (0 + eps) = 0
        ln = LayerNorm2d(3).double()
        torch.testing.assert_close(ln(torch.ones(1, 3, 4, 4, dtype=F64)),
                                   torch.zeros(1, 3, 4, 4, dtype=F64))


def test_layer_norm_bf16_autocast_keeps_dtype_and_layout():
    ln = LayerNorm2d(8)
    x = _cl(torch.randn(1, 8, 6, 6), True)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        y = ln(x.bfloat16())
    assert y.dtype == torch.bfloat16 and y.is_contiguous(memory_format=torch.channels_last)
    torch.testing.assert_close(y.float(), naive_layer_norm(x.bfloat16().float(), ln.gamma, ln.beta),
                               rtol=0.02, atol=0.03)


# --------------------------------------------------------------------------- instance norm
@pytest.mark.parametrize("batch", [1, 2])
@pytest.mark.parametrize("cl", [False, True])
def test_instance_norm_matches_functional(batch, cl):
    x = _cl(torch.randn(batch, 4, 5, 6, dtype=F64), cl).requires_grad_()
    w = torch.randn(batch, 4, dtype=F64, requires_grad=True)
    b = torch.randn(batch, 4, dtype=F64, requires_grad=True)
    y = instance_norm(x, w, b)
    mean, var = x.mean((2, 3), keepdim=True), x.var((2, 3), unbiased=False, keepdim=True)
    ref = (x - mean) / torch.sqrt(var + 1e-5) * w[:, :, None, None] + b[:, :, None, None]
    # (not F.instance_norm: with batch 1 its input gradient is wrong when the incoming
    # gradient is channels-last, as torch.randn_like(y) is here -- torch 2.14)
    torch.testing.assert_close(y, ref, rtol=0, atol=1e-12)
    gy = torch.randn_like(y)
    for a, c in zip(torch.autograd.grad(y, (x, w, b), gy), torch.autograd.grad(ref, (x, w, b), gy)):
        torch.testing.assert_close(a, c, rtol=1e-10, atol=1e-10)
    torch.testing.assert_close(instance_norm(x), F.instance_norm(x), rtol=0, atol=1e-12)
    if batch == 1 and cl:
        assert y.is_contiguous(memory_format=torch.channels_last)


# --------------------------------------------------------------------------- padding
@pytest.mark.parametrize("pad", [nn.ReflectionPad2d(2), nn.ReplicationPad2d(1), nn.ZeroPad2d(1)])
@pytest.mark.parametrize("cl", [False, True])
@pytest.mark.parametrize("large", [False, True])
def test_padding_matches_and_large_inputs_are_not_kept(pad, cl, large, monkeypatch):
    """Both paths pad alike; from PAD_KEEP_NOTHING_MIN_NUMEL elements on (here lowered to
    the test tensor's size) reflect / replicate padding keeps nothing of its input."""
    x = _cl(torch.randn(1, 3, 6, 5, dtype=F64), cl).requires_grad_()
    monkeypatch.setattr(layers, "PAD_KEEP_NOTHING_MIN_NUMEL", x.numel() if large else x.numel() + 1)
    kept = []
    with torch.autograd.graph.saved_tensors_hooks(lambda t: kept.append(t) or t, lambda t: t):
        y = pad_like_input(pad, x)
    torch.testing.assert_close(y, pad(x), rtol=0, atol=0)
    keeps_x = any(t.untyped_storage().data_ptr() == x.untyped_storage().data_ptr() for t in kept)
    assert keeps_x == (not large and not isinstance(pad, nn.ZeroPad2d))
    gy = torch.randn_like(y)
    torch.testing.assert_close(torch.autograd.grad(y, x, gy)[0], torch.autograd.grad(pad(x), x, gy)[0])


def test_padding_under_autocast_stays_bf16_and_equal():
    x = torch.randn(1, 4, 5, 5).bfloat16()
    with torch.autocast("cpu", dtype=torch.bfloat16):
        auto = nn.ReflectionPad2d(1)(x)  # autocast's own choice: float32
        ours = pad_like_input(nn.ReflectionPad2d(1), x)
    assert auto.dtype == torch.float32 and ours.dtype == torch.bfloat16
    assert torch.equal(ours.float(), auto)


# --------------------------------------------------------------------------- chains
@pytest.mark.parametrize("activ", ["relu", "lrelu", "prelu", "selu", "tanh", "none"])
@pytest.mark.parametrize("pad_type", ["reflect", "zero", "replicate"])
def test_deferred_activations_equal_the_sequential_blocks(activ, pad_type):
    blocks = nn.Sequential(
        ConvBlock(3, 4, 3, 1, 1, norm="instance", activ=activ, pad_type=pad_type),
        ConvBlock(4, 5, 4, 2, 1, norm="layer", activ=activ, pad_type=pad_type),
        ConvBlock(5, 5, 1, 1, 0, norm="none", activ=activ, pad_type=pad_type),
    ).double()
    x = torch.randn(2, 3, 8, 8, dtype=F64, requires_grad=True)
    out, last = run_chain(blocks, x)
    y, ref = last(out), naive_sequential(blocks, x)
    torch.testing.assert_close(y, ref, rtol=0, atol=1e-11)
    torch.testing.assert_close(blocks(x), ref, rtol=0, atol=1e-11)
    gy = torch.randn_like(y)
    params = [x, *blocks.parameters()]
    for a, b in zip(torch.autograd.grad(y, params, gy), torch.autograd.grad(ref, params, gy)):
        torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-10)


@pytest.mark.parametrize("norm", ["instance", "adain"])
def test_resblock_equals_formula(norm):
    blk = ResBlock(4, norm=norm).double()
    x = torch.randn(2, 4, 6, 6, dtype=F64, requires_grad=True)
    adain = None
    if norm == "adain":
        adain = [(torch.randn(2, 4, dtype=F64), torch.randn(2, 4, dtype=F64)) for _ in range(2)]
    ref = x + naive_block(blk.block2, naive_block(blk.block1, x, None if adain is None else adain[0]),
                          None if adain is None else adain[1])
    torch.testing.assert_close(blk(x, adain), ref, rtol=0, atol=1e-11)


def test_networks_equal_the_formulas_forward_and_backward():
    model = liet.create_model("usi3d", dim=8, style_dim=4, mlp_dim=16, n_layer=3, dis_dim=8).double()
    dom = model.domains["I"]
    x = torch.rand(1, 3, 64, 64, dtype=F64).mul(2).sub(1).requires_grad_()
    c = dom.content_encoder(x)
    c_ref = naive_resblocks(dom.content_encoder.res, naive_sequential(dom.content_encoder.blocks, x))
    s = dom.style_encoder(x)
    se = dom.style_encoder
    s_ref = se.head(se.pool(naive_sequential(se.blocks, x)))
    y = dom.generator(c, s)
    y_ref = naive_decoder(dom.generator, c_ref, s_ref)
    d = model.discriminate("R", y)
    dis = model.discriminators["R"]
    d_ref, h = [], y_ref
    for i, sc in enumerate(dis.scales):
        h = dis.downsample(h) if i else h
        d_ref.append(sc.head(naive_sequential(sc.blocks, h)))
    for a, b in [(c, c_ref), (s, s_ref), (y, y_ref), *zip(d, d_ref)]:
        torch.testing.assert_close(a, b, rtol=0, atol=1e-10)
    loss = y.square().mean() + sum(o.mean() for o in d)
    loss_ref = y_ref.square().mean() + sum(o.mean() for o in d_ref)
    params = [x, *model.parameters()]
    got = torch.autograd.grad(loss, params, allow_unused=True)
    want = torch.autograd.grad(loss_ref, params, allow_unused=True)
    for a, b in zip(got, want):
        if a is None or b is None:
            assert a is None and b is None
            continue
        torch.testing.assert_close(a, b, rtol=1e-7, atol=1e-9)


def test_decoder_keeps_less_for_backward_than_the_formulas():
    """Under bf16 autocast the decoder keeps each activation once (the padded copy)."""
    g = liet.create_model("usi3d", dim=8, style_dim=4, mlp_dim=16, n_layer=3).domains["R"].generator
    content = torch.randn(1, 32, 16, 16, requires_grad=True)
    style = torch.randn(1, 4, 1, 1)

    def kept_bytes(fn):
        seen = {}

        def pack(t):
            seen[t.untyped_storage().data_ptr()] = t.untyped_storage().nbytes()
            return t
        with torch.autocast("cpu", dtype=torch.bfloat16), \
                torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
            fn()
        return sum(seen.values())

    ours = kept_bytes(lambda: g(content, style))
    naive = kept_bytes(lambda: naive_decoder(g, content, style))
    assert ours < 0.7 * naive, (ours, naive)
