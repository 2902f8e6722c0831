"""What a valid catalogue file looks like: a pandera model per CSV table, a key spec per TOML kind.

Rules only; reading files and reporting problems is :mod:`pstopt.catalog.validate`. Descriptions
give units in square brackets. Conventions used by the validator:

* a CSV column whose ``Field(metadata={"references": KIND})`` names a kind must hold a name of
  that kind (``units``, ``engines``, ``vehicles``, ``loss_models``); so must a TOML :class:`Key`
  with ``ref=KIND``;
* a ``dataframe_check`` is written ``error="COLUMN: what is wrong"`` so that its failures are
  reported against that column;
* checks see missing values as passing (missing values are reported once, as such).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Iterator, Optional

import pandas as pd
import pandera.pandas as pa
from pandera.typing import Series

# Plausibility bound for drive-cycle speeds; negative speeds are reserved for reversing. [km/h]
MAX_CYCLE_SPEED_KMH = 60.0


def _ordered(df: pd.DataFrame, low: str, high: str) -> pd.Series | bool:
    """Rows where ``low <= high`` or either is missing (True when a column is absent)."""
    if low not in df or high not in df:
        return True
    return df[low].isna() | df[high].isna() | (df[low] <= df[high])


def _strictly_increasing(series: pd.Series) -> pd.Series:
    step = series.diff()
    return step.isna() | (step > 0)


# --- CSV tables ------------------------------------------------------------------------------

class UnitsTable(pa.DataFrameModel):
    """units.csv: the hydraulic units (axial piston pumps/motors) a design can use, one per row."""

    id: Series[str] = pa.Field(unique=True, description="unit id used by designs, e.g. S90-075")
    family: Series[str] = pa.Field(description="product family")
    displacement_cc: Series[float] = pa.Field(gt=0, description="maximum displacement [cc/rev]")
    max_speed_rpm: Series[float] = pa.Field(gt=0, description="maximum shaft speed [rpm]")
    rated_speed_rpm: Series[float] = pa.Field(gt=0, description="rated shaft speed [rpm]")
    max_pressure_bar: Series[float] = pa.Field(gt=0, description="maximum working pressure [bar]")
    torque_nm_per_bar: Series[float] = pa.Field(
        gt=0, description="ideal torque per pressure difference at full displacement [N m/bar]")
    inertia_kgm2: Series[float] = pa.Field(
        gt=0, description="mass moment of inertia of the rotating group [kg m^2]")
    mass_kg: Series[float] = pa.Field(gt=0, description="unit mass [kg]")
    cost: Series[float] = pa.Field(gt=0, description="relative cost between units, not money [-]")
    loss_model: Series[str] = pa.Field(
        metadata={"references": "loss_models"}, description="name of a loss_models/*.toml file")
    source: Series[str] = pa.Field(description="where the figures come from, and which are assumed")

    class Config:
        name = "units.csv"
        strict = True

    @pa.dataframe_check(error="rated_speed_rpm: must be <= max_speed_rpm")
    def rated_not_above_max(cls, df: pd.DataFrame) -> pd.Series | bool:
        return _ordered(df, "rated_speed_rpm", "max_speed_rpm")


class EngineCurveTable(pa.DataFrameModel):
    """An engine's full-load curve (the CSV named by ``full_load_curve``), one point per row."""

    speed_rpm: Series[float] = pa.Field(gt=0, description="engine speed, strictly increasing [rpm]")
    torque_nm: Series[float] = pa.Field(ge=0, description="full-load torque [N m]")
    source: Optional[Series[str]] = pa.Field(nullable=True, description="where the point is from")

    class Config:
        name = "engine full-load curve"
        strict = True

    @pa.check("speed_rpm", error="must increase strictly")
    def speed_increasing(cls, series: pd.Series) -> pd.Series:
        return _strictly_increasing(series)


class PolynomialLossTable(pa.DataFrameModel):
    """Terms of the paper's Eq. (19) loss polynomial (the CSV named by ``coefficients``):
    T_s = sum torque_loss n^i dp^j x^k, Q_s = sum flow_loss n^i dp^j x^k."""

    i: Series[float] = pa.Field(ge=0, description="power of the speed n [rpm]")
    j: Series[float] = pa.Field(ge=0, description="power of the differential pressure dp [bar]")
    k: Series[float] = pa.Field(ge=0, description="power of the displacement fraction x [-]")
    torque_loss: Series[float] = pa.Field(description="coefficient of the torque loss [N m]")
    flow_loss: Series[float] = pa.Field(description="coefficient of the flow loss [L/min]")

    class Config:
        name = "loss polynomial"
        strict = True

    @pa.check("i", "j", "k", error="must be a whole number")
    def whole(cls, series: pd.Series) -> pd.Series:
        return series == series.round()


class CycleTable(pa.DataFrameModel):
    """A drive cycle (cycles/*.csv): target vehicle speed and load over time, a sample per row."""

    time_s: Series[float] = pa.Field(description="time, 0 first, strictly increasing [s]")
    speed_kmh: Series[float] = pa.Field(
        in_range={"min_value": -MAX_CYCLE_SPEED_KMH, "max_value": MAX_CYCLE_SPEED_KMH},
        description="target vehicle speed; negative is reserved for reversing [km/h]")
    gear: Series[float] = pa.Field(ge=1, description="gearbox stage, 1 = low, whole number [-]")
    rolling_resistance: Series[float] = pa.Field(
        in_range={"min_value": 0, "max_value": 1}, description="rolling resistance coefficient [-]")
    slope: Series[float] = pa.Field(
        in_range={"min_value": -1, "max_value": 1}, description="slope as rise/run, uphill > 0 [-]")
    pull_n: Series[float] = pa.Field(ge=0, description="drawbar pull, force against travel [N]")
    cargo_kg: Series[float] = pa.Field(ge=0, description="payload carried [kg]")

    class Config:
        name = "drive cycle"
        strict = True

    @pa.check("time_s", error="must increase strictly")
    def time_increasing(cls, series: pd.Series) -> pd.Series:
        return _strictly_increasing(series)

    @pa.check("gear", error="must be a whole number")
    def gear_whole(cls, series: pd.Series) -> pd.Series:
        return series == series.round()

    @pa.dataframe_check(error="time_s: must start at 0")
    def time_starts_at_zero(cls, df: pd.DataFrame) -> pd.Series | bool:
        if "time_s" not in df or df.empty:
            return True
        ok = pd.Series(True, index=df.index)
        first = df["time_s"].iloc[0]
        ok.iloc[0] = bool(pd.isna(first) or first == 0)
        return ok


# --- TOML files ------------------------------------------------------------------------------

ValueCheck = Callable[[object], Optional[str]]  # returns what is wrong, or None


def positive(value) -> str | None:
    return None if value > 0 else "must be > 0"


def non_negative(value) -> str | None:
    return None if value >= 0 else "must be >= 0"


def fraction(value) -> str | None:
    """An efficiency: in (0, 1]."""
    return None if 0 < value <= 1 else "must be in (0, 1]"


def unit_interval(value) -> str | None:
    return None if 0 <= value <= 1 else "must be in [0, 1]"


def one_of(*choices: str) -> ValueCheck:
    def check(value) -> str | None:
        return None if value in choices else f"must be one of {', '.join(choices)}"
    return check


def each(check: ValueCheck) -> ValueCheck:
    """Apply ``check`` to every item of a list."""
    def check_items(values) -> str | None:
        for value in values:
            if (message := check(value)) is not None:
                return f"every item {message}"
        return None
    return check_items


def non_empty(values) -> str | None:
    return None if len(values) > 0 else "must not be empty"


def non_increasing(values) -> str | None:
    ok = all(a >= b for a, b in zip(values, values[1:]))
    return None if ok else "must not increase (low gear, i.e. the largest ratio, first)"


@dataclass(frozen=True)
class Key:
    """One key of a TOML file.

    ``type`` is one of ``number`` (int or float, read as float), ``integer``, ``string``,
    ``numbers`` / ``integers`` (lists), ``table`` (checked against ``keys``) or ``any table``.
    """

    type: str
    description: str
    required: bool = True
    checks: tuple[ValueCheck, ...] = ()
    keys: dict[str, Key] | None = None
    ref: str | None = None  # the value must name an item of this kind


# (key, what is wrong, found) for rules that relate several keys of one file
Rule = Callable[[dict], Iterator[tuple[str, str, object]]]


@dataclass(frozen=True)
class TomlSpec:
    """The keys of one kind of TOML file and the rules between them."""

    keys: dict[str, Key]
    rules: tuple[Rule, ...] = field(default=())


def _get(data: dict, path: str):
    for part in path.split("."):
        if not isinstance(data, dict) or part not in data:
            return None
        data = data[part]
    return data


def not_above(low: str, high: str) -> Rule:
    """Rule: ``low <= high`` (both dotted key paths); reported at ``low``."""
    def rule(data: dict) -> Iterator[tuple[str, str, object]]:
        a, b = _get(data, low), _get(data, high)
        if a is not None and b is not None and a > b:
            yield low, f"must be <= {high} ({b:g})", a
    return rule


def below(low: str, high: str) -> Rule:
    """Rule: ``low < high``; reported at ``low``."""
    def rule(data: dict) -> Iterator[tuple[str, str, object]]:
        a, b = _get(data, low), _get(data, high)
        if a is not None and b is not None and a >= b:
            yield low, f"must be < {high} ({b:g})", a
    return rule


NAME = Key("string", "name, as the file name inside a catalogue (default: the file name)",
           required=False)
DESCRIPTION = Key("string", "one-line description", required=False)
SOURCE = Key("string", "where the figures come from, and which are assumed", required=False)


def _number(description: str, *checks: ValueCheck, required: bool = True) -> Key:
    return Key("number", description, required=required, checks=checks)


EFFICIENCY_KEYS = {
    name: _number(f"{what} efficiency assumed for sizing [-]", fraction)
    for name, what in [
        ("unit1_torque", "unit 1 hydro-mechanical"), ("unit1_volumetric", "unit 1 volumetric"),
        ("unit2_torque", "unit 2 hydro-mechanical"), ("unit2_volumetric", "unit 2 volumetric"),
        ("gearbox", "gearbox"), ("axle", "axle"), ("planetary", "planetary gear set"),
        ("split_gear_1", "split gear 1"), ("split_gear_2", "split gear 2"),
    ]
}

VEHICLE = TomlSpec(
    keys={
        "name": NAME,
        "description": DESCRIPTION,
        "source": SOURCE,
        "mass_kg": _number("vehicle mass without payload [kg]", positive),
        "max_cargo_kg": _number("maximum payload [kg]", non_negative),
        "rolling_radius_m": _number("tyre rolling radius [m]", positive),
        "rolling_resistance_soil": _number("rolling resistance on soil [-]", unit_interval),
        "rolling_resistance_asphalt": _number("rolling resistance on asphalt [-]", unit_interval),
        "max_speed_kmh": _number("maximum vehicle speed [km/h]", positive),
        "shift_speed_kmh": _number("speed of the shift between gearbox stages [km/h]", positive),
        "max_slope": _number("steepest slope to climb, rise/run [-]", unit_interval),
        "max_pull_n": _number("maximum drawbar pull [N]", non_negative),
        "axle_ratio": _number("axle (final drive) ratio [-]", positive),
        "rated_power_kw": _number("engine rated power [kW]", positive),
        "rated_speed_rpm": _number("engine rated speed [rpm]", positive),
        "max_dp_bar": _number("maximum pressure difference used for sizing [bar]", positive),
        "gravity_mps2": _number("gravitational acceleration [m/s^2]", positive, required=False),
        "efficiency": Key("table", "efficiencies assumed for sizing [-]", keys=EFFICIENCY_KEYS),
        "scenarios": Key("table", "load scenarios (paper Table 2)", keys={
            "accel_time_max_speed_s": _number("I: time from 0 to max_speed_kmh [s]", positive),
            "low_speed_kmh": _number("II and III: target speed [km/h]", positive),
            "low_speed_accel_time_s": _number("II, III: time from 0 to low_speed_kmh [s]",
                                              positive),
        }),
    },
    rules=(not_above("shift_speed_kmh", "max_speed_kmh"),
           not_above("scenarios.low_speed_kmh", "max_speed_kmh")),
)

PST_KEYS = ("planetary_ratio", "split_ratio_1", "split_ratio_2")


def _pst_keys(data: dict) -> Iterator[tuple[str, str, object]]:
    """Rule: a PST design has the planetary and split ratios; an HST design has none of them."""
    architecture = data.get("architecture")
    for key in PST_KEYS:
        if architecture == "pst" and key not in data:
            yield key, "missing required key for a pst design", None
        elif architecture == "hst" and key in data:
            yield key, "only allowed for a pst design", data[key]


DESIGN = TomlSpec(
    keys={
        "name": NAME,
        "description": DESCRIPTION,
        "source": SOURCE,
        "architecture": Key("string", "hst or pst", checks=(one_of("hst", "pst"),)),
        "vehicle": Key("string", "the vehicle the design is for", required=False, ref="vehicles"),
        "unit1": Key("string", "id of hydraulic unit 1 (units.csv)", ref="units"),
        "unit2": Key("string", "id of hydraulic unit 2 (units.csv)", ref="units"),
        "gearbox_ratios": Key("numbers", "gearbox ratios, low gear (largest ratio) first [-]",
                              checks=(non_empty, each(positive), non_increasing)),
        "axle_ratio": _number("axle (final drive) ratio [-]", positive),
        "planetary_ratio": _number("pst: i_o of the Willis form, Eq. (6) [-]", positive,
                                   required=False),
        "split_ratio_1": _number("pst: i1 = |n_R/n_1|, Eq. (10) [-]", positive, required=False),
        "split_ratio_2": _number("pst: i2 = |n_2/n_S|, Eq. (8) [-]", positive, required=False),
        "engine": Key("string", "name of the engine (engines/*.toml)", ref="engines"),
        "engine_speed_rpm": _number("engine operating speed [rpm]", positive),
        "extra": Key("any table", "free-form data, kept in Design.extra", required=False),
    },
    rules=(_pst_keys,),
)

ENGINE = TomlSpec(
    keys={
        "name": NAME,
        "description": DESCRIPTION,
        "source": SOURCE,
        "full_load_curve": Key("string", "CSV file of the full-load curve, relative to this file"),
        "rated_power_kw": _number("rated power [kW]", positive),
        "rated_speed_rpm": _number("rated speed [rpm]", positive),
        "low_idle_rpm": _number("low idle speed [rpm]", positive),
        "high_idle_rpm": _number("high idle (governor cut-off) speed [rpm]", positive),
        "inertia_kgm2": _number("engine and flywheel mass moment of inertia [kg m^2]", positive),
        "friction_torque_per_rpm": _number("k_f of Eq. (14) [N m/rpm]", non_negative),
        "willans_efficiency": _number("indicated efficiency of the Willans line [-]", fraction),
        "fuel_lhv_mj_per_kg": _number("fuel lower heating value [MJ/kg]", positive),
    },
    rules=(below("low_idle_rpm", "rated_speed_rpm"), not_above("rated_speed_rpm", "high_idle_rpm")),
)

LOSS_MODEL = TomlSpec(keys={
    "name": NAME,
    "source": SOURCE,
    "description": DESCRIPTION,
    "form": Key("string", "the equations the parameters are for",
                checks=(one_of("wilson", "polynomial"),)),
})

# Parameters per loss-model form.
LOSS_MODEL_PARAMS: dict[str, dict[str, Key] | None] = {
    "wilson": {
        "Cs": _number("laminar leakage coefficient [-]", non_negative),
        "Cv": _number("viscous friction coefficient [-]", non_negative),
        "Cf": _number("Coulomb friction coefficient [-]", non_negative),
        "Ch": _number("hydrodynamic loss coefficient [-]", non_negative),
        "viscosity_pas": _number("oil dynamic viscosity [Pa s]", positive),
        "bulk_modulus_pa": _number("oil bulk modulus [Pa]", positive),
        "density_kgm3": _number("oil density [kg/m^3]", positive),
    },
    "polynomial": {  # the paper's Eq. (19); see pstopt.simulate.polynomial
        "coefficients": Key("string", "CSV of the terms i, j, k, torque_loss, flow_loss (n [rpm], "
                                      "dp [bar], x [-] -> [N m], [L/min]), relative to this file"),
        "reference_displacement_cc": _number("displacement the coefficients were fitted for; "
                                             "losses scale in proportion [cc/rev]", positive),
        "degree": Key("integer", "total degree i + j + k of the polynomial [-]", checks=(positive,)),
    },
}

PLANETARY = TomlSpec(
    keys={
        "source": SOURCE,
        "description": DESCRIPTION,
        "min_teeth": Key("integer", "fewest teeth of any gear [teeth]", checks=(positive,)),
        "max_ring_teeth": Key("integer", "most teeth of the ring gear [teeth]", checks=(positive,)),
        "planet_counts": Key("integers", "numbers of planets considered [-]",
                             checks=(non_empty, each(positive))),
        "min_ratio": _number("smallest ring/sun teeth ratio z_R/z_S [-]", positive),
        "max_ratio": _number("largest ring/sun teeth ratio z_R/z_S [-]", positive),
        "tip_clearance_teeth": Key("integer", "clearance between adjacent planets [teeth]",
                                   checks=(non_negative,)),
        "ratio_tolerance": _number("relative error of i_o accepted as buildable [-]", positive),
    },
    rules=(below("min_ratio", "max_ratio"), below("min_teeth", "max_ring_teeth")),
)

TOML_SPECS = {"vehicles": VEHICLE, "designs": DESIGN, "engines": ENGINE, "loss_models": LOSS_MODEL,
              "planetary": PLANETARY}


def is_finite_number(value) -> bool:
    """An int or float (TOML's booleans are not numbers), not inf or nan."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def is_integer(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)
