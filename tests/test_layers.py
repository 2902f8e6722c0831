"""Layering: a module imports only its own rank or lower, imports inside functions included.

Ranks: core (pstopt.domain, pstopt.units, pstopt.errors, pstopt.kinematics, pstopt/__init__) < catalog < sizing <
simulate < studies < reports < the command line (pstopt.cli). Every .py file of the installed
folders (pyproject's package-dir) is parsed; every ``import``, ``from ... import`` (relative
ones resolved) and ``importlib.import_module("...")`` with a literal name is checked.
"""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("core", "catalog", "sizing", "simulate", "studies", "reports", "cli")
CORE = {"pstopt", "pstopt.domain", "pstopt.units", "pstopt.errors", "pstopt.kinematics"}


def layer(module: str) -> str | None:
    """The layer of a ``pstopt`` module, None for a module outside every layer."""
    if module in CORE:
        return "core"
    parts = module.split(".")
    if len(parts) >= 2 and parts[0] == "pstopt" and parts[1] in LAYERS[1:]:
        return parts[1]
    return None


def project_sources(root: Path = ROOT) -> dict[str, tuple[Path, bool]]:
    """Module name -> (file, is a package's __init__) for every .py of pyproject's package-dir."""
    config = tomllib.loads((root / "pyproject.toml").read_text())
    package_dir = config["tool"]["setuptools"]["package-dir"]
    folders = {(root / folder).resolve(): package for package, folder in package_dir.items()}
    out = {}
    for folder, package in folders.items():
        for path in sorted(folder.rglob("*.py")):
            rel = path.relative_to(folder)
            if any(part.startswith((".", "__pycache__")) for part in rel.parts):
                continue
            # a sub-folder mapped to a package of its own is listed under that package
            if any(f != folder and folder in f.parents and f in path.parents for f in folders):
                continue
            parts = [package, *rel.with_suffix("").parts]
            is_package = parts[-1] == "__init__"
            out[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return out


def imports(module: str, source: str, is_package: bool, known: set[str]) -> list[str]:
    """Every pstopt module that ``source`` (module ``module``) imports, anywhere in the file."""
    package = module if is_package else module.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for alias in node.names:  # `from pkg import submodule` imports the submodule
                sub = f"{target}.{alias.name}"
                found.append(sub if sub in known else target)
        elif (
            isinstance(node, ast.Call)
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
            and getattr(node.func, "attr", getattr(node.func, "id", None))
            in ("import_module", "__import__")
        ):
            found.append(node.args[0].value)
    return [name for name in found if name == "pstopt" or name.startswith("pstopt.")]


def violations(sources: dict[str, tuple[str, bool]]) -> list[str]:
    """``module -> imported (layer rank a > layer rank b)`` for every import against the ranks,
    and every pstopt module (importing or imported) that belongs to no layer."""
    known = set(sources)
    out = []
    for module, (source, is_package) in sorted(sources.items()):
        own = layer(module)
        if own is None:
            out.append(f"{module}: in no layer (core is {', '.join(sorted(CORE))})")
            continue
        for target in imports(module, source, is_package, known):
            theirs = layer(target)
            if theirs is None:
                out.append(f"{module} -> {target}: imported module in no layer")
            elif LAYERS.index(theirs) > LAYERS.index(own):
                out.append(
                    f"{module} -> {target} ({theirs} rank {LAYERS.index(theirs)} > "
                    f"{own} rank {LAYERS.index(own)})"
                )
    return out


def test_project_imports_follow_the_ranks():
    files = project_sources()
    assert {
        "pstopt",
        "pstopt.cli",
        "pstopt.catalog.loader",
        "pstopt.simulate.dynamic",
        "pstopt.reports.unit_map",
    } <= set(files)
    sources = {m: (path.read_text(), is_package) for m, (path, is_package) in files.items()}
    found = violations(sources)
    assert not found, "imports against the layer ranks:\n" + "\n".join(found)


def argparse_uses(source: str) -> list[str]:
    """``import argparse`` and ``.add_parser(`` / ``.add_argument(`` calls in a source."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module]
            found += [
                f"line {node.lineno}: import argparse"
                for n in names
                if n and n.split(".")[0] == "argparse"
            ]
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr in ("add_parser", "add_argument", "add_subparsers")
        ):
            found.append(f"line {node.lineno}: .{node.func.attr}()")
    return found


def test_no_layer_below_the_command_line_holds_argparse_code():
    assert argparse_uses("import argparse\nsub.add_parser('x').add_argument('--y')\n")
    offenders = {
        m: argparse_uses(path.read_text())
        for m, (path, _) in project_sources().items()
        if layer(m) != "cli"
    }
    offenders = {m: uses for m, uses in offenders.items() if uses}
    assert not offenders, offenders


@pytest.mark.parametrize(
    "module, source, is_package, bad",
    [
        (
            "pstopt.catalog.bad",
            "def f():\n    from pstopt.simulate import dynamic\n",
            False,
            "pstopt.catalog.bad -> pstopt.simulate.dynamic (simulate rank 3 > catalog rank 1)",
        ),
        (
            "pstopt.sizing.bad",
            "from ..reports.unit_map import unit_map\n",
            False,
            "pstopt.sizing.bad -> pstopt.reports.unit_map (reports rank 5 > sizing rank 2)",
        ),
        (
            "pstopt.studies",
            "from . import bad\nfrom ..cli import main\n",
            True,
            "pstopt.studies -> pstopt.cli (cli rank 6 > studies rank 4)",
        ),
        (
            "pstopt.errors",
            "import pstopt.catalog.loader as loader\n",
            False,
            "pstopt.errors -> pstopt.catalog.loader (catalog rank 1 > core rank 0)",
        ),
        (
            "pstopt.simulate.bad",
            "import importlib\nimportlib.import_module('pstopt.studies.space')\n",
            False,
            "pstopt.simulate.bad -> pstopt.studies.space (studies rank 4 > simulate rank 3)",
        ),
        ("pstopt.helpers", "import os\n", False, "pstopt.helpers: in no layer"),
    ],
)
def test_checker_catches_a_forbidden_import(module, source, is_package, bad):
    allowed = {
        "pstopt.simulate.dynamic": (
            "from pstopt.catalog import load_catalog\nfrom . import batch\nfrom .. import errors\n",
            False,
        ),
        "pstopt.studies.bad": ("", False),
        "pstopt.cli": ("import pstopt.reports\n", True),
    }
    assert violations(allowed) == []
    found = violations({**allowed, module: (source, is_package)})
    assert len(found) == 1 and found[0].startswith(bad), found


#: Import circles allowed between project modules: none (issue 17 removed the last ones).
KNOWN_CIRCLES: tuple[frozenset, ...] = ()


def import_graph(sources: dict[str, tuple[str, bool]]) -> dict[str, set[str]]:
    """Module -> the project modules it imports (anywhere in the file, itself left out)."""
    known = set(sources)
    return {
        module: {
            t for t in imports(module, source, is_package, known) if t in known and t != module
        }
        for module, (source, is_package) in sources.items()
    }


def circles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """The import circles of a graph: its strongly connected components of two modules or more
    (Tarjan's algorithm, iterative)."""
    index, low, on_stack, stack, found = {}, {}, set(), [], []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, targets = work[-1]
            target = next(targets, None)
            if target is not None:
                if target not in index:
                    index[target] = low[target] = len(index)
                    stack.append(target)
                    on_stack.add(target)
                    work.append((target, iter(sorted(graph[target]))))
                elif target in on_stack:
                    low[node] = min(low[node], index[target])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = set()
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.add(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(frozenset(component))
    return found


def test_circle_finder_finds_a_circle_through_a_function_level_import():
    sources = {
        "pstopt.studies.a": ("from pstopt.studies import b\n", False),
        "pstopt.studies.b": ("def f():\n    from pstopt.studies.c import x\n", False),
        "pstopt.studies.c": ("import pstopt.studies.a\n", False),
        "pstopt.studies.d": ("from pstopt.studies import a\n", False),
    }
    assert circles(import_graph(sources)) == [
        frozenset({"pstopt.studies.a", "pstopt.studies.b", "pstopt.studies.c"})
    ]
    del sources["pstopt.studies.c"]
    assert circles(import_graph(sources)) == []


def test_no_import_circle_between_project_modules():
    sources = {
        m: (path.read_text(), is_package) for m, (path, is_package) in project_sources().items()
    }
    found = [c for c in circles(import_graph(sources)) if c not in KNOWN_CIRCLES]
    assert not found, "import circles (imports inside functions counted):\n" + "\n".join(
        " <-> ".join(sorted(c)) for c in found
    )
