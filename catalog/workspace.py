"""A user's workspace: a project folder whose catalogue overlays the shipped one.

A workspace is a folder holding :data:`WORKSPACE_FILE` (``pstopt.toml``, written by
``pstopt init``); its :data:`OVERLAY_FOLDER` (``catalog/``) has any subset of the catalogue's
kinds in the shipped layout (``units.csv``, ``vehicles/``, ``engines/``, ``cycles/``, ...,
``control.toml``, ``planetary.toml``). The overlay's rules
(:func:`pstopt.catalog.validate.read_catalog`):

* an item file (vehicle, engine, design, cycle, loss model, ...) adds an item, or replaces the
  shipped item of its name, with a notice naming the file;
* a ``units.csv`` row adds a unit; an id that is shipped too is a clash, an error at that row
  (designs and studies pick units by id: one id must mean one unit);
* ``control.toml`` and ``planetary.toml`` replace the shipped settings key by key (a notice
  names them); the rules between keys are checked on the merged settings;
* a folder, CSV or TOML file of no catalogue kind is an error (a typo such as ``vehicle/``).

Any other folder given as a catalogue is a complete catalogue on its own, as before.

    >>> from pathlib import Path
    >>> catalog_folders(None)[1] is None
    True
"""

from __future__ import annotations

import shutil
from pathlib import Path

from pstopt.catalog.schemas import DESCRIPTION, Key, TomlSpec
from pstopt.catalog.validate import read_toml
from pstopt.errors import InputError, Problem

#: The shipped catalogue's data files (CSV and TOML), apart from the loader's modules
#: (``pstopt.catalog.DEFAULT_CATALOG_DIR``).
SHIPPED_CATALOG_DIR = Path(__file__).resolve().parent / "data"
#: The file that makes a folder a workspace.
WORKSPACE_FILE = "pstopt.toml"
#: The workspace's catalogue overlay, inside it.
OVERLAY_FOLDER = "catalog"
#: What ``pstopt init`` copies: an overlay with an example of the kinds a user adds first, a
#: study that uses them and a README saying what each file is.
TEMPLATE_DIR = Path(__file__).resolve().parent / "workspace-template"

#: The keys of ``pstopt.toml``.
WORKSPACE = TomlSpec(
    keys={
        "name": Key("string", "name of the project", required=False),
        "description": DESCRIPTION,
    }
)


def is_workspace(folder: str | Path) -> bool:
    return (Path(folder) / WORKSPACE_FILE).is_file()


def _check_marker(workspace: Path) -> None:
    """Validate ``pstopt.toml``: raise :class:`InputError` at its file, line and key."""
    _, problems = read_toml(workspace / WORKSPACE_FILE, WORKSPACE)
    if problems:
        raise InputError(problems)


def catalog_folders(folder: str | Path | None) -> tuple[Path, Path | None]:
    """The catalogue folder and overlay a ``--catalog`` value means: None, the shipped one
    alone; a workspace (or its ``catalog/`` folder), the shipped one with the workspace's
    overlay; any other folder, that folder alone (a complete catalogue)."""
    if folder is None:
        return SHIPPED_CATALOG_DIR, None
    folder = Path(folder)
    if is_workspace(folder):
        _check_marker(folder)
        overlay = folder / OVERLAY_FOLDER
        if not overlay.is_dir():
            raise InputError(
                Problem(
                    str(overlay),
                    None,
                    None,
                    "the workspace's catalogue "
                    "folder not found (pstopt init writes one; it may be "
                    "empty)",
                )
            )
        return SHIPPED_CATALOG_DIR, overlay
    if folder.name == OVERLAY_FOLDER and is_workspace(folder.parent):
        return catalog_folders(folder.parent)
    return folder, None


def current_workspace(cwd: str | Path | None = None) -> Path | None:
    """The current folder when it is a workspace, else None."""
    cwd = Path.cwd() if cwd is None else Path(cwd)
    return cwd if is_workspace(cwd) else None


def init_workspace(folder: str | Path) -> list[Path]:
    """Write a new workspace into ``folder`` (created; it must be empty): the files of
    :data:`TEMPLATE_DIR`. Returns the files written, relative to ``folder``."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise InputError(Problem(str(folder), None, None, "is a file, not a folder"))
    if folder.is_dir() and any(folder.iterdir()):
        raise InputError(
            Problem(
                str(folder),
                None,
                None,
                "folder is not empty: pstopt init "
                "writes a new workspace into an empty or new folder only "
                "(nothing was written)",
            )
        )
    shutil.copytree(
        TEMPLATE_DIR,
        folder,
        dirs_exist_ok=True,
        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"),
    )
    return sorted(p.relative_to(folder) for p in folder.rglob("*") if p.is_file())
