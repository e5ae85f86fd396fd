#!/usr/bin/env python
"""Train IID-LI (intrinsic image decomposition with LiDAR intensity).

IID-LI (Sato et al., CVPR 2023) feeds the image together with the densified LiDAR
intensity to one fully shared network, at training and at inference; its objective is
USI3D's on that 4-channel image domain plus the intensity-consistency and densification
losses (docs/REFERENCE.md sec. 7, :class:`liet.train.objectives.IIDLIObjective`).

    python recipes/iid_li.py --config recipes/configs/iid_li_quick.yaml      # CPU-sized
    python recipes/iid_li.py --config recipes/configs/iid_li.yaml            # paper settings
    torchrun --nproc_per_node=2 recipes/iid_li.py --config recipes/configs/iid_li.yaml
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
from liet.train.objectives import IIDLILossConfig, IIDLIObjective  # noqa: E402


@dataclass
class IIDLIRecipeConfig(TrainConfig):
    """The shared training settings plus IID-LI's loss weights."""

    loss: IIDLILossConfig = field(default_factory=IIDLILossConfig)


class IIDLIRecipe(GANRecipe):
    """Trains the ``iid_li`` zoo model with :class:`IIDLIObjective` (a :class:`GANRecipe`)."""

    name = model_name = "iid_li"
    config_class = IIDLIRecipeConfig
    objective = IIDLIObjective
    description = "Train IID-LI (image + LiDAR intensity)."


main = IIDLIRecipe.main


if __name__ == "__main__":
    sys.exit(main())
