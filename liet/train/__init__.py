"""Training: the shared GAN loop, configs, checkpoints, logging and the three objectives.

The recipes in ``recipes/`` (``liet.py``, ``usi3d.py``, ``iid_li.py``) are thin scripts
over this package:

- :mod:`.config`: typed dataclass configs, strict YAML, ``key=value`` overrides;
- :mod:`.objectives`: USI3D, IID-LI and LIET objectives over :mod:`liet.losses`;
- :mod:`.trainer`: :class:`GANTrainer`, the loop (D step, G step, logs, checkpoints);
- :mod:`.data`: training batches as a function of (seed, step), for exact resume;
- :mod:`.checkpoint`, :mod:`.logging`, :mod:`.visuals`, :mod:`.distributed`;
- :mod:`.recipe`: the command line, ``--demo`` and the runner.
"""

from .config import ConfigError, DataConfig, OptimConfig, TrainConfig, load_config
from .recipe import GANRecipe, parse_recipe_args, run_demo, run_recipe
from .trainer import GANTrainer, NonFiniteLossError

__all__ = [
    "ConfigError",
    "DataConfig",
    "GANTrainer",
    "NonFiniteLossError",
    "OptimConfig",
    "TrainConfig",
    "load_config",
    "GANRecipe",
    "parse_recipe_args",
    "run_demo",
    "run_recipe",
]
