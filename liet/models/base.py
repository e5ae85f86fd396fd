"""The interface every decomposition model of the zoo shares.

A :class:`DecompositionModel` turns an RGB image in [0, 1] into an albedo and a shade
in [0, 1]. Subclasses implement :meth:`DecompositionModel._decompose` on validated,
padded tensors; :meth:`DecompositionModel.decompose` does the checking, the padding
to a multiple of :attr:`size_multiple`, eval mode and ``torch.inference_mode``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ["DecompositionModel", "check_image"]


def check_image(x: Tensor, name: str, channels: int) -> None:
    """Raise ``TypeError``/``ValueError`` unless ``x`` is a (B, channels, H, W) float tensor."""
    if not isinstance(x, Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if x.ndim != 4 or x.shape[1] != channels:
        raise ValueError(
            f"{name} must have shape (B, {channels}, H, W), got {tuple(x.shape)}"
        )
    if not x.is_floating_point():
        raise TypeError(f"{name} must be a floating-point tensor in [0, 1], got dtype {x.dtype}")


class DecompositionModel(nn.Module):
    """Base class: ``decompose(image, lidar=None, mask=None) -> (albedo, shade)``.

    Attributes:
        needs_lidar: whether :meth:`decompose` requires a LiDAR map (IID-LI).
        size_multiple: H and W are reflect-padded up to a multiple of this and cropped back.
    """

    needs_lidar: bool = False
    size_multiple: int = 1

    def _decompose(
        self, image: Tensor, lidar: Tensor | None, mask: Tensor | None
    ) -> tuple[Tensor, Tensor]:
        """Decompose validated, padded inputs (same dtype/device as the model)."""
        raise NotImplementedError

    def _reference_tensor(self) -> Tensor | None:
        for t in self.parameters():
            return t
        for t in self.buffers():
            return t
        return None

    def decompose(
        self, image: Tensor, lidar: Tensor | None = None, mask: Tensor | None = None
    ) -> tuple[Tensor, Tensor]:
        """Split ``image`` into albedo and shade.

        Args:
            image: (B, 3, H, W) float RGB in [0, 1], any H, W.
            lidar: optional (B, 1, H, W) LiDAR intensity in [0, 1] (0 = no return);
                required when :attr:`needs_lidar`.
            mask: optional (B, 1, H, W) in {0, 1}, valid LiDAR pixels; default ``lidar > 0``.

        Returns:
            ``(albedo, shade)``, each (B, 3, H, W) in [0, 1], in the model's dtype and
            on its device.
        """
        check_image(image, "image", 3)
        b, _, h, w = image.shape
        if h < 1 or w < 1 or b < 1:
            raise ValueError(f"image must be non-empty, got shape {tuple(image.shape)}")
        if self.needs_lidar and lidar is None:
            raise ValueError(
                f"{type(self).__name__} needs a LiDAR intensity map at inference: "
                "call decompose(image, lidar, mask) with lidar of shape (B, 1, H, W)"
            )
        for name, t in (("lidar", lidar), ("mask", mask)):
            if t is not None:
                check_image(t, name, 1)
                if t.shape[0] != b or t.shape[-2:] != image.shape[-2:]:
                    raise ValueError(
                        f"{name} shape {tuple(t.shape)} does not match image shape "
                        f"{tuple(image.shape)} (expected ({b}, 1, {h}, {w}))"
                    )
        ref = self._reference_tensor()
        if ref is not None:
            image = image.to(device=ref.device, dtype=ref.dtype)
            lidar = None if lidar is None else lidar.to(device=ref.device, dtype=ref.dtype)
            mask = None if mask is None else mask.to(device=ref.device, dtype=ref.dtype)
        if lidar is not None and mask is None:
            mask = (lidar > 0).to(lidar.dtype)

        m = self.size_multiple
        ph, pw = (-h) % m, (-w) % m
        was_training = self.training
        self.eval()
        try:
            with torch.inference_mode():
                if ph or pw:
                    pad = (0, pw, 0, ph)
                    mode = "reflect" if (ph < h and pw < w) else "replicate"
                    image = F.pad(image, pad, mode=mode)
                    if lidar is not None:
                        lidar = F.pad(lidar, pad, mode="constant", value=0.0)
                        mask = F.pad(mask, pad, mode="constant", value=0.0)
                albedo, shade = self._decompose(image, lidar, mask)
                albedo, shade = albedo[..., :h, :w], shade[..., :h, :w]
        finally:
            self.train(was_training)
        return albedo, shade
