"""``pstopt init DIR``: write a new workspace, a project folder whose catalogue overlays the
shipped one (:mod:`pstopt.catalog.workspace`): ``pstopt.toml`` (the marker), ``catalog/`` with an
example vehicle, engine, units, cycle and design, ``studies/my-study.toml`` that uses them, and a
README of what each file is. Refuses a folder that is not empty.

Every command run in a workspace folder uses its catalogue (or give ``--catalog DIR``).
"""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "init",
        help="write a new workspace: your own catalogue items and a study over them",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("dir", metavar="DIR", help="folder to write (new or empty)")
    parser.set_defaults(handler=run)


def run(args) -> int:
    from pstopt.catalog.workspace import init_workspace

    written = init_workspace(args.dir)
    for path in written:
        print(f"wrote {args.dir}/{path}")
    print(
        f"workspace {args.dir}: cd {args.dir} and run e.g. `pstopt catalog list` or "
        "`pstopt study check studies/my-study.toml` (README.md says what each file is)"
    )
    return 0
