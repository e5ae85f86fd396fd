"""The building blocks compute what docs/reference.md sec. 1 says, checked by hand."""

import pytest
import torch
from torch import nn

from liet.models.layers import MLP, AdaptiveInstanceNorm2d, ConvBlock, LayerNorm2d, ResBlocks


def test_layer_norm_is_munit_not_torch():
    torch.manual_seed(0)
    x = torch.randn(2, 3, 4, 5, dtype=torch.float64)
    ln = LayerNorm2d(3).double()
    with torch.no_grad():
        ln.gamma.copy_(torch.tensor([0.5, 1.0, 2.0]))
        ln.beta.copy_(torch.tensor([0.1, -0.2, 0.3]))
    y = ln(x)
    for b in range(2):
        flat = x[b].flatten()
        mean, std = flat.mean(), flat.std(unbiased=True)
        expect = (x[b] - mean) / (std + 1e-5) * ln.gamma.view(3, 1, 1) + ln.beta.view(3, 1, 1)
        torch.testing.assert_close(y[b], expect)
    # nn.LayerNorm uses the biased variance: the results differ
    ref = nn.functional.layer_norm(x, x.shape[1:], eps=1e-5)
    assert not torch.allclose(ref, (y - ln.beta.view(1, 3, 1, 1)) / ln.gamma.view(1, 3, 1, 1))


def test_layer_norm_init():
    ln = LayerNorm2d(1000)
    assert 0 <= ln.gamma.min() and ln.gamma.max() < 1 and torch.count_nonzero(ln.beta) == 0


def test_adain_uses_given_parameters():
    x = torch.randn(2, 3, 4, 4, dtype=torch.float64)
    w = torch.randn(2, 3, dtype=torch.float64)
    b = torch.randn(2, 3, dtype=torch.float64)
    y = AdaptiveInstanceNorm2d(3)(x, w, b)
    mean = x.mean((2, 3), keepdim=True)
    var = x.var((2, 3), unbiased=False, keepdim=True)
    torch.testing.assert_close(y, (x - mean) / (var + 1e-5).sqrt() * w[..., None, None] + b[..., None, None])
    assert list(AdaptiveInstanceNorm2d(3).parameters()) == []


def test_adain_parameter_order_bias_then_weight():
    blocks = ResBlocks(1, 2, norm="adain").double()
    assert blocks.num_adain_params == 8
    x = torch.randn(1, 2, 5, 5, dtype=torch.float64)
    params = torch.randn(1, 8, dtype=torch.float64)
    b1, w1, b2, w2 = params.split(2, 1)
    blk = blocks.blocks[0]
    h = torch.relu(AdaptiveInstanceNorm2d(2)(blk.block1.conv(blk.block1.pad(x)), w1, b1))
    h = AdaptiveInstanceNorm2d(2)(blk.block2.conv(blk.block2.pad(h)), w2, b2)
    torch.testing.assert_close(blocks(x, params), x + h)


def test_conv_block_pads_explicitly():
    blk = ConvBlock(1, 1, 3, 1, 1, norm="none", activ="none", pad_type="reflect")
    assert blk.conv.padding == (0, 0) and isinstance(blk.pad, nn.ReflectionPad2d)
    assert isinstance(ConvBlock(1, 1, 3, 1, 1, pad_type="zero").pad, nn.ZeroPad2d)
    assert isinstance(ConvBlock(1, 1, 3, 1, 1, pad_type="replicate").pad, nn.ReplicationPad2d)
    with pytest.raises(ValueError, match="unknown padding"):
        ConvBlock(1, 1, 3, 1, 1, pad_type="circularish")
    with pytest.raises(ValueError, match="unknown norm"):
        ConvBlock(1, 1, 3, norm="group")
    lrelu = ConvBlock(1, 1, 1, activ="lrelu").activ
    assert isinstance(lrelu, nn.LeakyReLU) and lrelu.negative_slope == 0.2


def test_mlp_layout():
    mlp = MLP(4, 6, 5, n_blk=3)
    assert [tuple(lin.weight.shape) for lin in mlp.layers] == [(5, 4), (5, 5), (6, 5)]
    out = mlp(torch.randn(2, 4, 1, 1))
    assert out.shape == (2, 6)
    with pytest.raises(ValueError, match="n_blk"):
        MLP(4, 6, 5, n_blk=1)
