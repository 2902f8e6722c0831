"""Where the command line writes files: checked before any work is done, so that a wrong
``--out`` is one line of bad input (exit 1), not a failure after minutes of simulation."""

from __future__ import annotations

from pathlib import Path

from pstopt.errors import InputError, Problem


def output_file(value: str, option: str, suffixes: tuple[str, ...]) -> Path:
    """``value`` as a file to write, its folder created; its suffix one of ``suffixes``."""
    path = Path(value)
    if path.suffix.lower() not in suffixes:
        raise InputError(Problem(option, None, None, f"must end in {' or '.join(suffixes)}", value))
    if path.is_dir():
        raise InputError(Problem(option, None, None, "is a folder, not a file", value))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(
            Problem(option, None, None, f"cannot create its folder: {exc.strerror}", value)
        ) from None
    return path


def figure_file(value: str, option: str) -> Path:
    """A figure file in a format matplotlib writes (png, pdf, svg, ...)."""
    from matplotlib.figure import Figure

    formats = tuple(f".{f}" for f in Figure().canvas.get_supported_filetypes())
    return output_file(value, option, formats)


#: The help of every ``--catalog`` option.
CATALOG_HELP = (
    "catalogue folder or workspace (default: the current folder when it is a "
    "workspace, else the embedded one)"
)
