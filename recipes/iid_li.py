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

from liet.train import GANTrainer, TrainConfig, parse_recipe_args, run_recipe  # noqa: E402
from liet.train.objectives import IIDLILossConfig, IIDLIObjective  # noqa: E402


@dataclass
class IIDLIRecipeConfig(TrainConfig):
    """The shared training settings plus IID-LI's loss weights."""

    loss: IIDLILossConfig = field(default_factory=IIDLILossConfig)


class IIDLIRecipe:
    """Builds the IID-LI model and objective and trains them with :class:`GANTrainer`."""

    def __init__(self, cfg: IIDLIRecipeConfig) -> None:
        self.cfg = cfg
        self.trainer = GANTrainer(cfg, recipe="iid_li", model_name="iid_li",
                                  make_objective=IIDLIObjective)

    def setup(self) -> None:
        self.trainer.setup()

    def train(self) -> None:
        self.trainer.train()

    def save_checkpoint(self) -> None:
        self.trainer.save_checkpoint()

    def cleanup(self) -> None:
        self.trainer.cleanup()


def main(argv: list[str] | None = None) -> int:
    cfg, args = parse_recipe_args(IIDLIRecipeConfig, argv, prog="recipes/iid_li.py",
                                  description="Train IID-LI (image + LiDAR intensity).")
    return run_recipe(IIDLIRecipe(cfg), args)


if __name__ == "__main__":
    sys.exit(main())
