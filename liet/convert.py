"""Kept so ``liet.convert.from_usi3d`` still works: the converter is :mod:`liet.models.convert`."""

from liet.models.convert import convert_usi3d_state, from_usi3d

__all__ = ["convert_usi3d_state", "from_usi3d"]
