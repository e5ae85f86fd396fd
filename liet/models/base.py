"""The interface every decomposition model of the zoo shares.

A :class:`DecompositionModel` turns an RGB image in [0, 1] into an albedo and a shade
in [0, 1]. Subclasses implement :meth:`DecompositionModel._decompose` on validated,
padded tensors; :meth:`DecompositionModel.decompose` does the checking, the padding
to a multiple of :attr:`size_multiple`, eval mode and ``torch.inference_mode``.

Minimum size: the learned models' networks need a few pixels per side (their style
encoders halve the image 4 times with reflect padding, which needs 2 pixels): at the
zoo's default configs H and W must each be at least 13, i.e. 16 after padding to a
multiple of 4. :meth:`DecompositionModel.decompose` rejects a smaller image with a
``ValueError`` that names its shape and the minimum (:meth:`~DecompositionModel.minimum_size`).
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
        min_size: smallest padded H and W the networks accept, if the subclass knows it;
            ``None``: found by :meth:`minimum_size` when an image fails.
    """

    needs_lidar: bool = False
    size_multiple: int = 1
    min_size: int | None = None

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

    def _runs_at(self, size: int, ref: Tensor | None) -> bool:
        """Whether :meth:`_decompose` runs on a zero image of ``size`` x ``size``."""
        kw = {} if ref is None else {"device": ref.device, "dtype": ref.dtype}
        image = torch.zeros(1, 3, size, size, **kw)
        lidar = torch.zeros(1, 1, size, size, **kw) if self.needs_lidar else None
        try:
            self._decompose(image, lidar, None if lidar is None else lidar.clone())
        except (RuntimeError, ValueError):
            return False
        return True

    def minimum_size(self, limit: int = 512) -> int | None:
        """The smallest H and W (after padding to :attr:`size_multiple`) the model runs at.

        :attr:`min_size` when the subclass sets it; otherwise found once by running the
        model on small zero images (multiples of :attr:`size_multiple` up to ``limit``) and
        cached. ``None`` when no size up to ``limit`` runs (the failure is not about size).
        """
        if self.min_size is not None:
            return int(self.min_size)
        if "_found_min_size" in self.__dict__:
            return self.__dict__["_found_min_size"]
        m, ref = max(1, self.size_multiple), self._reference_tensor()
        was_training = self.training
        self.eval()
        try:
            with torch.inference_mode():
                lo, hi = 0, m  # lo fails (or is 0), hi is the candidate
                while hi <= limit and not self._runs_at(hi, ref):
                    lo, hi = hi, hi * 2
                found = None
                if hi <= limit:
                    while hi - lo > m:  # bisect in multiples of m
                        mid = lo + ((hi - lo) // (2 * m)) * m
                        lo, hi = (lo, mid) if self._runs_at(mid, ref) else (mid, hi)
                    found = hi
        finally:
            self.train(was_training)
        self.__dict__["_found_min_size"] = found
        return found

    def _too_small(self, h: int, w: int) -> ValueError | None:
        """The error for an (h, w) image below :meth:`minimum_size`, or None."""
        m = max(1, self.size_multiple)
        smallest = self.minimum_size()
        ph, pw = h + (-h) % m, w + (-w) % m
        if smallest is None or min(ph, pw) >= smallest:
            return None
        least = smallest - m + 1
        config = getattr(self, "config", None)
        name = config.get("name") if isinstance(config, dict) else None
        what = f"model {name!r}" if name else type(self).__name__
        return ValueError(
            f"image of {h} x {w} pixels is too small for {what}: H and W must "
            f"each be at least {least} (the networks need {smallest} x {smallest} after "
            f"padding to a multiple of {m})"
        )

    def decompose(
        self, image: Tensor, lidar: Tensor | None = None, mask: Tensor | None = None
    ) -> tuple[Tensor, Tensor]:
        """Split ``image`` into albedo and shade.

        Args:
            image: (B, 3, H, W) float RGB in [0, 1]; H and W at least the model's minimum
                (:meth:`minimum_size`; 13 for the learned models at their default configs,
                any size for the classic baselines).
            lidar: optional (B, 1, H, W) LiDAR intensity in [0, 1] (0 = no return);
                required when :attr:`needs_lidar`.
            mask: optional (B, 1, H, W) in {0, 1}, valid LiDAR pixels; default ``lidar > 0``.

        Returns:
            ``(albedo, shade)``, each (B, 3, H, W) in [0, 1], in the model's dtype and
            on its device.

        Raises:
            ValueError: a malformed input, a missing LiDAR map, or an image smaller than
                the model's minimum size (the message names the shape and the minimum).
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
        if self.min_size is not None and (small := self._too_small(h, w)) is not None:
            raise small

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
                try:
                    albedo, shade = self._decompose(image, lidar, mask)
                except (RuntimeError, ValueError):
                    small = self._too_small(h, w)  # a size error, or something else?
                    if small is not None:
                        raise small from None
                    raise
                albedo, shade = albedo[..., :h, :w], shade[..., :h, :w]
        finally:
            self.train(was_training)
        return albedo, shade
