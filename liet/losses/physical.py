"""Physical loss ``L_phy`` (LIET eq. 7): the image should equal albedo times shade.

Under the Lambertian assumption ``x_I = x_R * x_S``; the loss is the mean absolute error
``mean |x_I - x_R * x_S|`` on ``[0, 1]`` values (liet's decision, docs/reference.md sec. 5: the
reference multiplied raw tanh outputs).
"""

from __future__ import annotations

from torch import Tensor, nn

from liet.losses._utils import (
    Reduction,
    check_batch_spatial,
    check_reduction,
    check_shape,
    format_shape,
    reduce,
)

__all__ = ["PhysicalLoss", "physical_loss"]

_MAP = ("B", "C", "H", "W")


def physical_loss(
    image: Tensor, albedo: Tensor, shade: Tensor, reduction: Reduction = "mean"
) -> Tensor:
    r"""Physical loss ``L_phy`` (LIET eq. 7): ``mean |image - albedo * shade|``.

    Args:
        image: input image ``(B, C, H, W)`` in ``[0, 1]``.
        albedo: albedo ``(B, C, H, W)`` or gray ``(B, 1, H, W)`` in ``[0, 1]``.
        shade: shade ``(B, C, H, W)`` or gray ``(B, 1, H, W)`` in ``[0, 1]``.
        reduction: ``"mean"`` (default) | ``"sum"`` | ``"none"`` (element-wise
            ``(B, C, H, W)``).

    Returns:
        A scalar, or the element-wise map for ``reduction="none"``.

    Raises:
        ValueError: if a tensor is not 4-D, batch or spatial sizes differ, or albedo / shade
            have a channel count other than 1 or ``C``.

    Example:
        >>> import torch
        >>> image = torch.full((1, 3, 2, 2), 0.5)
        >>> physical_loss(image, torch.ones(1, 3, 2, 2), torch.full((1, 1, 2, 2), 0.25))
        tensor(0.2500)
    """
    check_reduction(reduction)
    check_shape(image, "image", _MAP)
    check_shape(albedo, "albedo", _MAP)
    check_shape(shade, "shade", _MAP)
    channels = image.shape[1]
    for name, x in (("albedo", albedo), ("shade", shade)):
        check_batch_spatial(image, x, "image", name)
        if x.shape[1] not in (1, channels):
            raise ValueError(
                f"{name} must have 1 or {channels} channels like image "
                f"{format_shape(image.shape)}, got {format_shape(x.shape)}"
            )
    return reduce((image - albedo * shade).abs(), reduction)


class PhysicalLoss(nn.Module):
    """Module form of :func:`physical_loss` (``L_phy``, LIET eq. 7).

    Call as ``loss(image, albedo, shade)``, all in ``[0, 1]``.

    Args:
        reduction: ``"mean"`` (default) | ``"sum"`` | ``"none"``.

    Example:
        >>> import torch
        >>> x = torch.rand(2, 3, 8, 8)
        >>> PhysicalLoss()(x, x, torch.ones(2, 3, 8, 8))
        tensor(0.)
    """

    def __init__(self, reduction: Reduction = "mean") -> None:
        super().__init__()
        check_reduction(reduction)
        self.reduction = reduction

    def forward(self, image: Tensor, albedo: Tensor, shade: Tensor) -> Tensor:
        return physical_loss(image, albedo, shade, self.reduction)

    def extra_repr(self) -> str:
        return f"reduction={self.reduction!r}"
