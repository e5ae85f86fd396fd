"""Decompose photos on disk into albedo and shade files (``liet decompose``).

:func:`decompose_files` reads each image (:func:`liet.data.io.read_image`), optionally
shrinks it so that its longer side is at most ``max_side`` (area interpolation; the outputs
are then written at that smaller size), runs the model in batches of same-size images and
writes, for an input ``<name>.<ext>``::

    <out_dir>/<name>_albedo.png   8-bit, round(albedo * 255)
    <out_dir>/<name>_shade.png    8-bit, round(shade * 255)
    <out_dir>/<name>_side.png     input | albedo | shade side by side (side_by_side=True)

A file that cannot be read, or that the model fails on, becomes a failed
:class:`DecomposeResult` naming it; the other files are still processed. Nothing is left
half-written: the outputs of one image are written to temporary files and renamed into
place together, the output folder is created only when the first image is written (and
removed again if it was created and stays empty), and an interruption (Ctrl-C) keeps the
images finished before it.

The steps are separate functions: :func:`_check_options`, :func:`_model_device`,
:class:`_OutputFolder` (where outputs go), :func:`_read_item` (one input),
:class:`_Batcher` (same-size batches), :func:`_run_batch` (the model) and
:func:`_write_outputs` (one image's files).

Example:
    >>> import tempfile, os, torch, liet
    >>> from liet.inference import decompose_files, write_image
    >>> d = tempfile.mkdtemp()
    >>> write_image(os.path.join(d, "photo.png"), torch.rand(3, 20, 30))
    >>> model = liet.create_model("baseline_r")
    >>> [r.ok for r in decompose_files(model, [d], os.path.join(d, "out"))]
    [True]
    >>> sorted(os.listdir(os.path.join(d, "out")))
    ['photo_albedo.png', 'photo_shade.png']
"""

from __future__ import annotations

import os
import tempfile
import warnings
from collections import OrderedDict
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import torch
from torch import Tensor, nn
from tqdm.auto import tqdm

import liet
from liet.data.errors import DatasetError
from liet.runtime import PRECISION_CHOICES, PRECISIONS, autocast, resolve_device

from .io import (
    collect_inputs,
    encode_image,
    read_image_tensor,
    read_lidar_for,
    resize_max_side,
)

__all__ = [
    "PRECISIONS",
    "DecomposeResult",
    "OutputFolderError",
    "check_output_folder",
    "decompose_files",
    "load_inference_model",
    "resolve_device",
]


class OutputFolderError(ValueError):
    """The output folder cannot be used (a file is in the way, or it cannot be created)."""


@dataclass
class DecomposeResult:
    """What happened to one input file.

    Attributes:
        path: the input file.
        ok: whether all its outputs were written.
        outputs: kind ("albedo", "shade", "side") -> written file.
        size: (H, W) of the outputs (after ``max_side``); None when reading failed.
        error: why it failed (names the file), None when ``ok``.
    """

    path: Path
    ok: bool
    outputs: dict[str, Path] = field(default_factory=dict)
    size: tuple[int, int] | None = None
    error: str | None = None


@dataclass
class _Item:
    index: int
    path: Path
    image: Tensor  # (3, H, W) float32 [0, 1], after max_side
    lidar: Tensor | None = None  # (1, H, W)
    mask: Tensor | None = None  # (1, H, W)


def _n_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def load_inference_model(
    name: str | None = None,
    checkpoint: str | os.PathLike | None = None,
    device: str | torch.device | None = "cpu",
    warn: Callable[[str], None] | None = None,
) -> nn.Module:
    """The model ``liet decompose`` / ``liet export`` use, in eval mode on ``device``.

    Args:
        name: a registered model, built with random weights (meant for the parameter-free
            baselines such as ``retinex``; for learned models ``warn`` is told).
        checkpoint: a ``.safetensors`` file from :func:`liet.save_model` (trained weights).
        device: torch device, or ``"auto"``.
        warn: called with a warning message (default: :func:`warnings.warn`).

    Raises:
        ValueError: neither or both of ``name`` / ``checkpoint``.
        KeyError: unknown model name (the message lists the valid ones).
        FileNotFoundError, liet.models.WeightsError: a bad checkpoint.
    """
    if (name is None) == (checkpoint is None):
        raise ValueError("give exactly one of a model name or a checkpoint file")
    dev = resolve_device(device)
    if checkpoint is not None:
        model = liet.load_model(checkpoint, map_location=dev)
    else:
        model = liet.create_model(name).to(dev)
        if _n_parameters(model):
            msg = (f"model {name!r} has learned parameters and was built with RANDOM weights: "
                   "its outputs are meaningless; pass --checkpoint FILE for trained weights")
            (warn or (lambda m: warnings.warn(m, stacklevel=3)))(msg)
    return model.eval()


# ----------------------------------------------------------------------------- the steps
def _check_options(precision: str, batch_size: int, max_side: int | None) -> None:
    if precision not in PRECISION_CHOICES:
        raise ValueError(f"precision must be one of {PRECISION_CHOICES}, got {precision!r}")
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    if max_side is not None and max_side < 1:
        raise ValueError(f"max_side must be >= 1, got {max_side}")


def _check_lidar(model: nn.Module, lidar_dir: str | os.PathLike | None) -> bool:
    """Whether the model needs LiDAR; raise ``ValueError`` if it does and none is given."""
    if not getattr(model, "needs_lidar", False):
        return False
    name = getattr(model, "config", {}).get("name", type(model).__name__)
    if lidar_dir is None:
        raise ValueError(
            f"model {name!r} needs LiDAR intensity at inference: pass a folder of "
            "<name>.png 16-bit intensity maps (--lidar DIR / lidar_dir=...)"
        )
    if not Path(lidar_dir).is_dir():
        raise ValueError(f"LiDAR folder not found: {lidar_dir}")
    return True


def _model_device(model: nn.Module, device: str | torch.device | None) -> torch.device:
    """``device`` resolved, or the model's own device (CPU for a parameter-free model)."""
    if device is not None:
        return resolve_device(device)
    ref = next(iter(model.parameters()), None)
    return ref.device if ref is not None else torch.device("cpu")


class _OutputFolder:
    """The output folder: checked up front, created on the first write, removed if unused.

    The check creates the folder (if needed) and a temporary file in it, then removes
    both, so a folder that cannot be made or written to fails before any work is done.

    Raises:
        OutputFolderError: ``path`` is an existing file, or cannot be created or written.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self._created: list[Path] = []
        if self.path.exists() and not self.path.is_dir():
            raise OutputFolderError(f"--out {self.path} is an existing file, not a folder")
        try:
            self.ensure()
            with tempfile.TemporaryFile(dir=self.path, prefix=".liet-write-check"):
                pass
        except OSError as e:
            raise OutputFolderError(
                f"--out {self.path}: cannot write there ({e.strerror or e})"
            ) from e
        finally:
            self.remove_if_unused()

    def ensure(self) -> Path:
        """Create the folder (and missing parents) if needed; returns it.

        Raises:
            OSError: the folder cannot be created.
        """
        if not self.path.is_dir():
            missing = []
            p = self.path
            while not p.exists() and p != p.parent:
                missing.append(p)
                p = p.parent
            self._created += reversed(missing)
            self.path.mkdir(parents=True, exist_ok=True)
        return self.path

    def remove_if_unused(self) -> None:
        """Remove the folders this object created if nothing was written into them."""
        for d in reversed(self._created):
            try:
                d.rmdir()  # only succeeds when empty
            except FileNotFoundError:
                continue
            except OSError:
                break
        self._created = []


def check_output_folder(path: str | os.PathLike) -> None:
    """Raise :class:`OutputFolderError` unless ``path`` can hold the outputs (an existing
    writable folder, or one that can be created); leaves nothing behind."""
    _OutputFolder(path)


def _read_item(
    index: int,
    path: Path,
    lidar_dir: str | os.PathLike | None,
    max_side: int | None,
    needs_lidar: bool,
) -> _Item:
    """Read one input (and its LiDAR map); ``DatasetError`` naming the file."""
    raw = read_image_tensor(path)
    image = resize_max_side(raw, max_side)
    item = _Item(index, path, image)
    if needs_lidar:
        item.lidar, item.mask = read_lidar_for(
            path.stem, lidar_dir, tuple(raw.shape[-2:]), tuple(image.shape[-2:])
        )
    return item


class _Batcher:
    """Groups items of the same (H, W) into batches of ``batch_size``.

    To bound memory when sizes vary, the oldest group is released once more than
    4 batches' worth of items are waiting.
    """

    def __init__(self, batch_size: int) -> None:
        self.batch_size = batch_size
        self._pending: OrderedDict[tuple[int, int], list[_Item]] = OrderedDict()

    def add(self, item: _Item) -> Iterator[list[_Item]]:
        key = tuple(item.image.shape[-2:])
        self._pending.setdefault(key, []).append(item)
        if len(self._pending[key]) >= self.batch_size:
            yield self._pending.pop(key)
        elif sum(len(v) for v in self._pending.values()) > 4 * self.batch_size:
            yield self._pending.pop(next(iter(self._pending)))

    def flush(self) -> Iterator[list[_Item]]:
        while self._pending:
            yield self._pending.pop(next(iter(self._pending)))


def _run_batch(
    model: nn.Module, items: list[_Item], dev: torch.device, precision: str
) -> list[tuple[_Item, Tensor, Tensor] | tuple[_Item, str]]:
    """Decompose one batch: ``(item, albedo, shade)`` per item, or ``(item, error)``.

    A batch that fails is retried one image at a time, so the error names the right file.
    """
    image = torch.stack([it.image for it in items]).to(dev)
    lidar = mask = None
    if items[0].lidar is not None:
        lidar = torch.stack([it.lidar for it in items]).to(dev)
        mask = torch.stack([it.mask for it in items]).to(dev)
    try:
        with autocast(dev, precision):
            albedo, shade = model.decompose(image, lidar, mask)
        albedo = albedo.detach().to("cpu", torch.float32)
        shade = shade.detach().to("cpu", torch.float32)
    except (RuntimeError, ValueError) as e:
        if len(items) > 1:
            if dev.type == "cuda":
                torch.cuda.empty_cache()
            return [r for it in items for r in _run_batch(model, [it], dev, precision)]
        it = items[0]
        h, w = it.image.shape[-2:]
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        return [(it, f"{it.path}: the model failed on this {h}x{w} image ({first})")]
    return [(it, albedo[i], shade[i]) for i, it in enumerate(items)]


def _write_outputs(
    out: _OutputFolder, item: _Item, albedo: Tensor, shade: Tensor, side_by_side: bool
) -> DecomposeResult:
    """Write one image's outputs: all encoded first, then written and renamed together."""
    stem = item.path.stem
    images = {"albedo": albedo, "shade": shade}
    if side_by_side:
        images["side"] = torch.cat([item.image, albedo, shade], dim=2)
    tmp: dict[str, Path] = {}
    renamed: list[Path] = []
    try:
        encoded = {k: encode_image(v, ".png") for k, v in images.items()}
        folder = out.ensure()
        outputs = {k: folder / f"{stem}_{k}.png" for k in images}
        for k, data in encoded.items():
            tmp[k] = outputs[k].with_name(f".{outputs[k].name}.part")
            tmp[k].write_bytes(data)
        for k in encoded:
            os.replace(tmp[k], outputs[k])
            del tmp[k]
            renamed.append(outputs[k])
    except BaseException as e:
        for p in renamed:  # an incomplete set of this image's outputs: none of them
            p.unlink(missing_ok=True)
        if isinstance(e, (OSError, ValueError)):
            return DecomposeResult(item.path, False,
                                   error=f"{item.path}: cannot write outputs ({e})")
        raise
    finally:
        for p in tmp.values():  # what was not renamed into place
            p.unlink(missing_ok=True)
    h, w = item.image.shape[-2:]
    return DecomposeResult(item.path, True, outputs=outputs, size=(h, w))


# ----------------------------------------------------------------------------- the loop
def decompose_files(
    model: nn.Module,
    paths: Iterable[str | os.PathLike],
    out_dir: str | os.PathLike,
    *,
    lidar_dir: str | os.PathLike | None = None,
    max_side: int | None = None,
    side_by_side: bool = False,
    batch_size: int = 1,
    device: str | torch.device | None = None,
    precision: str = "fp32",
    progress: bool | None = False,
    on_result: Callable[[DecomposeResult], None] | None = None,
    on_skip: Callable[[Path, str], None] | None = None,
) -> list[DecomposeResult]:
    """Decompose image files and folders, writing ``<name>_albedo.png`` / ``<name>_shade.png``.

    Args:
        model: a zoo model (``decompose(image, lidar, mask) -> (albedo, shade)``); it is
            moved to ``device`` and used in eval mode.
        paths: image files and folders (folders: their files with an extension of
            :data:`liet.data.io.IMAGE_EXTENSIONS` -- png, jpg, jpeg, webp, bmp, tif,
            tiff -- non-recursive, sorted by name; see
            :func:`~liet.inference.io.collect_inputs`).
        out_dir: output folder (created when the first image is written).
        lidar_dir: IID-LI only (``model.needs_lidar``): folder of ``<name>.png`` 16-bit
            LiDAR intensity maps; ``<lidar_dir>/../mask/<name>.png`` is used as the
            validity mask when present, otherwise intensity > 0. See
            :func:`~liet.inference.io.read_lidar_for`.
        max_side: shrink inputs so that the longer side is at most this (area
            interpolation, aspect kept) before inference; outputs have that size.
        side_by_side: also write ``<name>_side.png`` = input | albedo | shade.
        batch_size: images per forward pass; only images of the same (H, W) share a
            batch. A batch that fails is retried one image at a time.
        device: torch device or ``"auto"``; default: the model's device (CPU if none).
        precision: ``"fp32"``, or ``"bf16"`` to run under ``torch.autocast(..., bfloat16)``
            (outputs are cast back to float32 before writing); ``"auto"``: bf16 where the
            device computes it natively (:func:`liet.runtime.resolve_precision`).
        progress: show a tqdm bar on stderr (None: only when stderr is a terminal).
        on_result: called with each :class:`DecomposeResult` as soon as it is known.
        on_skip: called with ``(path, reason)`` for each folder entry left out.

    Returns:
        One :class:`DecomposeResult` per input file, in input order.

    Raises:
        ValueError: bad options, or an IID-LI model without ``lidar_dir``.
        OutputFolderError: ``out_dir`` is a file or cannot be created (a ``ValueError``).
        KeyboardInterrupt: passed on after the finished images' outputs are in place.
    """
    _check_options(precision, batch_size, max_side)
    needs_lidar = _check_lidar(model, lidar_dir)
    dev = _model_device(model, device)
    model.to(dev).eval()
    out = _OutputFolder(out_dir)
    files = collect_inputs(paths, skip_outputs_in=out_dir, on_skip=on_skip)

    results: dict[int, DecomposeResult] = {}
    bar = tqdm(total=len(files), unit="img", desc="decompose", dynamic_ncols=True,
               disable=(None if progress is None else not progress))

    def finish(index: int, res: DecomposeResult) -> None:
        results[index] = res
        bar.update(1)
        if on_result is not None:
            on_result(res)

    def run(items: list[_Item]) -> None:
        h, w = items[0].image.shape[-2:]
        bar.set_postfix_str(f"{items[0].path.name} {h}x{w}", refresh=True)
        for r in _run_batch(model, items, dev, precision):
            if len(r) == 2:
                finish(r[0].index, DecomposeResult(r[0].path, False, error=r[1]))
            else:
                finish(r[0].index, _write_outputs(out, r[0], r[1], r[2], side_by_side))

    batcher = _Batcher(batch_size)
    owner: dict[str, Path] = {}
    try:
        for index, path in enumerate(files):
            if path.stem in owner:
                finish(index, DecomposeResult(path, False, error=(
                    f"{path}: its outputs would overwrite those of {owner[path.stem]} "
                    f"(same name {path.stem!r}); rename one of them")))
                continue
            owner[path.stem] = path
            try:
                item = _read_item(index, path, lidar_dir, max_side, needs_lidar)
            except DatasetError as e:
                finish(index, DecomposeResult(path, False, error=str(e)))
                continue
            for batch in batcher.add(item):
                run(batch)
        for batch in batcher.flush():
            run(batch)
    finally:
        bar.close()
        out.remove_if_unused()
    return [results[i] for i in sorted(results)]
