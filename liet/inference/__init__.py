"""Using zoo models on photos: batch decomposition to files, ONNX export, listings.

- :func:`decompose_files`: images / folders -> ``<name>_albedo.png``, ``<name>_shade.png``
  (``liet decompose``);
- :func:`read_image_tensor` / :func:`write_image`: (3, H, W) float tensors in [0, 1] <-> files
  (reading goes through :func:`liet.data.io.read_image`, the one image reader);
- :func:`export_onnx`: the image-only inference path as ONNX (``liet export``);
- :mod:`liet.inference.listing`: models, parts, recipes (``liet ls``).
"""

from .decompose import (
    PRECISIONS,
    DecomposeResult,
    OutputFolderError,
    decompose_files,
    load_inference_model,
    resolve_device,
)
from .export import ExportError, ExportReport, check_onnx, export_onnx
from .io import (
    IMAGE_EXTENSIONS,
    ImageReadError,
    collect_inputs,
    encode_image,
    read_image_tensor,
    resize_max_side,
    write_image,
)

__all__ = [
    "IMAGE_EXTENSIONS",
    "PRECISIONS",
    "DecomposeResult",
    "ExportError",
    "ExportReport",
    "ImageReadError",
    "OutputFolderError",
    "check_onnx",
    "collect_inputs",
    "decompose_files",
    "encode_image",
    "export_onnx",
    "load_inference_model",
    "read_image_tensor",
    "resize_max_side",
    "resolve_device",
    "write_image",
]
