"""The repository stands on its own: every Markdown file its code, configs and docs name
exists in it, and nothing points outside it (a reading-room folder, a paper's source file)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCANNED = ["README.md", "Makefile", "pyproject.toml", "liet", "recipes", "benchmarks", "docs", "tests"]
SUFFIXES = {".py", ".md", ".yaml", ".yml", ".toml", ""}
MD = re.compile(r"(?<![\w/.-])((?:[\w-]+/)*[\w-]+\.md)\b")
OUTSIDE = re.compile(r"\.\./shared|LIET\.tex|papers/|REFERENCE\.md|EVALUATION\.md|DATA\.md|\bissue \d+")
# names that are outputs the code writes (not pointers to repository files)
WRITTEN = {"results.md", "profile_before.md", "profile_after.md"}


def _files():
    for entry in SCANNED:
        path = ROOT / entry
        paths = [path] if path.is_file() else sorted(path.rglob("*"))
        for p in paths:
            if p.is_file() and p.suffix in SUFFIXES and "results" not in p.relative_to(ROOT).parts[:2]:
                yield p


def _resolves(name: str, source: Path) -> bool:
    bases = [ROOT, source.parent, ROOT / "docs", ROOT / "benchmarks"]
    return any((b / name).is_file() for b in bases)


FILES = list(_files())


def test_the_scan_sees_the_docs():
    names = {p.relative_to(ROOT).as_posix() for p in FILES}
    assert {"README.md", "docs/reference.md", "liet/eval/lidar_path.py"} <= names


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_markdown_pointers_exist_and_none_leaves_the_repository(path):
    text = path.read_text(encoding="utf-8", errors="replace")
    if path.name != Path(__file__).name:
        bad = sorted({m.group(0) for m in OUTSIDE.finditer(text)})
        assert not bad, f"{path.relative_to(ROOT)} points outside the repository: {bad}"
    missing = sorted({m for m in MD.findall(text)
                      if Path(m).name not in WRITTEN and not _resolves(m, path)})
    assert not missing, f"{path.relative_to(ROOT)} names Markdown files that do not exist: {missing}"
