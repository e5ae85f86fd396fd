"""Does a model's albedo copy its LiDAR's error?  Measured at the LiDAR points of a test split.

A LiDAR intensity is not the albedo: a raw return also falls with range and incidence, and
its near-infrared contrasts differ from the visible ones (the embedded ``intensity`` sensor;
README, "What the study shows"). A term that ties the albedo to such a sensor can carry the
sensor's error into the albedo. This script measures that, per image over the observed
points, as the Spearman rank correlation of

- the albedo's error, log(gray(x_RI decoded to linear light) / gray(true linear albedo)),
- the sensor's error, log(L / gray(true linear albedo)),

and their medians of |log error|. Near 1: the albedo is wrong where, and as, the sensor is.
Near 0: its errors are its own. A control that shares the true albedo in both denominators:
a model trained and fed with the ``ideal`` sensor, scored against another sensor's error
(``--input``)::

    python benchmarks/sensor_error_copy.py ~/.cache/liet/synthetic-v2-intensity \\
        runs/study_fp32/runs/iid_li_lidar_gamma_ic10/intensity/seed0/checkpoints/model.safetensors
    python benchmarks/sensor_error_copy.py ~/.cache/liet/synthetic-v2-intensity CKPT \\
        --input ~/.cache/liet/synthetic-v2-ideal      # the model reads the ideal sensor

Both datasets must be the same scenes (the embedded generator writes the same images,
albedo and judgments for every LiDAR mode).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from pathlib import Path

if __name__ == "__main__" and Path(sys.path[0] or os.curdir).resolve() == Path(__file__).resolve().parent:
    sys.path[0] = str(Path(__file__).resolve().parents[1])  # this checkout's liet

import numpy as np  # noqa: E402
import torch  # noqa: E402
from kornia.color import rgb_to_grayscale  # noqa: E402

from liet.data import PairedDataset  # noqa: E402
from liet.eval.lidar_path import rank_correlation  # noqa: E402
from liet.losses._utils import decode_gamma  # noqa: E402

#: Fewer observed points than this and an image's correlation is not computed.
MIN_POINTS = 10


def sensor_error_copy(sensor_root: str | os.PathLike,
                      albedo_of: Callable[[dict], torch.Tensor],
                      input_root: str | os.PathLike | None = None, split: str = "test",
                      every: int = 4, gamma: float = 2.2) -> dict[str, float]:
    """How closely an albedo's error follows a sensor's error at the observed points.

    Args:
        sensor_root: the dataset whose LiDAR's error is measured (``lidar/``, ``mask/`` and
            ground-truth ``albedo/``).
        albedo_of: maps one item of ``input_root`` (``image`` (3, H, W), ``lidar`` and
            ``mask`` (1, H, W), all in [0, 1]) to the model's albedo, (1, 3, H, W) or
            (3, H, W) in [0, 1], gamma-encoded like the images.
        input_root: the dataset the model reads; default ``sensor_root``. Must hold the same
            scenes, image for image.
        split: the split to read.
        every: score every ``every``-th item (1: all).
        gamma: the encoding of the albedo files and of the model's albedo (2.2 in the
            embedded data); both are decoded before they are compared with the linear LiDAR.

    Returns:
        ``corr``: the mean over images of the rank correlation, in [-1, 1];
        ``albedo_log_error`` and ``sensor_log_error``: the mean over images of the median
        |log error| (0: exact); ``brightness``: the mean over images of the median of
        gray(albedo) / gray(true albedo), both as stored (gamma-encoded), at the points
        (1: the true brightness; README item 14's "gray(x_RI) / true at the points");
        ``images``: how many images were scored.

    Raises:
        ValueError: ``every`` < 1, a gamma <= 0, an item without ground-truth albedo, the
            two datasets' images differing in size or length, or no image with at least
            ``MIN_POINTS`` observed points (the message names the item or the folders).
    """
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    if not gamma > 0:
        raise ValueError(f"gamma must be > 0, got {gamma}")
    sensor = PairedDataset(sensor_root, split, ground_truth=True)
    model_input = sensor if input_root is None else PairedDataset(input_root, split)
    if len(model_input) != len(sensor):
        raise ValueError(f"{input_root} has {len(model_input)} {split} items, {sensor_root} "
                         f"{len(sensor)}: not the same scenes")
    corrs, albedo_err, sensor_err, brightness = [], [], [], []
    for i in range(0, len(sensor), every):
        item = sensor[i]
        if "albedo" not in item:
            raise ValueError(f"{sensor_root}: item {item['name']!r} has no ground-truth albedo (albedo/)")
        read = item if model_input is sensor else model_input[i]
        if read["image"].shape != item["image"].shape:
            raise ValueError(f"item {i}: image {tuple(read['image'].shape)} in {input_root}, "
                             f"{tuple(item['image'].shape)} in {sensor_root}: not the same scenes")
        with torch.inference_mode():
            albedo = albedo_of(read)
        albedo = albedo.reshape(1, 3, *item["image"].shape[-2:]).float()
        ours = rgb_to_grayscale(decode_gamma(albedo, gamma))[0, 0]
        truth = rgb_to_grayscale(decode_gamma(item["albedo"][None].float(), gamma))[0, 0]
        lidar = item["lidar"][0].float()
        points = (item["mask"][0] > 0) & (lidar > 1e-3) & (truth > 1e-3)
        if int(points.sum()) < MIN_POINTS:
            continue
        truth = truth.clamp_min(1e-3)
        ours_stored = rgb_to_grayscale(albedo)[0, 0][points]
        truth_stored = rgb_to_grayscale(item["albedo"][None].float())[0, 0][points]
        brightness.append(float((ours_stored / truth_stored).median()))
        e_albedo = torch.log(ours.clamp_min(1e-6) / truth)
        e_sensor = torch.log(lidar.clamp_min(1e-6) / truth)
        albedo_err.append(float(e_albedo[points].abs().median()))
        sensor_err.append(float(e_sensor[points].abs().median()))
        corr = rank_correlation(e_albedo, e_sensor, points)  # NaN where an error is constant
        if not np.isnan(corr):
            corrs.append(corr)
    if not albedo_err:
        raise ValueError(f"{sensor_root}: no {split} image with >= {MIN_POINTS} observed points")
    return {"corr": float(np.mean(corrs)) if corrs else float("nan"),
            "albedo_log_error": float(np.mean(albedo_err)),
            "sensor_log_error": float(np.mean(sensor_err)),
            "brightness": float(np.mean(brightness)), "images": len(albedo_err)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sensor_root", type=Path, help="dataset whose LiDAR's error is measured")
    ap.add_argument("checkpoints", type=Path, nargs="+", help="model.safetensors files")
    ap.add_argument("--input", type=Path, default=None,
                    help="the dataset the models read (default: sensor_root)")
    ap.add_argument("--split", default="test")
    ap.add_argument("--every", type=int, default=4, help="score every N-th item")
    a = ap.parse_args(argv)
    import liet

    print(f"albedo error against the LiDAR error of {a.sensor_root} ({a.split}, every "
          f"{a.every}); models read {a.input or a.sensor_root}")
    print("| checkpoint | rank corr. | median abs log error, albedo | the same, sensor | "
          "gray(albedo) / true, as stored | images |")
    print("|---|---|---|---|---|---|")
    for path in a.checkpoints:
        model = liet.load_model(path).eval()

        def albedo_of(item: dict, model=model) -> torch.Tensor:
            return model.decompose(item["image"][None], item["lidar"][None], item["mask"][None])[0]

        r = sensor_error_copy(a.sensor_root, albedo_of, a.input, a.split, a.every)
        print(f"| {path} | {r['corr']:.2f} | {r['albedo_log_error']:.2f} | "
              f"{r['sensor_log_error']:.2f} | {r['brightness']:.2f} | {r['images']} |")
    return 0


if __name__ == "__main__":
    torch.set_num_threads(1)
    sys.exit(main())
