"""The registered learned models: ``usi3d``, ``iid_li`` and ``liet``.

All three are :class:`~liet.models.intrinsic.IntrinsicModel` instances assembled from the
same registry parts; they differ only in their :class:`~liet.models.intrinsic.Architecture`.

- **USI3D** (Liu et al., CVPR 2020): domains I, R, S; f_I with 2 codes (albedo, shade);
  the inverse mapping (merger); D_R, D_S.
- **IID-LI** (Sato et al., CVPR 2023), fully shared: domain I takes RGB + densified LiDAR
  intensity (4 channels) and needs LiDAR at inference; otherwise as USI3D.
- **LIET** (LiDAR Intensity Enhanced Training), partially shared: domains I (3 ch),
  L (1 ch), R, S; f_I: p_I -> (p_RI, p_SI, p_LI), f_L: p_L -> (p_RL, p_SL, p_IL);
  D_R, D_S, D_L, D_I; inference from the image alone.

Example:
    >>> import liet, torch
    >>> model = liet.create_model("liet", dim=8, style_dim=4, mlp_dim=16, n_layer=3)
    >>> albedo, shade = model.decompose(torch.rand(1, 3, 30, 41))
    >>> albedo.shape, bool(albedo.min() >= 0 and albedo.max() <= 1)
    (torch.Size([1, 3, 30, 41]), True)
"""

from __future__ import annotations

from .intrinsic import Architecture, register_architecture

__all__ = ["USI3D_ARCH", "IID_LI_ARCH", "LIET_ARCH"]

USI3D_ARCH = Architecture(
    domains={"I": 3, "R": 3, "S": 3},
    mappings={"I": ("R", "S")},
    discriminators=("R", "S"),
    merger=True,
)
IID_LI_ARCH = Architecture(
    domains={"I": 4, "R": 3, "S": 3},
    mappings={"I": ("R", "S")},
    discriminators=("R", "S"),
    merger=True,
    densifier=True,
)
LIET_ARCH = Architecture(
    domains={"I": 3, "L": 1, "R": 3, "S": 3},
    mappings={"I": ("R", "S", "L"), "L": ("R", "S", "I")},
    discriminators=("R", "S", "L", "I"),
)

register_architecture("usi3d", USI3D_ARCH,
                      "USI3D: image-only, MUNIT-style (62,102,351 parameters by default).")
register_architecture("iid_li", IID_LI_ARCH,
                      "IID-LI: image + densified LiDAR intensity at training and inference.")
register_architecture("liet", LIET_ARCH, "LIET: image + LiDAR at training, the image alone at "
                      "inference (93,674,710 parameters).")
