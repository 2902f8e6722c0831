"""Loading the catalogue folder into domain objects (see :mod:`pstopt.domain`)."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from pstopt.domain import Design, Engine, LossModelSpec, Scenarios, SizingEfficiencies, Vehicle
from pstopt.errors import InputError, Problem

DEFAULT_CATALOG_DIR = Path(__file__).resolve().parent


def _read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise InputError(Problem(str(path), None, None, "file not found")) from None
    except tomllib.TOMLDecodeError as exc:
        line = getattr(exc, "lineno", None)
        raise InputError(Problem(str(path), line, None, f"not valid TOML: {exc}")) from None


def _resolve(folder: Path, kind: str, name_or_path: str | Path, suffix: str) -> Path:
    """A bundled resource by name (``paper-10t``) or a file by path."""
    candidate = Path(name_or_path)
    if candidate.suffix == suffix and candidate.exists():
        return candidate
    path = folder / f"{name_or_path}{suffix}"
    if path.exists():
        return path
    known = sorted(p.stem for p in folder.glob(f"*{suffix}"))
    raise InputError(Problem(str(name_or_path), None, None,
                             f"no {kind} of that name or path; known {kind}s: {', '.join(known) or 'none'}"))


@dataclass
class Catalog:
    """A loaded catalogue folder. ``units`` is indexed by unit id, columns as in ``units.csv``."""

    root: Path
    units: pd.DataFrame
    planetary_rules: dict = field(default_factory=dict)

    # --- named resources -------------------------------------------------------------------
    def names(self, kind: str) -> list[str]:
        """Names of the bundled resources of a kind: vehicles, designs, engines, cycles, loss_models."""
        suffix = ".csv" if kind == "cycles" else ".toml"
        return sorted(p.stem for p in (self.root / kind).glob(f"*{suffix}"))

    def vehicle(self, name_or_path: str | Path) -> Vehicle:
        path = _resolve(self.root / "vehicles", "vehicle", name_or_path, ".toml")
        data = _read_toml(path)
        data.setdefault("name", path.stem)
        eff = SizingEfficiencies(**data.pop("efficiency"))
        scen = Scenarios(**data.pop("scenarios"))
        return Vehicle(efficiency=eff, scenarios=scen, **data)

    def design(self, name_or_path: str | Path) -> Design:
        path = _resolve(self.root / "designs", "design", name_or_path, ".toml")
        data = _read_toml(path)
        data.setdefault("name", path.stem)
        data["gearbox_ratios"] = tuple(float(x) for x in data["gearbox_ratios"])
        return Design(**data)

    def engine(self, name_or_path: str | Path) -> Engine:
        path = _resolve(self.root / "engines", "engine", name_or_path, ".toml")
        data = _read_toml(path)
        data.setdefault("name", path.stem)
        curve = pd.read_csv(path.parent / data.pop("full_load_curve"))
        return Engine(curve_speed_rpm=tuple(curve["speed_rpm"].astype(float)),
                      curve_torque_nm=tuple(curve["torque_nm"].astype(float)), **data)

    def loss_model(self, name_or_path: str | Path) -> LossModelSpec:
        path = _resolve(self.root / "loss_models", "loss model", name_or_path, ".toml")
        data = _read_toml(path)
        name = data.pop("name", path.stem)
        form = data.pop("form")
        source = data.pop("source", "")
        return LossModelSpec(name=name, form=form, params=data, source=source)

    def cycle(self, name_or_path: str | Path) -> pd.DataFrame:
        path = _resolve(self.root / "cycles", "cycle", name_or_path, ".csv")
        return pd.read_csv(path, comment="#")


def load_catalog(root: str | Path | None = None) -> Catalog:
    """Load (and validate) a catalogue folder; the embedded default when ``root`` is None."""
    root = DEFAULT_CATALOG_DIR if root is None else Path(root)
    if not root.is_dir():
        raise InputError(Problem(str(root), None, None, "catalogue folder not found"))
    units = pd.read_csv(root / "units.csv").set_index("id", drop=False)
    rules = _read_toml(root / "planetary.toml") if (root / "planetary.toml").exists() else {}
    return Catalog(root=root, units=units, planetary_rules=rules)
