"""The public surface of liet.losses: names, docs, independence from the rest of liet."""

import ast
import inspect
from pathlib import Path

import pytest
from torch import nn

import liet.losses
import liet.losses.functional as LF

LOSSES_DIR = Path(liet.losses.__file__).parent

MODULES = [
    "AdversarialLoss",
    "AlbedoAlignmentLoss",
    "ContentReconstructionLoss",
    "DensificationLoss",
    "ImageReconstructionLoss",
    "IntensityConsistencyLoss",
    "KLDLoss",
    "LocalAlbedoAlignmentLoss",
    "MaskedL1Loss",
    "PerceptualLoss",
    "PhysicalLoss",
    "SmoothnessLoss",
    "StyleReconstructionLoss",
    "WeightedSum",
]
WITHOUT_REDUCTION = {"AdversarialLoss", "WeightedSum"}


def test_all_names_are_exported():
    assert sorted(liet.losses.__all__) == sorted([*MODULES, "functional"])
    for name in liet.losses.__all__:
        assert hasattr(liet.losses, name), name
    for name in LF.__all__:
        assert callable(getattr(LF, name)), name


@pytest.mark.parametrize("name", MODULES)
def test_modules_are_documented_and_take_reduction(name):
    cls = getattr(liet.losses, name)
    assert issubclass(cls, nn.Module)
    assert "Example:" in (cls.__doc__ or "")
    params = inspect.signature(cls).parameters
    assert ("reduction" in params) == (name not in WITHOUT_REDUCTION)


@pytest.mark.parametrize("name", LF.__all__)
def test_functions_are_documented(name):
    doc = getattr(LF, name).__doc__ or ""
    assert "Example:" in doc and ("Args:" in doc or "Returns:" in doc)


def test_losses_import_nothing_else_from_liet():
    """Other projects use liet.losses alone: no import of liet.models, liet.data, ..."""
    for path in sorted(LOSSES_DIR.rglob("*.py")):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                assert node.level == 0, f"{path.name}: use absolute imports"
                modules = [node.module or ""]
            elif isinstance(node, ast.Import):
                modules = [alias.name for alias in node.names]
            else:
                continue
            for module in modules:
                if module == "liet" or module.startswith("liet."):
                    assert module.startswith("liet.losses"), f"{path.name} imports {module}"
