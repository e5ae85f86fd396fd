"""The embedded synthetic street dataset: images, LiDAR and ground truth.

Street scenes (road with lane markings and arrows, sidewalks, buildings with windows,
trees, poles, cars, sky) are ray-cast on numpy under a warm sun and a cool sky ambient,
with cast shadows. The LiDAR sees no shadows: in its default ``intensity`` mode it
reports each material's measured 905 nm reflectance (:mod:`~liet.data.synthetic.nir`)
with the range and incidence falloff of a raw return; ``reflectivity`` and ``ideal`` are
the other sensor modes (:mod:`~liet.data.synthetic.sensor`). See docs/data.md for the
physics and the layout.

Main entry points: :func:`ensure_synthetic_dataset` (cached, what recipes call),
:func:`generate_synthetic_dataset`, :func:`render_synthetic_scene` (in memory).
"""

from liet.data.synthetic.annotate import Judgment, sample_judgments, whdr_label
from liet.data.synthetic.generate import (
    GAMMA,
    GENERATOR_VERSION,
    STAMP_FILE,
    SyntheticConfig,
    default_dataset_root,
    encode_gamma,
    ensure_synthetic_dataset,
    generate_synthetic_dataset,
    read_stamp,
    render_synthetic_scene,
)
from liet.data.synthetic.nir import (
    NIR_CLASSES,
    WAVELENGTH_NM,
    NirClass,
    nir_reflectance,
    paint_class,
)
from liet.data.synthetic.render import Render, render_scene
from liet.data.synthetic.scene import KINDS, Scene, sample_scene
from liet.data.synthetic.sensor import DEFAULT_LIDAR_MODE, LIDAR_MODES, LidarConfig

__all__ = [
    "DEFAULT_LIDAR_MODE",
    "GAMMA",
    "GENERATOR_VERSION",
    "KINDS",
    "LIDAR_MODES",
    "NIR_CLASSES",
    "STAMP_FILE",
    "WAVELENGTH_NM",
    "Judgment",
    "LidarConfig",
    "NirClass",
    "Render",
    "Scene",
    "SyntheticConfig",
    "default_dataset_root",
    "encode_gamma",
    "ensure_synthetic_dataset",
    "generate_synthetic_dataset",
    "nir_reflectance",
    "paint_class",
    "read_stamp",
    "render_scene",
    "render_synthetic_scene",
    "sample_judgments",
    "sample_scene",
    "whdr_label",
]
