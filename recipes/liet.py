#!/usr/bin/env python
"""Train LIET (LiDAR Intensity Enhanced Training) on image + LiDAR pairs.

LIET (papers/LIET.tex sec. 4) learns from image + LiDAR intensity pairs and unpaired
albedo / shade samples and decomposes a single image at inference. The objective is
eqs. 1-9 (:class:`liet.train.objectives.LIETObjective`); the ablations of Tables 3 and 4
are ``loss.*`` switches.

    python recipes/liet.py --config recipes/configs/liet_quick.yaml          # CPU-sized
    python recipes/liet.py --config recipes/configs/liet.yaml loss.vgg_weights=vgg19.pth
    python recipes/liet.py --config recipes/configs/liet_quick.yaml --demo   # make demo
    torchrun --nproc_per_node=2 recipes/liet.py --config recipes/configs/liet.yaml ...

Ablations: ``loss.aa=0`` (no L_AA), ``loss.instance_norm=false``,
``loss.grayscale=false``, ``loss.ilc=false`` (no ILC paths), ``loss.smooth=1``.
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
from liet.train.objectives import (  # noqa: E402
    LIETLossConfig,
    LIETObjective,
    check_vgg_weights,
)


@dataclass
class LIETRecipeConfig(TrainConfig):
    """The shared training settings plus LIET's loss weights and switches."""

    loss: LIETLossConfig = field(default_factory=LIETLossConfig)


class LIETRecipe(GANRecipe):
    """Trains the ``liet`` zoo model with :class:`LIETObjective` (a :class:`GANRecipe`)."""

    name = model_name = "liet"
    config_class = LIETRecipeConfig
    objective = LIETObjective
    description = "Train LIET (image + LiDAR intensity)."

    def setup(self) -> None:
        check_vgg_weights(self.cfg.loss)  # fail before anything is built or written
        super().setup()


main = LIETRecipe.main


if __name__ == "__main__":
    sys.exit(main())
