"""Lay out the installed package tree ``pstopt/`` with symbolic links, for static tools.

The top-level folders (``catalog/``, ``sizing/``, ``simulate/``, ...) install as subpackages
of ``pstopt`` (``[tool.setuptools] package-dir`` in pyproject.toml), which an editable
install serves through an import hook that static readers (mypy, griffe for the API pages)
cannot follow. This writes ``DIR/pstopt/`` whose entries link to the repository's files, as
the package-dir mapping says; ``DIR`` is then their search path.

    python tools/pkgtree.py build/pkgtree
"""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def package_dirs(root: Path = ROOT) -> dict[str, Path]:
    """``pstopt.X`` -> its folder, from pyproject.toml."""
    config = tomllib.loads((root / "pyproject.toml").read_text())
    mapping = config["tool"]["setuptools"]["package-dir"]
    return {name: root / folder for name, folder in mapping.items()}


def lay_out(target: Path, root: Path = ROOT) -> Path:
    """Write ``target/pstopt`` (replacing an older tree) and return ``target``."""
    target = Path(target)
    package = target / "pstopt"
    if package.is_dir() and not package.is_symlink():
        for link in package.iterdir():  # only links live here: unlink them, never follow them
            link.unlink()
    package.mkdir(parents=True, exist_ok=True)
    dirs = package_dirs(root)
    for entry in dirs["pstopt"].iterdir():
        if entry.name != "__pycache__":
            (package / entry.name).symlink_to(entry)
    for name, folder in dirs.items():
        if name != "pstopt":
            (package / name.split(".", 1)[1]).symlink_to(folder, target_is_directory=True)
    return target


if __name__ == "__main__":
    print(lay_out(Path(sys.argv[1] if len(sys.argv) > 1 else ROOT / "build" / "pkgtree")))
