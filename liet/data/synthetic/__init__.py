"""The embedded synthetic street dataset: images, LiDAR intensity and ground truth.

Street scenes (road with lane markings and arrows, sidewalks, buildings with windows,
trees, poles, cars, sky) are ray-cast on numpy under a warm sun and a cool sky ambient,
with cast shadows; the LiDAR measures a per-material near-infrared reflectance without
shadows along sparse scan lines. See docs/data.md for the physics and the layout.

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
from liet.data.synthetic.render import LidarConfig, Render, render_scene
from liet.data.synthetic.scene import KINDS, Scene, sample_scene

__all__ = [
    "GAMMA",
    "GENERATOR_VERSION",
    "KINDS",
    "STAMP_FILE",
    "Judgment",
    "LidarConfig",
    "Render",
    "Scene",
    "SyntheticConfig",
    "default_dataset_root",
    "encode_gamma",
    "ensure_synthetic_dataset",
    "generate_synthetic_dataset",
    "read_stamp",
    "render_scene",
    "render_synthetic_scene",
    "sample_judgments",
    "sample_scene",
    "whdr_label",
]
