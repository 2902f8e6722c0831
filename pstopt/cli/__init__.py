"""The ``pstopt`` command: the top layer, one module per command group.

Every argparse parser and handler lives here (``init``, ``size``, ``simulate``, ``study``,
``report``, ``explore``, ``catalog``, ``bench``); each module has a ``register(subparsers)`` function, and its handlers
call the layers' Python API and format what it returns. Handlers return an exit code. Bad input
is reported as one line per problem (``file:line: column: what is wrong (found X)``) and exit
code 1; a bug is one line and exit code 2; tracebacks only with ``--debug``.

A command's catalogue is its ``--catalog DIR``, else the current folder when it is a workspace
(:func:`pstopt.catalog.workspace.current_workspace`), else the shipped one; what a workspace's
overlay replaces is said on stderr, one ``note:`` line each.
"""

from __future__ import annotations

import argparse
import logging
import sys

from pstopt import __version__
from pstopt.cli import bench, catalog, explore, init, report, simulate, size, study
from pstopt.errors import InputError

#: Command groups, in the order they appear in --help.
COMMANDS = (init, size, simulate, study, report, explore, catalog, bench)


class _Notices(logging.Handler):
    """Prints the catalogue's notices (what an overlay replaced) once each on stderr."""

    def __init__(self):
        super().__init__(logging.INFO)
        self.seen: set[str] = set()

    def emit(self, record: logging.LogRecord) -> None:
        message = record.getMessage()
        if message not in self.seen:
            self.seen.add(message)
            print(f"note: {message}", file=sys.stderr)


def _workspace_defaults(args: argparse.Namespace) -> None:
    """``--catalog`` (and ``catalog check``'s DIR) default to the current folder when it is a
    workspace; ``args.catalog_given`` says whether the user gave one."""
    from pstopt.catalog.workspace import current_workspace

    args.catalog_given = getattr(args, "catalog", None) is not None
    here = current_workspace()
    if here is None:
        return
    for option in ("catalog", "dir"):
        if (
            option in vars(args)
            and getattr(args, option) is None
            and getattr(args, "handler", None) is not init.run
        ):
            setattr(args, option, str(here))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pstopt",
        description=(
            "Size, simulate and optimise hydrostatic (HST) and power-split (PST) transmissions "
            "for wheel loaders. Units in option names and outputs: speeds in km/h (vehicle) or "
            "rpm (shafts), pressures in bar, displacements in cc/rev, energies in kJ."
        ),
    )
    parser.add_argument("--version", action="version", version=f"pstopt {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in COMMANDS:
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "handler", None):
        parser.print_help()
        return 2
    notices = _Notices()
    logging.getLogger("pstopt.catalog").addHandler(notices)
    logging.getLogger("pstopt.catalog").setLevel(logging.INFO)
    try:
        _workspace_defaults(args)
        return int(args.handler(args) or 0)
    except InputError as exc:
        if args.debug:
            raise
        for problem in exc.problems:
            print(f"error: {problem}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # output piped into `head` and the like: stop quietly
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except OSError as exc:  # the machine refused: disk full, no permission, a file gone
        if args.debug or exc.strerror is None:
            raise
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"error: {where}{exc.strerror}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: say so in one line unless debugging
        if args.debug:
            raise
        cause = exc.__cause__ or exc.__context__
        because = (
            ""
            if cause is None
            else f"; caused by {type(cause).__name__}: {str(cause).splitlines()[0] if str(cause) else ''}"
        )
        print(
            f"internal error: {type(exc).__name__}: {exc}{because} (rerun with --debug for a "
            "traceback)",
            file=sys.stderr,
        )
        return 2
    finally:
        logging.getLogger("pstopt.catalog").removeHandler(notices)
