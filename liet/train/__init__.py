"""Training: the methods, the shared GAN loop, configs, checkpoints, logging, objectives.

- :mod:`.methods`: the one list of methods (model, loss config, objective, presets);
- :mod:`.config`: typed dataclass configs (the ``model`` section checked against the
  method's model), strict YAML, ``key=value`` overrides;
- :mod:`.objectives`: USI3D, IID-LI and LIET objectives over :mod:`liet.losses`;
- :mod:`.trainer`: :class:`GANTrainer`, the loop (D step, G step, logs, checkpoints);
- :mod:`.data`: training batches as a function of (seed, step), for exact resume;
- :mod:`.checkpoint`, :mod:`.logging`, :mod:`.visuals`, :mod:`.distributed`;
- :mod:`.recipe`: the command line, ``--demo`` and the runner of any method: what
  ``recipes/<name>.py`` and ``python -m liet.train <name>`` call.
"""

from .config import ConfigError, DataConfig, ModelSection, OptimConfig, TrainConfig, load_config
from .methods import METHODS, Method, get_method, list_methods, register_method
from .recipe import GANRecipe, main, parse_recipe_args, run_demo, run_recipe
from .trainer import GANTrainer, NonFiniteLossError, TrainingInterrupted

__all__ = [
    "METHODS",
    "ConfigError",
    "DataConfig",
    "GANRecipe",
    "GANTrainer",
    "Method",
    "ModelSection",
    "NonFiniteLossError",
    "OptimConfig",
    "TrainConfig",
    "TrainingInterrupted",
    "get_method",
    "list_methods",
    "load_config",
    "main",
    "parse_recipe_args",
    "register_method",
    "run_demo",
    "run_recipe",
]
