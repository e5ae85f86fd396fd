"""One training objective per method, composed from :mod:`liet.losses`.

- :class:`USI3DObjective` (:mod:`.usi3d`): USI3D's, the reference's bugs fixed.
- :class:`IIDLIObjective` (:mod:`.iid_li`): IID-LI's (USI3D's plus its LiDAR terms).
- :class:`LIETObjective` (:mod:`.liet`): LIET eqs. 1-9 and its ablation switches.

Each has a typed loss config (the ``loss`` section of its recipe) whose fields are the
term weights by term name plus the method's switches.
"""

from .base import Objective, random_styles
from .iid_li import IIDLILossConfig, IIDLIObjective
from .liet import LIETLossConfig, LIETObjective, VGGWeightsError, check_vgg_weights
from .usi3d import USI3DLossConfig, USI3DObjective

__all__ = [
    "IIDLILossConfig",
    "IIDLIObjective",
    "LIETLossConfig",
    "LIETObjective",
    "Objective",
    "USI3DLossConfig",
    "USI3DObjective",
    "VGGWeightsError",
    "check_vgg_weights",
    "random_styles",
]
