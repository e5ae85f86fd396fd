"""Datasets of liet: everything a recipe reads comes through this package.

- :class:`PairedDataset`: images + LiDAR intensity (+ mask, optional ground truth) in the
  paired layout of docs/data.md; items are dicts of [0, 1] float tensors.
- :class:`DomainDataset`, :class:`FSVGDataset`, :func:`domain_dataset`: the unpaired
  albedo and shade samples.
- :class:`TrainTransform`: joint resize / crop / flip (+ optional colour jitter) on kornia.
- :func:`ensure_synthetic_dataset`: the embedded synthetic dataset, generated once into a
  cache (:func:`default_dataset_root`) and reused, in one of the LiDAR sensor modes
  :data:`LIDAR_MODES`; :mod:`liet.data.synthetic` has the rest.
- :func:`prepare_kitti`: KITTI image + Velodyne frames -> the paired layout.
- :func:`compensate_intensity`, :class:`RangeCompensation`: range / incidence compensation
  of raw LiDAR intensity (:mod:`liet.data.lidar`).
- :class:`DatasetError`: raised for every data problem, naming the file.

Value convention: image tensors hold the stored (gamma-encoded) file values scaled to
[0, 1]; nothing is linearised on load.
"""

from liet.data.domains import DOMAINS, DomainDataset, FSVGDataset, domain_dataset, is_fsvg_root
from liet.data.errors import DatasetError
from liet.data.io import (
    IMAGE_EXTENSIONS,
    LIDAR_EXTENSIONS,
    list_files,
    read_image,
    read_lidar,
    read_mask,
    write_image,
    write_lidar,
    write_mask,
)
from liet.data.kitti import (
    KittiCalib,
    prepare_kitti,
    project_velodyne,
    read_kitti_calib,
    read_velodyne,
)
from liet.data.lidar import (
    RangeCompensation,
    compensate_intensity,
    fit_range_exponent,
    intensity_falloff,
    range_from_depth,
)
from liet.data.paired import GROUND_TRUTH_KEYS, PairedDataset, read_split
from liet.data.synthetic import (
    LIDAR_MODES,
    SyntheticConfig,
    default_dataset_root,
    ensure_synthetic_dataset,
    generate_synthetic_dataset,
)
from liet.data.transforms import TrainTransform

__all__ = [
    "DOMAINS",
    "GROUND_TRUTH_KEYS",
    "IMAGE_EXTENSIONS",
    "LIDAR_EXTENSIONS",
    "LIDAR_MODES",
    "DatasetError",
    "DomainDataset",
    "FSVGDataset",
    "KittiCalib",
    "PairedDataset",
    "RangeCompensation",
    "SyntheticConfig",
    "TrainTransform",
    "compensate_intensity",
    "default_dataset_root",
    "domain_dataset",
    "ensure_synthetic_dataset",
    "fit_range_exponent",
    "generate_synthetic_dataset",
    "intensity_falloff",
    "is_fsvg_root",
    "list_files",
    "prepare_kitti",
    "project_velodyne",
    "range_from_depth",
    "read_image",
    "read_kitti_calib",
    "read_lidar",
    "read_mask",
    "read_split",
    "read_velodyne",
    "write_image",
    "write_lidar",
    "write_mask",
]
