"""Loading the catalogue folder into domain objects (see :mod:`pstopt.domain`).

:func:`load_catalog` validates the whole folder (rules in :mod:`pstopt.catalog.schemas`) and
raises :class:`InputError` listing every problem. The per-item loaders of :class:`Catalog` take a
bundled name or the path of a user's own file; a file is validated with the same rules,
references (unit ids, engine and vehicle names, ...) resolved against the catalogue.
"""

from __future__ import annotations

import difflib
import logging
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from pstopt.catalog.schemas import layout_of
from pstopt.catalog.validate import (
    ITEM_KINDS,
    SINGULAR,
    SUFFIX,
    ItemData,
    Origin,
    TomlData,
    catalog_paths,
    design_ratio_problems,
    read_catalog,
    read_item,
)
from pstopt.catalog.workspace import SHIPPED_CATALOG_DIR, catalog_folders
from pstopt.domain import (
    Architecture,
    Design,
    DrivelineInertias,
    DynamicParams,
    Engine,
    FuelMap,
    Layout,
    LossModelSpec,
    Scenarios,
    SizingEfficiencies,
    TorqueConverter,
    Vehicle,
)
from pstopt.errors import InputError, Problem
from pstopt.units import BAR_TO_PA, KMH_TO_MPS, KW_TO_W, L_TO_M3, RPM_TO_RADPS

#: The shipped catalogue's data files (CSV and TOML), apart from the loader's modules.
DEFAULT_CATALOG_DIR = SHIPPED_CATALOG_DIR
#: Where the loader says what a workspace's overlay replaced (INFO; the command line prints it).
log = logging.getLogger("pstopt.catalog")


def _kind(kind: str) -> str:
    """Accept ``loss-models`` for ``loss_models``."""
    return kind.replace("-", "_")


def resolve(name_or_path: str | Path, known: dict[str, Path], what: str, suffix: str) -> Path:
    """The file meant by a bundled or catalogue name (a key of ``known``) or by a path.

    A :class:`Path`, a string ending in ``suffix``, with a folder part, or naming an existing
    file is a path; anything else a name. Raises :class:`InputError`
    ``NAME: no WHAT of that name or path; known: a, b (did you mean a?)`` or ``PATH: file not
    found``.
    """
    text = str(name_or_path)
    candidate = Path(name_or_path)
    is_path = (
        isinstance(name_or_path, Path)
        or text.endswith(suffix)
        or len(candidate.parts) > 1
        or candidate.is_file()
    )
    if not is_path and text in known:
        return known[text]
    if is_path:
        if candidate.is_file():
            return candidate
        raise InputError(Problem(text, None, None, "file not found"))
    message = f"no {what} of that name or path; known: {', '.join(sorted(known)) or 'none'}"
    close = difflib.get_close_matches(text, known, n=3)
    if close:
        message += f"; did you mean {' or '.join(close)}?"
    raise InputError(Problem(text, None, None, message))


def _vehicle(data: dict) -> Vehicle:
    data = dict(data)
    return Vehicle(
        efficiency=SizingEfficiencies(**data.pop("efficiency")),
        scenarios=Scenarios(**data.pop("scenarios")),
        inertias=DrivelineInertias(**data.pop("inertias")),
        **data,
    )


def _design(data: dict) -> Design:
    if "torque_converter" in data:
        return _tc_design(data)
    return Design(**data)


def _tc_design(data: dict) -> Design:
    """A torque-converter / powershift design: no hydraulic units, no fixed engine speed."""
    return Design(unit1="", unit2="", engine_speed_rpm=float("nan"), **data)


def _torque_converter(data: dict) -> TorqueConverter:
    data = dict(data)
    table = data.pop("characteristics_table")
    data.pop("characteristics")
    lockup = data.pop("lockup", None) or {}
    return TorqueConverter(
        speed_ratio=tuple(table["speed_ratio"].tolist()),
        torque_ratio=tuple(table["torque_ratio"].tolist()),
        input_torque_nm=tuple(table["input_torque_nm"].tolist()),
        lockup_speed_ratio=lockup.get("speed_ratio"),
        lockup_efficiency=lockup.get("efficiency", 1.0),
        lockup_min_gear=lockup.get("min_gear", 1),
        **data,
    )


def _fuel_map(table: pd.DataFrame, file: str) -> FuelMap:
    """A validated fuel-map table (a full grid) as a :class:`FuelMap`; BSFC [g/kWh] becomes the
    fuel rate [g/h] = BSFC x brake power [kW]."""
    given = "bsfc_g_per_kwh" if "bsfc_g_per_kwh" in table else "fuel_g_per_h"
    grid = table.pivot(index="speed_rpm", columns="torque_nm", values=given).sort_index(axis=0)
    grid = grid.sort_index(axis=1)
    speed, torque, values = (
        grid.index.to_numpy(float),
        grid.columns.to_numpy(float),
        grid.to_numpy(float),
    )
    if given == "bsfc_g_per_kwh":
        values = values * (speed[:, None] * RPM_TO_RADPS) * torque[None, :] / KW_TO_W
    return FuelMap(
        speed_rpm=tuple(speed.tolist()),
        torque_nm=tuple(torque.tolist()),
        fuel_g_per_h=tuple(tuple(row) for row in values.tolist()),
        given=given,
        file=file,
    )


def _engine(data: dict) -> Engine:
    data = dict(data)
    curve = data.pop("full_load_curve")
    if data.get("fuel_map") is not None:
        data["fuel_map"] = _fuel_map(data["fuel_map"], data.pop("fuel_map_file", ""))
    return Engine(
        curve_speed_rpm=tuple(curve["speed_rpm"]), curve_torque_nm=tuple(curve["torque_nm"]), **data
    )


def _loss_model(data: dict) -> LossModelSpec:
    data = dict(data)
    name, form, source = data.pop("name"), data.pop("form"), data.pop("source", "")
    data.pop("description", None)
    return LossModelSpec(name=name, form=form, params=data, source=source)


def _cycle(table: pd.DataFrame) -> pd.DataFrame:
    """A validated cycle table; ``gear`` int where the file has it (without it the vehicle's
    shift rule gives the gears, :func:`pstopt.simulate.cycles.sample_gears`)."""
    cycle = table.reset_index(drop=True)
    if "gear" in cycle:
        cycle["gear"] = cycle["gear"].astype(int)
    return cycle


def _segments(data: dict) -> pd.DataFrame:
    from pstopt.catalog.segments import cycle_table

    return cycle_table(data)


def _dynamic(data: dict) -> DynamicParams:
    """From the validated keys of a parameter file (``catalog/data/dynamic/*.toml``, units as
    in its key names: l, bar, km/h), converted to SI. (Its inertias are hardware: the vehicle
    file's, :class:`~pstopt.domain.DrivelineInertias`.)"""
    e, c, s = data["engine_controller"], data["circuit"], data["speed_controller"]
    b, num, lim = data["brakes"], data["numerics"], data["limits"]
    return DynamicParams(
        name=data["name"],
        curve_is_brake=data["engine"]["full_load_curve"] == "brake",
        engine_kp=e["kp_per_radps"],
        engine_ki=e["ki_per_rad"],
        engine_kd=e["kd_s_per_rad"],
        engine_derivative_filter_s=e["derivative_filter_s"],
        throttle_time_constant_s=e["throttle_time_constant_s"],
        engine_anti_windup_s=e["anti_windup_time_s"],
        speed_kp=s["kp"],
        speed_ki=s["ki_per_s"],
        speed_lead_s=s["lead_s"],
        unit1_time_constant_s=s["unit1_time_constant_s"],
        unit2_time_constant_s=s["unit2_time_constant_s"],
        max_unit2_pumping=s["max_unit2_pumping"],
        anti_stall_start=s["anti_stall_droop_start"],
        anti_stall_full=s["anti_stall_droop_full"],
        anti_stall_floor=s["anti_stall_floor"],
        shift_time_s=data["gearbox"]["shift_time_s"],
        brake_hold_fraction=b["hold_fraction_of_weight"],
        brake_max_fraction=b["max_fraction_of_weight"],
        brake_feedback_per_s=b["feedback_per_s"],
        brake_deadband_mps=b["deadband_kmh"] * KMH_TO_MPS,
        standstill_speed_mps=b["standstill_speed_kmh"] * KMH_TO_MPS,
        engine_overspeed_start=b["engine_overspeed_start"],
        engine_overspeed_full=b["engine_overspeed_full"],
        volume_a_m3=c["line_volume_a_l"] * L_TO_M3,
        volume_b_m3=c["line_volume_b_l"] * L_TO_M3,
        bulk_modulus_pa=c["bulk_modulus_pa"],
        relief_pressure_pa=c["relief_pressure_bar"] * BAR_TO_PA,
        relief_coefficient=c["relief_flow_coefficient"],
        charge_pressure_pa=c["charge_pressure_bar"] * BAR_TO_PA,
        charge_coefficient=c["charge_flow_coefficient"],
        time_step_s=num["time_step_s"],
        friction_sign_speed_radps=num["friction_sign_speed_radps"],
        relief_max_time_s=lim["relief_max_time_s"],
        tracking_error_mps=lim["tracking_error_kmh"] * KMH_TO_MPS,
        tracking_time_s=lim["tracking_time_s"],
        engine_droop=lim["engine_droop"],
        overload_time_s=lim["overload_time_s"],
        source=data.get("source", ""),
    )


_BUILD = {
    "architectures": lambda data: data,
    "vehicles": _vehicle,
    "designs": _design,
    "engines": _engine,
    "loss_models": _loss_model,
    "cycles": _cycle,
    "segments": _segments,
    "dynamic": _dynamic,
    "torque_converters": _torque_converter,
}


@dataclass
class Catalog:
    """A loaded catalogue folder. ``units`` is indexed by unit id, columns as in ``units.csv``.

    ``items`` holds the validated data of every bundled item by kind and name (filled by
    :func:`load_catalog`); items not in it are read and validated on request. ``overlay`` is
    a workspace's catalogue folder over ``root`` (None: ``root`` alone); ``origins`` gives each
    item's file by kind and name (a unit's as ``(file, line)``).
    """

    root: Path
    units: pd.DataFrame
    planetary_rules: dict = field(default_factory=dict)
    #: Engine-speed control settings (``control.toml``; {}: the embedded catalogue's).
    control_settings: dict = field(default_factory=dict)
    items: dict[str, dict[str, ItemData]] = field(default_factory=dict, repr=False)
    overlay: Path | None = None
    origins: dict[str, dict[str, Origin]] = field(default_factory=dict, repr=False)
    #: What the overlay replaced, one line each.
    notices: list[str] = field(default_factory=list, repr=False)

    def paths(self, kind: str) -> dict[str, Path]:
        """The item files of a kind by name: the folder's, with the overlay's added or
        replacing them by name."""
        return catalog_paths(self.root, self.overlay)[0][_kind(kind)]

    def origin(self, kind: str, name: str) -> tuple[str, str]:
        """Where an item comes from: (``shipped`` or ``user``, its file; a unit's
        ``file:line``)."""
        found: Origin | None = self.origins.get(_kind(kind), {}).get(name)
        if found is None:
            found = self.paths(kind).get(name)
        if found is None:
            raise ValueError(f"no {kind} {name!r} in the catalogue")
        path, line = found if isinstance(found, tuple) else (found, None)
        shipped = Path(path).resolve().is_relative_to(DEFAULT_CATALOG_DIR)
        return ("shipped" if shipped else "user"), f"{path}" + (f":{line}" if line else "")

    # --- named resources -------------------------------------------------------------------
    def names(self, kind: str) -> list[str]:
        """Names of the bundled items of a kind: units, vehicles, designs, engines, cycles,
        segments, loss_models (or loss-models), dynamic."""
        kind = _kind(kind)
        if kind == "units":
            return list(self.units.index)
        if kind not in SUFFIX:
            raise ValueError(f"unknown kind {kind!r}; kinds: units, {', '.join(ITEM_KINDS)}")
        return sorted(self.paths(kind))

    def references(self) -> dict[str, set[str]]:
        """The names other files may refer to, by kind."""
        return {
            "units": set(self.units.index),
            **{kind: set(self.names(kind)) for kind in ITEM_KINDS},
        }

    def _item(self, kind: str, name_or_path: str | Path):
        data = self.items.get(kind, {}).get(name_or_path) if isinstance(name_or_path, str) else None
        if data is None:
            known = self.paths(kind)
            path = resolve(name_or_path, known, SINGULAR[kind], SUFFIX[kind])
            stem = (
                path.name[: -len(SUFFIX[kind])] if path.name.endswith(SUFFIX[kind]) else path.stem
            )
            bundled = known.get(stem) is not None and known[stem].resolve() == path.resolve()
            data, problems = read_item(kind, path, self.references(), stem if bundled else None)
            if kind == "designs" and data is not None:
                problems += design_ratio_problems(
                    str(path), path.read_text(), data, self._architecture_data()
                )
            if problems or data is None:  # data is None only with problems
                raise InputError(problems)
            if isinstance(data, dict):  # a TOML item (a cycle is a table: no name)
                data.setdefault("name", stem)
        return _BUILD[kind](data)

    def _architecture_data(self) -> dict[str, ItemData]:
        """The validated data of every bundled architecture, by name."""
        if "architectures" not in self.items:
            self.items["architectures"] = {}
            for name, path in self.paths("architectures").items():
                self.items["architectures"][name] = self._architecture_file(path, name)
        return self.items["architectures"]

    def _architecture_file(self, path: Path, name: str | None = None) -> TomlData:
        """An architecture file's validated data, ``name`` (or the file's stem) set."""
        data, problems = read_item("architectures", path, self.references(), name)
        if problems or not isinstance(data, dict):  # data is a dict when there are none
            raise InputError(problems)
        data.setdefault("name", name or path.stem)
        return data

    def architecture(self, name_or_path: str | Path) -> Architecture:
        """A transmission architecture (``architectures/NAME.toml``); a multi-mode one with the
        layout of each gearbox range."""
        data: TomlData | None = (
            self.items.get("architectures", {}).get(name_or_path)
            if isinstance(name_or_path, str)
            else None
        )
        if data is None:
            known = self.paths("architectures")
            data = self._architecture_file(resolve(name_or_path, known, "architecture", ".toml"))
        modes = data.get("modes")
        names: tuple[str, ...]
        layouts: tuple[Layout, ...]
        if data["family"] == "torque-converter":  # no hydraulic units: no layout
            names, layouts = (), ()
        elif modes:
            names = tuple(modes[str(g)] for g in range(1, len(modes) + 1))
            layouts = tuple(self.architecture(n).layouts[0] for n in names)
        else:
            names, layouts = (), (layout_of(data),)
        return Architecture(
            name=data["name"],
            family=data["family"],
            layouts=layouts,
            modes=names,
            description=data.get("description", ""),
            source=data.get("source", ""),
        )

    def vehicle(self, name_or_path: str | Path) -> Vehicle:
        return self._item("vehicles", name_or_path)

    def design(self, name_or_path: str | Path) -> Design:
        return self._item("designs", name_or_path)

    def engine(self, name_or_path: str | Path) -> Engine:
        return self._item("engines", name_or_path)

    def torque_converter(self, name_or_path: str | Path) -> TorqueConverter:
        return self._item("torque_converters", name_or_path)

    def loss_model(self, name_or_path: str | Path) -> LossModelSpec:
        return self._item("loss_models", name_or_path)

    def cycle(self, name_or_path: str | Path) -> pd.DataFrame:
        """A drive cycle: columns as in the file (see ``CycleTable``), float, ``gear`` int
        (``gear`` and ``work_power_kw`` may be absent)."""
        return self._item("cycles", name_or_path)

    def segments(self, name_or_path: str | Path) -> pd.DataFrame:
        """A cycle's segments file (``cycles/NAME.segments.toml``) sampled at its ``dt_s``:
        the cycle table it describes, as :meth:`cycle` returns one."""
        return self._item("segments", name_or_path)

    def dynamic(self, name_or_path: str | Path = "default") -> DynamicParams:
        """A parameter set of the dynamic model (``dynamic/NAME.toml``), SI units."""
        return self._item("dynamic", name_or_path)


def load_catalog(root: str | Path | None = None) -> Catalog:
    """Load and validate a catalogue folder; the embedded default when ``root`` is None; a
    workspace (a folder with ``pstopt.toml``, :mod:`pstopt.catalog.workspace`) as its
    catalogue overlay over the embedded one.

    Raises :class:`InputError` with every problem found in the folder (and the overlay).
    """
    folder, overlay = catalog_folders(root)
    contents = read_catalog(folder, overlay)
    if contents.problems:
        raise InputError(contents.problems)
    for kind, items in contents.items.items():
        for name, data in items.items():
            if kind != "cycles":
                data.setdefault("name", name)
    for notice in contents.notices:
        log.info(notice)
    if contents.units is None:  # read_catalog reports why
        raise InputError(contents.problems)
    units = contents.units.set_index("id", drop=False)
    return Catalog(
        root=contents.root,
        units=units,
        planetary_rules=contents.planetary,
        control_settings=contents.control,
        items=contents.items,
        overlay=contents.overlay,
        origins=contents.origins,
        notices=contents.notices,
    )
