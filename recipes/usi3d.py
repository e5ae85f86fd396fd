#!/usr/bin/env python
"""Train USI3D (unsupervised single-image intrinsic decomposition), the image-only baseline.

USI3D (Liu et al., CVPR 2020) learns from images and unpaired albedo / shade samples; the
objective is the reference's (docs/REFERENCE.md sec. 4, IIW-config weights, smoothness on)
with the reference's bugs fixed (:class:`liet.train.objectives.USI3DObjective`). It never
reads the LiDAR maps.

    python recipes/usi3d.py --config recipes/configs/usi3d_quick.yaml        # CPU-sized
    python recipes/usi3d.py --config recipes/configs/usi3d.yaml              # paper settings
    torchrun --nproc_per_node=2 recipes/usi3d.py --config recipes/configs/usi3d.yaml
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field

# Run as `python recipes/<name>.py`, this folder heads sys.path and recipes/liet.py would
# shadow the `liet` package: drop the folder; fall back to the checkout's root if needed.
_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != _HERE]
sys.path.append(os.path.dirname(_HERE))
# Sleeping (not spinning) OpenMP threads: on a CPU shared with other work, spinning threads
# slow training down by an order of magnitude. Set before torch is imported; env wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from liet.train import GANRecipe, TrainConfig  # noqa: E402
from liet.train.objectives import USI3DLossConfig, USI3DObjective  # noqa: E402


@dataclass
class USI3DRecipeConfig(TrainConfig):
    """The shared training settings plus USI3D's loss weights."""

    loss: USI3DLossConfig = field(default_factory=USI3DLossConfig)


class USI3DRecipe(GANRecipe):
    """Trains the ``usi3d`` zoo model with :class:`USI3DObjective` (a :class:`GANRecipe`)."""

    name = model_name = "usi3d"
    config_class = USI3DRecipeConfig
    objective = USI3DObjective
    description = "Train USI3D (image only)."


main = USI3DRecipe.main


if __name__ == "__main__":
    sys.exit(main())
