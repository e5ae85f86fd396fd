"""Building blocks shared by every network of the zoo (docs/reference.md).

All blocks work on (B, C, H, W) feature maps. Nothing here mutates a module at run
time: AdaIN parameters are passed to ``forward`` explicitly.

Performance notes (what the forward passes do beyond the formulas; none of it changes the
result beyond float rounding, tests/perf/test_fast_paths.py compares each with the plain
formula in float64, forward and backward):

- Under autocast, explicit padding runs in the dtype of its input (autocast would run
  ``reflection_pad2d`` in float32: a bfloat16 activation cast up, padded and cast down
  again by the next convolution, the same values at 3x the traffic), and reflect /
  replicate padding of large tensors keeps nothing but the input's shape for its backward
  (ATen's keeps the whole input alive; small tensors use ATen's, which is faster:
  :data:`PAD_KEEP_NOTHING_MIN_NUMEL`).
- Each block's activation is applied *after* the next block's padding
  (:meth:`ConvBlock.pre_activation`, :func:`run_chain`): activations are elementwise and
  map 0 to 0, so this is exact, and the padded tensor that the next convolution keeps
  for its backward is then the same tensor the activation keeps -- every activation is
  stored once instead of twice.
- Instance normalisation (:func:`instance_norm`) runs the batch-norm kernel on the
  (1, B * C, H, W) view, which keeps a channels-last input channels-last
  (``F.instance_norm`` returns a contiguous tensor: two layout conversions around every
  normalisation), and AdaIN folds its per-sample affine into the same kernel.
- :class:`LayerNorm2d` (MUNIT's, unbiased std, eps outside the root) runs on the one-group
  group-norm kernels plus an exact correction (:class:`_MunitLayerNorm`); under autocast
  it returns the input's dtype (its consumer, a convolution, rounds to it anyway).
- Tracing, scripting, ONNX export and ``torch.compile`` see the plain formulas.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch.autograd.function import once_differentiable

__all__ = [
    "ACTIVATIONS",
    "PADDINGS",
    "make_activation",
    "LayerNorm2d",
    "AdaptiveInstanceNorm2d",
    "InstanceNorm2d",
    "instance_norm",
    "pad_like_input",
    "ConvBlock",
    "run_chain",
    "ResBlock",
    "ResBlocks",
    "MLP",
]

ACTIVATIONS = ("relu", "lrelu", "prelu", "selu", "tanh", "none")
PADDINGS = ("reflect", "zero", "replicate")
NORMS = ("none", "batch", "instance", "layer", "adain")


def make_activation(name: str) -> nn.Module:
    """The activation module called ``name`` (one of :data:`ACTIVATIONS`); lrelu slope 0.2."""
    if name == "relu":
        return nn.ReLU(inplace=True)
    if name == "lrelu":
        return nn.LeakyReLU(0.2, inplace=True)
    if name == "prelu":
        return nn.PReLU()
    if name == "selu":
        return nn.SELU(inplace=True)
    if name == "tanh":
        return nn.Tanh()
    if name == "none":
        return nn.Identity()
    raise ValueError(f"unknown activation {name!r}; valid: {', '.join(ACTIVATIONS)}")


def _make_padding(name: str, size: int) -> nn.Module:
    if size == 0:
        return nn.Identity()
    if name == "reflect":
        return nn.ReflectionPad2d(size)
    if name == "replicate":
        return nn.ReplicationPad2d(size)
    if name == "zero":
        return nn.ZeroPad2d(size)
    raise ValueError(f"unknown padding {name!r}; valid: {', '.join(PADDINGS)}")


_LOW_PRECISION = (torch.bfloat16, torch.float16)
_PAD_BACKWARD = {
    "reflect": torch.ops.aten.reflection_pad2d_backward,
    "replicate": torch.ops.aten.replication_pad2d_backward,
}


def _autocast_active(x: Tensor) -> bool:
    return x.dtype in _LOW_PRECISION and torch.is_autocast_enabled(x.device.type)


def _plain() -> bool:
    """Tracing, scripting, ONNX export or torch.compile: use the plain formulas (standard
    ops that exporters and compilers know), not the eager kernels' shortcuts."""
    return (torch.jit.is_tracing() or torch.jit.is_scripting() or torch.onnx.is_in_onnx_export()
            or torch.compiler.is_compiling())


def _needs_graph(*tensors: Tensor | None) -> bool:
    return torch.is_grad_enabled() and any(t is not None and t.requires_grad for t in tensors)


class _Pad2d(torch.autograd.Function):
    """Reflect / replicate padding that keeps nothing for its backward but the input's
    shape (ATen's formula keeps the whole input tensor alive for its size)."""

    @staticmethod
    def forward(ctx, x: Tensor, padding: tuple[int, ...], mode: str) -> Tensor:
        fmt = (torch.channels_last if x.ndim == 4 and not x.is_contiguous()
               and x.is_contiguous(memory_format=torch.channels_last) else torch.contiguous_format)
        ctx.meta = (x.shape, x.dtype, x.device, fmt, padding, mode)
        if _autocast_active(x):
            with torch.autocast(x.device.type, enabled=False):
                return F.pad(x, padding, mode=mode)
        return F.pad(x, padding, mode=mode)

    @staticmethod
    @once_differentiable
    def backward(ctx, grad: Tensor):
        shape, dtype, device, fmt, padding, mode = ctx.meta
        like = torch.empty(shape, dtype=dtype, device=device, memory_format=fmt)  # size only
        return _PAD_BACKWARD[mode](grad.to(dtype), like, list(padding)), None, None


#: Reflect / replicate padding of a tensor with at least this many elements keeps nothing
#: for its backward (:class:`_Pad2d`); a smaller one uses ATen's padding, whose backward
#: keeps the input alive. Below this size the memory is negligible and the Python-level
#: autograd function costs more than the padding itself (a quick-preset iteration pads
#: ~1,000 tensors of at most 0.3 M elements: 5 % of its time went to ``_Pad2d``'s Python;
#: the paper presets' large activations keep the memory saving).
PAD_KEEP_NOTHING_MIN_NUMEL = 1 << 20


def pad_like_input(pad: nn.Module, x: Tensor) -> Tensor:
    """``pad(x)`` in ``x``'s dtype, also under autocast (where padding would run in float32).

    Padding copies values, so the result equals the autocast one bit for bit. Reflect and
    replicate padding of tensors of at least :data:`PAD_KEEP_NOTHING_MIN_NUMEL` elements
    keep no reference to ``x`` for the backward.
    """
    if isinstance(pad, nn.Identity):
        return x
    mode = ("reflect" if isinstance(pad, nn.ReflectionPad2d)
            else "replicate" if isinstance(pad, nn.ReplicationPad2d) else None)
    if (mode is not None and x.ndim == 4 and x.numel() >= PAD_KEEP_NOTHING_MIN_NUMEL
            and _needs_graph(x) and not _plain()):
        return _Pad2d.apply(x, tuple(pad.padding), mode)
    if _autocast_active(x):
        with torch.autocast(x.device.type, enabled=False):
            return pad(x)
    return pad(x)


def instance_norm(x: Tensor, weight: Tensor | None = None, bias: Tensor | None = None,
                  eps: float = 1e-5) -> Tensor:
    """Per-sample, per-channel normalisation over (H, W) (biased variance), then an optional
    per-sample affine ``y * weight + bias`` with ``weight``, ``bias`` of shape (B, C).

    Same result as ``F.instance_norm(x, eps=eps) * weight[..., None, None] + bias[..., None,
    None]`` up to float rounding, in one kernel that keeps ``x``'s memory format: it is the
    batch norm of ``x`` viewed as (1, B * C, H, W), which for batch 1 or contiguous inputs
    is a view (``F.instance_norm`` does the same, but after ``.contiguous()``).
    """
    b, c = x.shape[0], x.shape[1]
    if not _plain() and (b == 1 or x.is_contiguous()):
        flat = x if b == 1 else x.view(1, b * c, *x.shape[2:])
        w = None if weight is None else weight.reshape(b * c)
        bb = None if bias is None else bias.reshape(b * c)
        y = torch.batch_norm(flat, w, bb, None, None, True, 0.0, eps,
                             torch.backends.cudnn.enabled)
        return y if b == 1 else y.view(x.shape)
    y = F.instance_norm(x, eps=eps)  # any other layout: F.instance_norm copies anyway
    if weight is None:
        return y
    return torch.addcmul(bias[:, :, None, None], y, weight[:, :, None, None])


# Group-norm epsilon of the layer norm below: it only keeps a constant map finite (0, not
# 0 / 0); for any other map var + _TINY == var in float32 and float64.
_TINY = 1e-30


def _ln_scale(x: Tensor, rstd: Tensor, gamma: Tensor, eps: float):
    """Per-sample ``k = sigma / (c * sigma + eps)`` (``c = sqrt(N / (N - 1))`` turns the biased
    std ``sigma`` of the group norm into the unbiased one) and the (B, C) scale ``k * gamma``."""
    n = x[0].numel()
    c = math.sqrt(n / (n - 1))
    sigma = rstd.to(torch.float64 if x.dtype == torch.float64 else torch.float32).reciprocal()
    sigma = sigma.view(-1)
    k = sigma / (c * sigma + eps)
    return sigma, c, k, k[:, None] * gamma.to(k.dtype)[None, :]


class _MunitLayerNorm(torch.autograd.Function):
    """``(x - mean) / (std + eps) * gamma + beta`` (per-sample mean and unbiased std over
    (C, H, W)) on the group-norm kernels: ``z = (x - mean) / sigma`` from
    ``native_group_norm`` (one group), then ``y = z * (k gamma) + beta`` with
    ``k = sigma / (c sigma + eps)``. Keeps ``x`` and two numbers per sample."""

    @staticmethod
    def compute(x: Tensor, gamma: Tensor, beta: Tensor, eps: float):
        b, ch = x.shape[0], x.shape[1]
        hw = x[0, 0].numel()
        z, mean, rstd = torch.native_group_norm(x, None, None, b, ch, hw, 1, _TINY)
        _, _, _, scale = _ln_scale(x, rstd, gamma, eps)
        out_dtype = x.dtype if _autocast_active(x) else torch.promote_types(x.dtype, gamma.dtype)
        y = torch.addcmul(beta.to(out_dtype).view(1, ch, 1, 1), z.to(out_dtype),
                          scale.to(out_dtype).view(b, ch, 1, 1))
        return y, mean, rstd

    @staticmethod
    def forward(ctx, x: Tensor, gamma: Tensor, beta: Tensor, eps: float) -> Tensor:
        y, mean, rstd = _MunitLayerNorm.compute(x, gamma, beta, eps)
        ctx.save_for_backward(x, mean, rstd, gamma)
        ctx.eps, ctx.param_dtype = eps, gamma.dtype
        return y

    @staticmethod
    @once_differentiable
    def backward(ctx, dy: Tensor):
        x, mean, rstd, gamma = ctx.saved_tensors
        b, ch = x.shape[0], x.shape[1]
        hw = x[0, 0].numel()
        sigma, c, k, scale = _ln_scale(x, rstd, gamma, ctx.eps)
        acc = k.dtype
        z = torch.native_group_norm(x, None, None, b, ch, hw, 1, _TINY)[0]
        dy_x = dy.to(x.dtype)
        t = torch.sum(dy_x * z, dim=(2, 3), dtype=acc)  # (B, C): sum of dy * z per channel
        dgamma = (t * k[:, None]).sum(0).to(ctx.param_dtype)
        dbeta = torch.sum(dy, dim=(0, 2, 3), dtype=acc).to(ctx.param_dtype)
        dx = None
        if ctx.needs_input_grad[0]:
            dz = dy_x * scale.to(x.dtype).view(b, ch, 1, 1)
            dx = torch.ops.aten.native_group_norm_backward(
                dz, x, mean, rstd, None, b, ch, hw, 1, [True, False, False])[0]
            # k depends on sigma: dL/dk * dk/dsigma * dsigma/dx, dsigma/dx = z / N
            dk = (t * gamma.to(acc)[None, :]).sum(1)
            coef = dk * ctx.eps / (c * sigma + ctx.eps) ** 2 / x[0].numel()
            dx = torch.addcmul(dx, z, coef.to(x.dtype).view(b, 1, 1, 1))
        return dx, dgamma, dbeta, None


class LayerNorm2d(nn.Module):
    """MUNIT's layer norm (not ``nn.LayerNorm``).

    Per sample, the mean and the *unbiased* standard deviation over all of (C, H, W);
    ``y = (x - mean) / (std + eps) * gamma_c + beta_c``. ``gamma`` starts uniform in
    [0, 1), ``beta`` at 0.

    Args:
        channels: C.
        eps: added to the standard deviation.
    """

    def __init__(self, channels: int, eps: float = 1e-5) -> None:
        super().__init__()
        self.eps = eps
        self.gamma = nn.Parameter(torch.empty(channels).uniform_())
        self.beta = nn.Parameter(torch.zeros(channels))

    def forward(self, x: Tensor) -> Tensor:
        if x.ndim == 4 and x[0].numel() > 1 and not _plain():
            if _needs_graph(x, self.gamma, self.beta):
                return _MunitLayerNorm.apply(x, self.gamma, self.beta, self.eps)
            with torch.no_grad():
                return _MunitLayerNorm.compute(x, self.gamma, self.beta, self.eps)[0]
        flat = x.reshape(x.shape[0], -1)  # the formula, for other shapes
        mean = flat.mean(1).view(-1, *[1] * (x.ndim - 1))
        std = flat.std(1).view(-1, *[1] * (x.ndim - 1))
        y = (x - mean) / (std + self.eps)
        shape = (1, -1) + (1,) * (x.ndim - 2)
        return y * self.gamma.view(shape) + self.beta.view(shape)


class AdaptiveInstanceNorm2d(nn.Module):
    """Instance normalisation whose affine parameters come from outside (AdaIN).

    ``y = IN(x) * weight + bias`` with per-sample, per-channel statistics (biased
    variance, ``eps`` 1e-5). No learned parameters.

    Args:
        channels: C; the block consumes ``2 * C`` AdaIN values: bias first, then weight.
    """

    def __init__(self, channels: int, eps: float = 1e-5) -> None:
        super().__init__()
        self.num_features = channels
        self.eps = eps

    def forward(self, x: Tensor, weight: Tensor, bias: Tensor) -> Tensor:
        """x (B, C, H, W); weight, bias (B, C)."""
        return instance_norm(x, weight, bias, self.eps)


class InstanceNorm2d(nn.InstanceNorm2d):
    """``nn.InstanceNorm2d(channels, affine=False)`` whose forward keeps channels-last
    inputs channels-last (:func:`instance_norm`); no parameters, no buffers."""

    def __init__(self, channels: int, eps: float = 1e-5) -> None:
        super().__init__(channels, eps=eps, affine=False, track_running_stats=False)

    def forward(self, x: Tensor) -> Tensor:
        if x.ndim != 4:
            return super().forward(x)
        return instance_norm(x, eps=self.eps)


def _make_norm(name: str, channels: int) -> nn.Module:
    if name == "none":
        return nn.Identity()
    if name == "batch":
        return nn.BatchNorm2d(channels)
    if name == "instance":
        return InstanceNorm2d(channels, eps=1e-5)
    if name == "layer":
        return LayerNorm2d(channels)
    if name == "adain":
        return AdaptiveInstanceNorm2d(channels)
    raise ValueError(f"unknown norm {name!r}; valid: {', '.join(NORMS)}")


class ConvBlock(nn.Module):
    """Explicit padding -> conv (with bias, no internal padding) -> norm -> activation.

    Args:
        in_ch, out_ch: channels.
        kernel, stride, padding: of the convolution; ``padding`` is applied explicitly
            with ``pad_type``.
        norm: "none" | "batch" | "instance" | "layer" | "adain" (AdaIN blocks take
            ``adain=(weight, bias)`` in ``forward``).
        activ: one of :data:`ACTIVATIONS`.
        pad_type: "reflect" | "zero" | "replicate".
    """

    def __init__(
        self,
        in_ch: int,
        out_ch: int,
        kernel: int,
        stride: int = 1,
        padding: int = 0,
        norm: str = "none",
        activ: str = "relu",
        pad_type: str = "reflect",
    ) -> None:
        super().__init__()
        self.pad = _make_padding(pad_type, padding)
        self.conv = nn.Conv2d(in_ch, out_ch, kernel, stride, bias=True)
        self.norm = _make_norm(norm, out_ch)
        self.activ = make_activation(activ)
        self.is_adain = norm == "adain"

    def forward(self, x: Tensor, adain: tuple[Tensor, Tensor] | None = None) -> Tensor:
        return self.activ(self.pre_activation(x, adain))

    def pre_activation(self, x: Tensor, adain: tuple[Tensor, Tensor] | None = None,
                       activ_in: nn.Module | None = None) -> Tensor:
        """pad -> ``activ_in`` -> conv -> norm: the block without its own activation.

        ``activ_in`` is the *previous* block's activation, applied to the padded input:
        activations are elementwise and map 0 to 0, so ``activ(pad(h)) == pad(activ(h))``
        exactly, and the padded tensor (which the convolution keeps for its backward)
        is then also the one the activation keeps -- one copy of each activation in
        memory instead of two. An in-place ``activ_in`` may overwrite ``x`` when there
        is no padding; pass it intermediate results only.
        """
        p = pad_like_input(self.pad, x)
        if activ_in is not None:
            p = activ_in(p)
        x = self.conv(p)
        return self.norm(x, *adain) if self.is_adain else self.norm(x)


def run_chain(blocks, x: Tensor, activ_in: nn.Module | None = None) -> tuple[Tensor, nn.Module]:
    """``ConvBlock``s in sequence, each block's activation applied after the next block's
    padding (:meth:`ConvBlock.pre_activation`). Returns the last block's pre-activation
    output and its pending activation: ``activ(out)`` is what ``nn.Sequential(*blocks)(x)``
    returns (``activ_in``: an activation still pending on ``x``)."""
    for block in blocks:
        x = block.pre_activation(x, activ_in=activ_in)
        activ_in = block.activ
    return x, (activ_in if activ_in is not None else nn.Identity())


class ResBlock(nn.Module):
    """``y = x + B2(B1(x))``: two 3x3 conv blocks, the second without activation."""

    def __init__(self, dim: int, norm: str = "instance", activ: str = "relu", pad_type: str = "reflect"):
        super().__init__()
        self.block1 = ConvBlock(dim, dim, 3, 1, 1, norm=norm, activ=activ, pad_type=pad_type)
        self.block2 = ConvBlock(dim, dim, 3, 1, 1, norm=norm, activ="none", pad_type=pad_type)

    def forward(self, x: Tensor, adain: list[tuple[Tensor, Tensor]] | None = None) -> Tensor:
        a1, a2 = (None, None) if adain is None else adain
        h = self.block1.pre_activation(x, a1)
        h = self.block2.pre_activation(h, a2, activ_in=self.block1.activ)
        return x + self.block2.activ(h)


class ResBlocks(nn.Module):
    """``n`` residual blocks in sequence; with ``norm="adain"`` each takes its AdaIN values.

    Attributes:
        num_adain_params: how many AdaIN values one sample needs (0 unless AdaIN):
            2 per channel per conv, consumed in module order, bias before weight.
    """

    def __init__(self, n: int, dim: int, norm: str = "instance", activ: str = "relu", pad_type: str = "reflect"):
        super().__init__()
        self.blocks = nn.ModuleList(ResBlock(dim, norm, activ, pad_type) for _ in range(n))
        self.dim = dim
        self.num_adain_params = 4 * dim * n if norm == "adain" else 0

    def forward(self, x: Tensor, adain_params: Tensor | None = None) -> Tensor:
        """x (B, dim, H, W); adain_params (B, num_adain_params) for AdaIN blocks."""
        if adain_params is None:
            for block in self.blocks:
                x = block(x)
            return x
        chunks = adain_params.split(self.dim, dim=1)  # bias, weight, bias, weight, ...
        for i, block in enumerate(self.blocks):
            b1, w1, b2, w2 = chunks[4 * i : 4 * i + 4]
            x = block(x, [(w1, b1), (w2, b2)])
        return x


class MLP(nn.Module):
    """Linear(in, hidden) + act, (n_blk - 2) x [Linear(hidden, hidden) + act], Linear(hidden, out).

    The input is flattened from dim 1, so style codes (B, S, 1, 1) are accepted.

    Args:
        in_dim, out_dim, hidden: sizes.
        n_blk: number of linear layers (>= 2).
        activ: activation between layers; none after the last.
    """

    def __init__(self, in_dim: int, out_dim: int, hidden: int, n_blk: int, activ: str = "relu"):
        super().__init__()
        if n_blk < 2:
            raise ValueError(f"MLP needs n_blk >= 2 linear layers, got {n_blk}")
        dims = [in_dim] + [hidden] * (n_blk - 1) + [out_dim]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:]))
        self.activ = make_activation(activ)

    def forward(self, x: Tensor) -> Tensor:
        x = x.flatten(1)
        for i, layer in enumerate(self.layers):
            x = layer(x)
            if i < len(self.layers) - 1:
                x = self.activ(x)
        return x
