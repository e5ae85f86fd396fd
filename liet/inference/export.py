"""Export a model's image-only inference path to ONNX (``liet export``).

The graph has one input and two outputs, all float32 with dynamic batch, height and width:

- ``image``: (B, 3, H, W) RGB in [0, 1];
- ``albedo``, ``shade``: (B, 3, H, W) in [0, 1].

H and W need not be multiples of 4: like :meth:`~liet.models.base.DecompositionModel.decompose`, the graph
reflect-pads the input up to a multiple of the model's ``size_multiple`` (4 for the zoo's
models) and crops the outputs back, so callers need not pad. (The networks need H and W
of at least 13 pixels at the default configs, 16 after the padding: see docs/reference.md
sec. 2. The graph has no check of its own; smaller inputs fail inside the runtime.)

Export uses the TorchScript-based exporter (``torch.onnx.export(..., dynamo=False)``) with
``dynamic_axes``: on torch 2.14 it handles the reflection padding, instance / layer norm
and AdaIN of the zoo's generators with only ``onnx`` installed, and its graph matches
PyTorch to ~1e-6 at sizes other than the traced one. The torch.export-based exporter
additionally needs ``onnxscript``.

Models that need LiDAR at inference (IID-LI) cannot be exported: their densification
input has no image-only path. Needs the ``onnx`` extra (``pip install liet[onnx]``:
onnx for the export, onnxruntime for the check).
"""

from __future__ import annotations

import copy
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ["ExportError", "ExportReport", "OnnxImagePath", "check_onnx", "export_onnx"]


class ExportError(RuntimeError):
    """The model cannot be exported, or the exported graph does not match PyTorch."""


@dataclass
class ExportReport:
    """The outcome of :func:`export_onnx`.

    Attributes:
        path: the written ``.onnx`` file.
        opset: ONNX opset used.
        example_size: (H, W) of the traced example input.
        max_abs_diff: largest |ONNX - PyTorch| over both outputs and all checked inputs;
            None when the check did not run (onnxruntime not installed or ``check=False``).
        checked_sizes: (B, H, W) of the inputs compared.
    """

    path: Path
    opset: int
    example_size: tuple[int, int]
    max_abs_diff: float | None = None
    checked_sizes: tuple[tuple[int, int, int], ...] = ()


class OnnxImagePath(nn.Module):
    """Traceable image-only inference: pad to ``size_multiple``, decompose, crop.

    ``forward(image)``: (B, 3, H, W) in [0, 1] -> ``(albedo, shade)`` (B, 3, H, W) in [0, 1].
    Uses ``model.forward(image)`` (the differentiable image path of
    :class:`~liet.models.intrinsic.IntrinsicModel`).
    """

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model
        self.multiple = int(getattr(model, "size_multiple", 1))

    def forward(self, image: Tensor) -> tuple[Tensor, Tensor]:
        h, w = image.shape[-2], image.shape[-1]
        m = self.multiple
        x = image
        if m > 1:
            # Traced as shape arithmetic, so the amounts follow the runtime H and W.
            ph = (m - h % m) % m
            pw = (m - w % m) % m
            x = F.pad(image, (0, pw, 0, ph), mode="reflect")
        albedo, shade = self.model(x)
        return albedo[:, :, :h, :w], shade[:, :, :h, :w]


def _check_exportable(model: nn.Module) -> None:
    name = getattr(model, "config", {}).get("name", type(model).__name__)
    if getattr(model, "needs_lidar", False):
        raise ExportError(
            f"model {name!r} needs LiDAR intensity at inference, so it has no image-only "
            "path to export; export an image-only model (liet, usi3d) instead"
        )
    if not any(True for _ in model.parameters()):
        raise ExportError(
            f"model {name!r} has no learned parameters (a classic baseline, computed outside "
            "torch): it cannot be exported to ONNX"
        )


def export_onnx(
    model: nn.Module,
    path: str | os.PathLike,
    *,
    opset: int = 17,
    example_size: tuple[int, int] = (256, 256),
    check: bool = True,
    atol: float = 1e-3,
) -> ExportReport:
    """Write ``model``'s image-only inference path as an ONNX graph.

    Args:
        model: an image-only zoo model (``liet``, ``usi3d``, any
            :class:`~liet.models.intrinsic.IntrinsicModel` without ``needs_lidar``). It is
            not modified: a float32 CPU copy is exported.
        path: the ``.onnx`` file to write (parent folders are created).
        opset: ONNX opset version (>= 11 for dynamic reflection padding; default 17).
        example_size: (H, W) of the random example input used for tracing and the check.
        check: when onnxruntime is installed, compare the graph with PyTorch on a random
            (2, 3, H, W) input and on (1, 3, H + 3, W + 1) (another padding case).
        atol: the largest allowed |ONNX - PyTorch|.

    Returns:
        An :class:`ExportReport` (``max_abs_diff`` is None when the check did not run).

    Raises:
        ExportError: a model that needs LiDAR or has nothing to export, a failed
            export, or a check above ``atol``.
        ModuleNotFoundError: ``onnx`` is not installed.
    """
    _check_exportable(model)
    try:
        import onnx  # noqa: F401  (torch.onnx needs it; fail early with a clear message)
    except ModuleNotFoundError as e:
        raise ModuleNotFoundError(
            "ONNX export needs the onnx package: pip install 'liet[onnx]' (or onnx onnxruntime)"
        ) from e
    h, w = (int(s) for s in example_size)
    if h < 4 or w < 4:
        raise ValueError(f"example_size must be at least 4x4, got {h}x{w}")
    net = copy.deepcopy(model).to("cpu", torch.float32).eval()
    wrapper = OnnxImagePath(net).eval()
    gen = torch.Generator().manual_seed(0)
    example = torch.rand(1, 3, h, w, generator=gen)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    dyn = {0: "batch", 2: "height", 3: "width"}
    try:
        with warnings.catch_warnings(), torch.no_grad():
            warnings.simplefilter("ignore")  # legacy-exporter deprecation and tracer notes
            torch.onnx.export(
                wrapper,
                (example,),
                str(path),
                input_names=["image"],
                output_names=["albedo", "shade"],
                dynamic_axes={"image": dyn, "albedo": dyn, "shade": dyn},
                opset_version=opset,
                do_constant_folding=True,
                dynamo=False,
            )
    except Exception as e:  # the exporter raises many types; report them uniformly
        raise ExportError(f"ONNX export of {type(model).__name__} failed: {e}") from e
    report = ExportReport(path=path, opset=opset, example_size=(h, w))
    if check:
        try:
            import onnxruntime  # noqa: F401
        except ModuleNotFoundError:
            return report
        sizes = ((2, h, w), (1, h + 3, w + 1))
        report.max_abs_diff = check_onnx(path, wrapper, sizes=sizes, generator=gen)
        report.checked_sizes = sizes
        if report.max_abs_diff > atol:
            raise ExportError(
                f"{path}: ONNX output differs from PyTorch by {report.max_abs_diff:.3g} "
                f"(> {atol:g})"
            )
    return report


def check_onnx(
    path: str | os.PathLike,
    reference: nn.Module,
    sizes: tuple[tuple[int, int, int], ...] = ((1, 64, 64),),
    generator: torch.Generator | None = None,
) -> float:
    """Largest |ONNX - PyTorch| over ``albedo`` and ``shade`` on random inputs.

    Args:
        path: an ONNX file written by :func:`export_onnx`.
        reference: a module ``image -> (albedo, shade)`` (e.g. :class:`OnnxImagePath`).
        sizes: (B, H, W) of the random [0, 1] inputs to compare on.
        generator: for the random inputs.

    Raises:
        ModuleNotFoundError: onnxruntime is not installed.
    """
    import onnxruntime as ort

    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    worst = 0.0
    for b, h, w in sizes:
        x = torch.rand(b, 3, h, w, generator=generator)
        with torch.no_grad():
            ref = reference(x)
        got = session.run(["albedo", "shade"], {"image": x.numpy()})
        for r, g in zip(ref, got):
            if tuple(g.shape) != tuple(r.shape):
                raise ExportError(
                    f"{path}: ONNX output shape {g.shape} != PyTorch {tuple(r.shape)}"
                )
            worst = max(worst, float((torch.from_numpy(g) - r.float()).abs().max()))
    return worst
