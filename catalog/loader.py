"""Loading the catalogue folder into domain objects (see :mod:`pstopt.domain`).

:func:`load_catalog` validates the whole folder (rules in :mod:`pstopt.catalog.schemas`) and
raises :class:`InputError` listing every problem. The per-item loaders of :class:`Catalog` take a
bundled name or the path of a user's own file; a file is validated with the same rules,
references (unit ids, engine and vehicle names, ...) resolved against the catalogue.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from pstopt.catalog.validate import ITEM_KINDS, SINGULAR, SUFFIX, read_catalog, read_item
from pstopt.domain import Design, Engine, LossModelSpec, Scenarios, SizingEfficiencies, Vehicle
from pstopt.errors import InputError, Problem

DEFAULT_CATALOG_DIR = Path(__file__).resolve().parent


def _kind(kind: str) -> str:
    """Accept ``loss-models`` for ``loss_models``."""
    return kind.replace("-", "_")


def _resolve(folder: Path, kind: str, name_or_path: str | Path, suffix: str) -> Path:
    """A bundled resource by name (``paper-10t``) or a file by path."""
    candidate = Path(name_or_path)
    if candidate.suffix == suffix:
        if candidate.exists():
            return candidate
        raise InputError(Problem(str(candidate), None, None, "file not found"))
    path = folder / f"{name_or_path}{suffix}"
    if path.exists():
        return path
    known = ", ".join(sorted(p.stem for p in folder.glob(f"*{suffix}"))) or "none"
    raise InputError(Problem(str(name_or_path), None, None,
                             f"no {kind} of that name or path; known {kind}s: {known}"))


def _vehicle(data: dict) -> Vehicle:
    data = dict(data)
    return Vehicle(efficiency=SizingEfficiencies(**data.pop("efficiency")),
                   scenarios=Scenarios(**data.pop("scenarios")), **data)


def _design(data: dict) -> Design:
    return Design(**data)


def _engine(data: dict) -> Engine:
    data = dict(data)
    curve = data.pop("full_load_curve")
    return Engine(curve_speed_rpm=tuple(curve["speed_rpm"]),
                  curve_torque_nm=tuple(curve["torque_nm"]), **data)


def _loss_model(data: dict) -> LossModelSpec:
    data = dict(data)
    name, form, source = data.pop("name"), data.pop("form"), data.pop("source", "")
    data.pop("description", None)
    return LossModelSpec(name=name, form=form, params=data, source=source)


def _cycle(table: pd.DataFrame) -> pd.DataFrame:
    cycle = table.reset_index(drop=True)
    cycle["gear"] = cycle["gear"].astype(int)
    return cycle


_BUILD = {"vehicles": _vehicle, "designs": _design, "engines": _engine, "loss_models": _loss_model,
          "cycles": _cycle}


@dataclass
class Catalog:
    """A loaded catalogue folder. ``units`` is indexed by unit id, columns as in ``units.csv``.

    ``items`` holds the validated data of every bundled item by kind and name (filled by
    :func:`load_catalog`); items not in it are read and validated on request.
    """

    root: Path
    units: pd.DataFrame
    planetary_rules: dict = field(default_factory=dict)
    items: dict[str, dict[str, object]] = field(default_factory=dict, repr=False)

    # --- named resources -------------------------------------------------------------------
    def names(self, kind: str) -> list[str]:
        """Names of the bundled items of a kind: units, vehicles, designs, engines, cycles,
        loss_models (or loss-models)."""
        kind = _kind(kind)
        if kind == "units":
            return list(self.units.index)
        if kind not in SUFFIX:
            raise ValueError(f"unknown kind {kind!r}; kinds: units, {', '.join(ITEM_KINDS)}")
        return sorted(p.stem for p in (self.root / kind).glob(f"*{SUFFIX[kind]}"))

    def references(self) -> dict[str, set[str]]:
        """The names other files may refer to, by kind."""
        return {"units": set(self.units.index),
                **{kind: set(self.names(kind)) for kind in ITEM_KINDS}}

    def _item(self, kind: str, name_or_path: str | Path):
        data = self.items.get(kind, {}).get(name_or_path) if isinstance(name_or_path, str) else None
        if data is None:
            path = _resolve(self.root / kind, SINGULAR[kind], name_or_path, SUFFIX[kind])
            bundled = path.parent.resolve() == (self.root / kind).resolve()
            expect_name = path.stem if bundled else None
            data, problems = read_item(kind, path, self.references(), expect_name)
            if problems:
                raise InputError(problems)
            if kind != "cycles":
                data.setdefault("name", path.stem)
        return _BUILD[kind](data)

    def vehicle(self, name_or_path: str | Path) -> Vehicle:
        return self._item("vehicles", name_or_path)

    def design(self, name_or_path: str | Path) -> Design:
        return self._item("designs", name_or_path)

    def engine(self, name_or_path: str | Path) -> Engine:
        return self._item("engines", name_or_path)

    def loss_model(self, name_or_path: str | Path) -> LossModelSpec:
        return self._item("loss_models", name_or_path)

    def cycle(self, name_or_path: str | Path) -> pd.DataFrame:
        """A drive cycle: columns as in the file (see ``CycleTable``), float, ``gear`` int."""
        return self._item("cycles", name_or_path)


def load_catalog(root: str | Path | None = None) -> Catalog:
    """Load and validate a catalogue folder; the embedded default when ``root`` is None.

    Raises :class:`InputError` with every problem found in the folder.
    """
    contents = read_catalog(DEFAULT_CATALOG_DIR if root is None else Path(root))
    if contents.problems:
        raise InputError(contents.problems)
    for kind, items in contents.items.items():
        for name, data in items.items():
            if kind != "cycles":
                data.setdefault("name", name)
    units = contents.units.set_index("id", drop=False)
    return Catalog(root=contents.root, units=units, planetary_rules=contents.planetary,
                   items=contents.items)
