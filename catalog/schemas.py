"""What a valid catalogue file looks like: a pandera model per CSV table, a key spec per TOML kind.

Rules only; reading files and reporting problems is :mod:`pstopt.catalog.validate`. Descriptions
give units in square brackets. Conventions used by the validator:

* a CSV column whose ``Field(metadata={"references": KIND})`` names a kind must hold a name of
  that kind (``units``, ``engines``, ``vehicles``, ``loss_models``); so must a TOML :class:`Key`
  with ``ref=KIND``;
* a ``dataframe_check`` is written ``error="COLUMN: what is wrong"`` so that its failures are
  reported against that column;
* checks see missing values as passing (missing values are reported once, as such);
* a TOML value check returns what is wrong (or None), or ``(what is wrong, found)`` to name the
  offending item of a list.

The same :class:`Key`/:class:`TomlSpec` framework checks every TOML kind: the catalogue's (here,
in :data:`TOML_SPECS`) and the study files' (``pstopt.studies.study.STUDY``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from collections.abc import Callable, Iterator

import pandas as pd
import pandera.pandas as pa
from pandera.typing import Series

# Plausibility bound for drive-cycle speeds; negative speeds are reserved for reversing. [km/h]
MAX_CYCLE_SPEED_KMH = 60.0
# Most samples of a cycle sampled from a segments file (end_s / dt_s). [-]
MAX_CYCLE_SAMPLES = 1_000_000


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
        gt=0, description="ideal torque per pressure difference at full displacement [N m/bar]"
    )
    inertia_kgm2: Series[float] = pa.Field(
        gt=0, description="mass moment of inertia of the rotating group [kg m^2]"
    )
    mass_kg: Series[float] = pa.Field(gt=0, description="unit mass [kg]")
    cost: Series[float] = pa.Field(gt=0, description="relative cost between units, not money [-]")
    loss_model: Series[str] = pa.Field(
        metadata={"references": "loss_models"}, description="name of a loss_models/*.toml file"
    )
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
    source: Series[str] | None = pa.Field(nullable=True, description="where the point is from")

    class Config:
        name = "engine full-load curve"
        strict = True

    @pa.check("speed_rpm", error="must increase strictly")
    def speed_increasing(cls, series: pd.Series) -> pd.Series:
        return _strictly_increasing(series)


class MeasuredLossTable(pa.DataFrameModel):
    """Measured losses of a hydraulic unit (the CSV ``pstopt catalog fit-loss`` fits Eq. (19) to),
    one operating point per row."""

    speed_rpm: Series[float] = pa.Field(description="shaft speed (its magnitude is used) [rpm]")
    dp_bar: Series[float] = pa.Field(description="pressure difference (magnitude used) [bar]")
    beta: Series[float] = pa.Field(
        in_range={"min_value": -1, "max_value": 1},
        description="displacement fraction, pump > 0 [-]",
    )
    torque_loss_nm: Series[float] = pa.Field(description="torque loss T_s [N m]")
    flow_loss_lpm: Series[float] = pa.Field(description="flow loss Q_s [L/min]")

    class Config:
        name = "loss measurements"
        strict = "filter"  # other columns (a test rig's own) are allowed and ignored


#: The columns of a fuel map that can carry its fuel figures; a map has exactly one.
FUEL_MAP_VALUES = ("bsfc_g_per_kwh", "fuel_g_per_h")


class FuelMapTable(pa.DataFrameModel):
    """An engine's fuel map (the CSV named by ``fuel_map``): one grid point per row, every
    (speed, torque) pair of a full rectangular grid once, with either the brake-specific fuel
    consumption or the fuel rate. (The grid itself is checked by the validator.)"""

    speed_rpm: Series[float] = pa.Field(gt=0, description="engine speed [rpm]")
    torque_nm: Series[float] = pa.Field(ge=0, description="brake torque [N m]")
    bsfc_g_per_kwh: Series[float] | None = pa.Field(
        gt=0, description="brake-specific fuel consumption [g/kWh] (torque must be > 0)"
    )
    fuel_g_per_h: Series[float] | None = pa.Field(ge=0, description="fuel rate [g/h]")
    source: Series[str] | None = pa.Field(nullable=True, description="where the point is from")

    class Config:
        name = "engine fuel map"
        strict = True

    @pa.dataframe_check(error="torque_nm: must be > 0 where the map gives BSFC (zero power)")
    def bsfc_needs_power(cls, df: pd.DataFrame) -> pd.Series | bool:
        if "bsfc_g_per_kwh" not in df or "torque_nm" not in df:
            return True
        return df["torque_nm"].isna() | (df["torque_nm"] > 0)


class TorqueConverterTable(pa.DataFrameModel):
    """A torque converter's characteristics (the CSV named by ``characteristics``), VDI 2153 form:
    one speed ratio per row. (That the drive part can be inverted is checked by the validator.)"""

    speed_ratio: Series[float] = pa.Field(
        ge=0, description="nu = turbine / pump speed, 0 first, strictly increasing [-]"
    )
    torque_ratio: Series[float] = pa.Field(gt=0, description="mu = turbine / pump torque [-]")
    input_torque_nm: Series[float] = pa.Field(
        description="pump torque at the reference speed (VECTO's MP1000); < 0: overrun [N m]"
    )

    class Config:
        name = "torque converter characteristics"
        strict = True

    @pa.check("speed_ratio", error="must increase strictly")
    def speed_ratio_increasing(cls, series: pd.Series) -> pd.Series:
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

    @pa.dataframe_check(error="i: the term (i, j, k) appears more than once")
    def terms_unique(cls, df: pd.DataFrame) -> pd.Series | bool:
        if not {"i", "j", "k"} <= set(df):
            return True
        return ~df.duplicated(["i", "j", "k"])


class CycleTable(pa.DataFrameModel):
    """A drive cycle (cycles/*.csv): target vehicle speed and load over time, a sample per row."""

    time_s: Series[float] = pa.Field(description="time, 0 first, strictly increasing [s]")
    speed_kmh: Series[float] = pa.Field(
        in_range={"min_value": -MAX_CYCLE_SPEED_KMH, "max_value": MAX_CYCLE_SPEED_KMH},
        description="target vehicle speed; negative is reserved for reversing [km/h]",
    )
    gear: Series[float] | None = pa.Field(
        ge=1,
        description="gearbox stage, 1 = low, whole number; without the column the "
        "vehicle's shift rule gives it [-]",
    )
    rolling_resistance: Series[float] = pa.Field(
        in_range={"min_value": 0, "max_value": 1}, description="rolling resistance coefficient [-]"
    )
    slope: Series[float] = pa.Field(
        in_range={"min_value": -1, "max_value": 1}, description="slope as rise/run, uphill > 0 [-]"
    )
    pull_n: Series[float] = pa.Field(ge=0, description="drawbar pull, force against travel [N]")
    cargo_kg: Series[float] = pa.Field(ge=0, description="payload carried [kg]")
    work_power_kw: Series[float] | None = pa.Field(
        ge=0,
        description="power the engine delivers to the work hydraulics (lift, tilt) at "
        "the same time; 0 without the column [kW]",
    )

    class Config:
        name = "drive cycle"
        strict = True

    @pa.check("time_s", error="must increase strictly")
    def time_increasing(cls, series: pd.Series) -> pd.Series:
        return _strictly_increasing(series)

    @pa.check("gear", error="must be a whole number")
    def gear_whole(cls, series: pd.Series) -> pd.Series:
        return series == series.round()

    @pa.dataframe_check(error="time_s: a cycle needs at least two samples")
    def two_samples(cls, df: pd.DataFrame) -> pd.Series | bool:
        return pd.Series(len(df) >= 2, index=df.index)

    @pa.dataframe_check(error="time_s: must start at 0")
    def time_starts_at_zero(cls, df: pd.DataFrame) -> pd.Series | bool:
        if "time_s" not in df or df.empty:
            return True
        ok = pd.Series(True, index=df.index)
        first = df["time_s"].iloc[0]
        ok.iloc[0] = bool(pd.isna(first) or first == 0)
        return ok


# --- TOML files ------------------------------------------------------------------------------

# returns what is wrong, or (what is wrong, found), or None
ValueCheck = Callable[[object], "str | tuple[str, object] | None"]


def positive(value) -> str | None:
    return None if value > 0 else "must be > 0"


def non_negative(value) -> str | None:
    return None if value >= 0 else "must be >= 0"


def fraction(value) -> str | None:
    """An efficiency: in (0, 1]."""
    return None if 0 < value <= 1 else "must be in (0, 1]"


def at_most_below_one(value) -> str | None:
    return None if 0 <= value < 1 else "must be in [0, 1)"


def unit_interval(value) -> str | None:
    return None if 0 <= value <= 1 else "must be in [0, 1]"


def at_least(low: float) -> ValueCheck:
    def check(value) -> str | None:
        return None if value >= low else f"must be >= {low:g}"

    return check


def at_most(high: float) -> ValueCheck:
    def check(value) -> str | None:
        return None if value <= high else f"must be <= {high:g}"

    return check


def one_of(*choices: str) -> ValueCheck:
    def check(value) -> str | None:
        return None if value in choices else f"must be one of {', '.join(choices)}"

    return check


def each(check: ValueCheck) -> ValueCheck:
    """Apply ``check`` to every item of a list; the first failing item is the one found."""

    def check_items(values):
        for value in values:
            if (message := check(value)) is not None:
                return f"every item {message}", value
        return None

    return check_items


def non_empty(values) -> str | None:
    """A list or string with something in it."""
    return None if len(values) > 0 else "must not be empty"


def distinct(values):
    """A list without repeated items; the first repeated one is found."""
    seen = set()
    for value in values:
        if value in seen:
            return "lists an item more than once", value
        seen.add(value)
    return None


def non_increasing(values) -> str | None:
    ok = all(a >= b for a, b in zip(values, values[1:]))
    return None if ok else "must not increase (low gear, i.e. the largest ratio, first)"


def increasing(values) -> str | None:
    ok = all(a < b for a, b in zip(values, values[1:]))
    return None if ok else "must increase strictly"


@dataclass(frozen=True)
class Key:
    """One key of a TOML file.

    ``type`` is one of ``number`` (int or float, read as float), ``integer``, ``string``,
    ``numbers`` / ``integers`` / ``strings`` (lists, read as tuples), ``points`` (a list of
    ``[x, y]`` number pairs), ``table`` (checked against ``keys``; keys not in it are checked
    against ``values`` when given, else unknown), ``any table`` (free-form), or ``bounds``:
    a number (fixed), ``[min, max]`` or a table checked against ``keys``, read as a dict
    ``{min, max, step, grid}`` (absent entries None).
    """

    type: str
    description: str
    required: bool = True
    checks: tuple[ValueCheck, ...] = ()
    keys: dict[str, Key] | None = None
    ref: str | None = None  # the value must name an item of this kind
    values: Key | None = None  # a table of free keys: every value is checked against this


# (key, what is wrong, found) for rules that relate several keys of one file
Rule = Callable[[dict], Iterator[tuple[str, str, object]]]


@dataclass(frozen=True)
class TomlSpec:
    """The keys of one kind of TOML file and the rules between them.

    ``variants`` is ``(key, {value: more keys})``: the file's other keys depend on that key's
    value (a loss model's parameters on its ``form``).
    """

    keys: dict[str, Key]
    rules: tuple[Rule, ...] = field(default=())
    variants: tuple[str, dict[str, dict[str, Key]]] | None = None


def _get(data: dict, path: str):
    for part in path.split("."):
        if not isinstance(data, dict) or part not in data:
            return None
        data = data[part]
    return data


def get(data: dict, path: str):
    """The value at a dotted key path, or None."""
    return _get(data, path)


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


NAME = Key(
    "string", "name, as the file name inside a catalogue (default: the file name)", required=False
)
DESCRIPTION = Key("string", "one-line description", required=False)
SOURCE = Key("string", "where the figures come from, and which are assumed", required=False)
HEADER = {"name": NAME, "description": DESCRIPTION, "source": SOURCE}  # of every item file


def _number(description: str, *checks: ValueCheck, required: bool = True) -> Key:
    return Key("number", description, required=required, checks=checks)


def _shift_rule(data: dict) -> Iterator[tuple[str, str, object]]:
    """Rule: the shift rule's lists pair up (one upshift and one downshift speed per shift),
    each downshift below its upshift (hysteresis), the first upshift not above shift_speed_kmh
    (the low gear is sized up to it) and the last not above max_speed_kmh."""
    up, down = data.get("upshift_speeds_kmh"), data.get("downshift_speeds_kmh")
    shift, top = data.get("shift_speed_kmh"), data.get("max_speed_kmh")
    if down is not None and up is None and shift is not None:
        up = (shift,)
    if up is not None and down is not None:
        if len(down) != len(up):
            yield (
                "downshift_speeds_kmh",
                f"needs one speed per upshift speed ({len(up)})",
                list(down),
            )
        else:
            for u, d in zip(up, down):
                if d >= u:
                    yield (
                        "downshift_speeds_kmh",
                        f"every item must be below its upshift speed ({u:g}) (hysteresis)",
                        d,
                    )
                    break
    if "upshift_speeds_kmh" in data and up:
        if shift is not None and up[0] > shift:
            yield (
                "upshift_speeds_kmh",
                f"the first item must be <= shift_speed_kmh ({shift:g})",
                up[0],
            )
        if top is not None and up[-1] > top:
            yield ("upshift_speeds_kmh", f"every item must be <= max_speed_kmh ({top:g})", up[-1])


EFFICIENCY_KEYS = {
    name: _number(f"{what} efficiency assumed for sizing [-]", fraction)
    for name, what in [
        ("unit1_torque", "unit 1 hydro-mechanical"),
        ("unit1_volumetric", "unit 1 volumetric"),
        ("unit2_torque", "unit 2 hydro-mechanical"),
        ("unit2_volumetric", "unit 2 volumetric"),
        ("gearbox", "gearbox"),
        ("axle", "axle"),
        ("planetary", "planetary gear set"),
        ("split_gear_1", "split gear 1"),
        ("split_gear_2", "split gear 2"),
    ]
}

#: The vehicle file's [inertias]: the rotating parts besides the units' rotating groups
#: (units.csv) and the engine's flywheel (the engine file).
INERTIA_KEYS = {
    "input_shaft_kgm2": _number(
        "engine shaft: input shaft and the planetary members tied to it (HST: coupling) [kg m^2]",
        non_negative,
    ),
    "planetary_member_kgm2": _number(
        "each planetary member that carries a unit, with its side "
        "of the split gear (the paper PST's ring) [kg m^2]",
        non_negative,
    ),
    "output_shaft_kgm2": _number(
        "output shaft: gearbox input and the planetary members tied to it [kg m^2]", non_negative
    ),
    "wheels_kgm2": _number("wheels and axle, at the wheels' speed [kg m^2]", non_negative),
}

VEHICLE = TomlSpec(
    keys={
        **HEADER,
        "mass_kg": _number("vehicle mass without payload [kg]", positive),
        "max_cargo_kg": _number("maximum payload [kg]", non_negative),
        "rolling_radius_m": _number("tyre rolling radius [m]", positive),
        "rolling_resistance_soil": _number("rolling resistance on soil [-]", unit_interval),
        "rolling_resistance_asphalt": _number("rolling resistance on asphalt [-]", unit_interval),
        "max_speed_kmh": _number("maximum vehicle speed [km/h]", positive),
        "shift_speed_kmh": _number("speed of the shift between gearbox stages [km/h]", positive),
        "upshift_speeds_kmh": Key(
            "numbers",
            "shift rule: gear k -> k+1 once |speed| >= item k, increasing; default "
            "[shift_speed_kmh] [km/h]",
            required=False,
            checks=(non_empty, each(positive), increasing),
        ),
        "downshift_speeds_kmh": Key(
            "numbers",
            "shift rule: gear k+1 -> k once |speed| <= item k (hysteresis: below the "
            "upshift), increasing; default 0 (at standstill, as the paper) [km/h]",
            required=False,
            checks=(non_empty, each(non_negative), increasing),
        ),
        "max_slope": _number("steepest slope to climb, rise/run [-]", unit_interval),
        "max_pull_n": _number("maximum drawbar pull [N]", non_negative),
        "axle_ratio": _number("axle (final drive) ratio [-]", positive),
        "rated_power_kw": _number("engine rated power [kW]", positive),
        "rated_speed_rpm": _number("engine rated speed [rpm]", positive),
        "max_dp_bar": _number("maximum pressure difference used for sizing [bar]", positive),
        "gravity_mps2": _number("gravitational acceleration [m/s^2]", positive, required=False),
        "gear_ratio_step": _number(
            "precision of a proposed gearbox ratio where no whole number fits its feasible "
            "interval (pstopt size), > 0 and <= 1; default 0.1 [-]",
            positive,
            at_most(1.0),
            required=False,
        ),
        "efficiency": Key("table", "efficiencies assumed for sizing [-]", keys=EFFICIENCY_KEYS),
        "inertias": Key(
            "table",
            "lumped inertias of the driveline, read by the quasi-static and "
            "the dynamic model [kg m^2]",
            keys=INERTIA_KEYS,
        ),
        "scenarios": Key(
            "table",
            "load scenarios (paper Table 2)",
            keys={
                "accel_time_max_speed_s": _number("I: time from 0 to max_speed_kmh [s]", positive),
                "low_speed_kmh": _number("II and III: target speed [km/h]", positive),
                "low_speed_accel_time_s": _number(
                    "II, III: time from 0 to low_speed_kmh [s]", positive
                ),
            },
        ),
    },
    rules=(
        not_above("shift_speed_kmh", "max_speed_kmh"),
        not_above("scenarios.low_speed_kmh", "max_speed_kmh"),
        _shift_rule,
    ),
)

#: Ratio variables a design may set; its architecture says which it needs.
RATIO_KEYS = ("planetary_ratio", "planetary_ratio_2", "split_ratio_1", "split_ratio_2")
#: Planetary arrangements: which shaft the sun and the ring drive (``sizing/planetary.py``).
TOPOLOGIES = {
    "sun-on-s": "sun on the S shaft (gearbox side), ring on the R shaft (Unit 1): i_o = z_R/z_S",
    "ring-on-s": "ring on the S shaft, sun on the R shaft (sun and ring swapped): i_o = z_S/z_R",
}
#: The tooth counts z_S, z_P, z_R [teeth] of the planetary of each planetary ratio variable: a
#: design file's optional keys and the designs table's columns (:mod:`pstopt.sizing.teeth`).
TEETH_KEYS = {
    "planetary_ratio": ("sun_teeth", "planet_teeth", "ring_teeth"),
    "planetary_ratio_2": ("sun_teeth_2", "planet_teeth_2", "ring_teeth_2"),
}


def _teeth_complete(data: dict) -> Iterator[tuple[str, str, object]]:
    """Rule: a planetary's tooth counts come all three or none, with its ratio and a topology."""
    for ratio, keys in TEETH_KEYS.items():
        given = [k for k in keys if k in data]
        if not given:
            continue
        for k in keys:
            if k not in data:
                yield (k, f"missing: give all of {', '.join(keys)} or none", None)
        if ratio not in data:
            yield (given[0], f"tooth counts without {ratio}", data[given[0]])
        if "topology" not in data:
            yield (
                given[0],
                "tooth counts need a topology (" + ", ".join(TOPOLOGIES) + ")",
                data[given[0]],
            )


_TOOTH_TEXT = {"sun": "sun gear z_S", "planet": "planet gear z_P", "ring": "ring gear z_R"}

#: Engine-speed control strategies (:mod:`pstopt.simulate.control`): the paper's constant speed
#: with the sequential displacement control of Section 4.4, the fuel-optimal speed at every
#: interval, dynamic programming over engine speed with inertia and a speed-rate limit.
CONTROLS = ("paper", "best-speed", "dp")


DESIGN = TomlSpec(
    keys={
        **HEADER,
        "architecture": Key(
            "string", "name of the architecture (architectures/*.toml)", ref="architectures"
        ),
        "vehicle": Key("string", "the vehicle the design is for", required=False, ref="vehicles"),
        "unit1": Key("string", "id of hydraulic unit 1 (units.csv)", ref="units"),
        "unit2": Key("string", "id of hydraulic unit 2 (units.csv)", ref="units"),
        "gearbox_ratios": Key(
            "numbers",
            "gearbox ratios, low gear (largest ratio) first [-]",
            checks=(non_empty, each(positive), non_increasing),
        ),
        "axle_ratio": _number("axle (final drive) ratio [-]", positive),
        "planetary_ratio": _number(
            "pst: i_o of the Willis form, Eq. (6) [-]", positive, required=False
        ),
        "split_ratio_1": _number("pst: i1 = |n_R/n_1|, Eq. (10) [-]", positive, required=False),
        "split_ratio_2": _number("pst: i2 = |n_2/n_S|, Eq. (8) [-]", positive, required=False),
        "planetary_ratio_2": _number(
            "compound: i_o of the second planetary [-]", positive, required=False
        ),
        "engine": Key("string", "name of the engine (engines/*.toml)", ref="engines"),
        "engine_speed_rpm": _number("engine operating speed [rpm]", positive),
        "control": Key(
            "string",
            "engine-speed control strategy (default paper): " + ", ".join(CONTROLS),
            required=False,
            checks=(one_of(*CONTROLS),),
        ),
        "topology": Key(
            "string",
            "planetary arrangement as built (optional): " + ", ".join(TOPOLOGIES),
            required=False,
            checks=(one_of(*TOPOLOGIES),),
        ),
        **{
            key: Key(
                "integer",
                f"teeth of the {_TOOTH_TEXT[key.split('_')[0]]} of the "
                f"{'second ' if key.endswith('_2') else ''}planetary as built "
                "(optional; all three or none) [teeth]",
                required=False,
                checks=(positive,),
            )
            for keys in TEETH_KEYS.values()
            for key in keys
        },
        "extra": Key("any table", "free-form data, kept in Design.extra", required=False),
    },
    rules=(_teeth_complete,),
)  # which ratio keys a design needs depends on its architecture: checked by the loader


def _increasing(values) -> str | None:
    ok = all(a < b for a, b in zip(values, values[1:]))
    return None if ok else "must increase strictly"


def _shift_speeds_match(data: dict) -> Iterator[tuple[str, str, object]]:
    """Rule: one shift speed between each pair of adjacent ranges."""
    gears, speeds = data.get("gearbox_ratios"), data.get("shift_speeds_kmh")
    if gears is not None and speeds is not None and len(speeds) != len(gears) - 1:
        yield (
            "shift_speeds_kmh",
            f"needs {len(gears) - 1} speeds, one per upshift of the {len(gears)} gearbox_ratios",
            len(speeds),
        )


#: A torque-converter / powershift design (one that names a ``torque_converter``; its
#: architecture is of the :data:`CONVERTER_FAMILY`, as ``tc-powershift``): its own keys.
TC_DESIGN = TomlSpec(
    keys={
        **HEADER,
        "architecture": Key(
            "string",
            "name of an architecture of the torque-converter family (architectures/*.toml)",
            ref="architectures",
        ),
        "vehicle": Key("string", "the vehicle the design is for", required=False, ref="vehicles"),
        "torque_converter": Key(
            "string",
            "name of the torque converter (torque_converters/*.toml)",
            ref="torque_converters",
        ),
        "gearbox_ratios": Key(
            "numbers",
            "powershift ratios, low range (largest ratio) first [-]",
            checks=(non_empty, each(positive), non_increasing),
        ),
        "shift_speeds_kmh": Key(
            "numbers",
            "vehicle speed above which the next range is used, one per upshift [km/h]",
            checks=(each(positive), _increasing),
        ),
        "axle_ratio": _number("axle (final drive) ratio [-]", positive),
        "engine": Key("string", "name of the engine (engines/*.toml)", ref="engines"),
        "extra": Key("any table", "free-form data, kept in Design.extra", required=False),
    },
    rules=(_shift_speeds_match,),
)

TORQUE_CONVERTER = TomlSpec(
    keys={
        **HEADER,
        "characteristics": Key(
            "string", "CSV of speed_ratio, torque_ratio, input_torque_nm, relative to this file"
        ),
        "reference_speed_rpm": _number(
            "pump speed at which input_torque_nm is given [rpm]", positive
        ),
        "capacity_scale": _number(
            "factor on input_torque_nm (a similar converter of another size) [-]", positive
        ),
        "lockup": Key(
            "table",
            "lock-up clutch; without it the converter never locks",
            required=False,
            keys={
                "speed_ratio": _number(
                    "closes where the open converter's speed ratio is at least this [-]",
                    unit_interval,
                ),
                "efficiency": _number("power through the closed clutch [-]", fraction),
                "min_gear": Key(
                    "integer", "lowest range it closes in [-]", checks=(positive,), required=False
                ),
            },
        ),
    }
)

ENGINE = TomlSpec(
    keys={
        **HEADER,
        "full_load_curve": Key("string", "CSV file of the full-load curve, relative to this file"),
        "rated_power_kw": _number("rated power [kW]", positive),
        "rated_speed_rpm": _number("rated speed [rpm]", positive),
        "low_idle_rpm": _number("low idle speed [rpm]", positive),
        "high_idle_rpm": _number("high idle (governor cut-off) speed [rpm]", positive),
        "inertia_kgm2": _number("engine and flywheel mass moment of inertia [kg m^2]", positive),
        "friction_torque_per_rpm": _number("k_f of Eq. (14) [N m/rpm]", non_negative),
        "willans_efficiency": _number("indicated efficiency of the Willans line [-]", fraction),
        "fuel_lhv_mj_per_kg": _number("fuel lower heating value [MJ/kg]", positive),
        "fuel_density_kg_per_l": _number("fuel density, to give fuel in litres [kg/l]", positive),
        "fuel_map": Key(
            "string",
            "CSV file of the fuel map (speed_rpm, torque_nm, "
            "bsfc_g_per_kwh or fuel_g_per_h), relative to this file; "
            "without one the Willans line gives the fuel",
            required=False,
        ),
    },
    rules=(below("low_idle_rpm", "rated_speed_rpm"), not_above("rated_speed_rpm", "high_idle_rpm")),
)

# Parameters per loss-model form.
LOSS_MODEL_PARAMS: dict[str, dict[str, Key]] = {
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
        "coefficients": Key(
            "string",
            "CSV of the terms i, j, k, torque_loss, flow_loss (n [rpm], "
            "dp [bar], x [-] -> [N m], [L/min]), relative to this file",
        ),
        "reference_displacement_cc": _number(
            "displacement the coefficients were fitted for; losses scale in proportion [cc/rev]",
            positive,
        ),
        "degree": Key(
            "integer", "total degree i + j + k of the polynomial [-]", checks=(positive,)
        ),
    },
}

LOSS_MODEL = TomlSpec(
    keys={
        **HEADER,
        "form": Key(
            "string", "the equations the parameters are for", checks=(one_of(*LOSS_MODEL_PARAMS),)
        ),
    },
    variants=("form", LOSS_MODEL_PARAMS),
)

PLANETARY = TomlSpec(
    keys={
        "source": SOURCE,
        "description": DESCRIPTION,
        "min_teeth": Key("integer", "fewest teeth of any gear [teeth]", checks=(positive,)),
        "max_ring_teeth": Key("integer", "most teeth of the ring gear [teeth]", checks=(positive,)),
        "planet_counts": Key(
            "integers",
            "numbers of planets considered [-]",
            checks=(non_empty, each(positive), distinct),
        ),
        "min_ratio": _number("smallest ring/sun teeth ratio z_R/z_S [-]", positive),
        "max_ratio": _number("largest ring/sun teeth ratio z_R/z_S [-]", positive),
        "tip_clearance_teeth": Key(
            "integer", "clearance between adjacent planets [teeth]", checks=(non_negative,)
        ),
        "ratio_tolerance": _number("relative error of i_o accepted as buildable [-]", positive),
    },
    rules=(below("min_ratio", "max_ratio"), below("min_teeth", "max_ring_teeth")),
)
#: The tooth-set rules of ``planetary.toml`` (what :func:`pstopt.sizing.planetary.tooth_sets`
#: reads; a study's ``[planetary]`` table may set each): every key but the provenance and
#: the ratio tolerance. The one list of them.
PLANETARY_RULE_KEYS = tuple(
    k for k in PLANETARY.keys if k not in ("source", "description", "ratio_tolerance")
)

CONTROL = TomlSpec(
    keys={
        "source": SOURCE,
        "description": DESCRIPTION,
        "speed_step_rpm": _number(
            "spacing of the candidate engine speeds, low idle to rated, of "
            "best-speed and dp control [rpm]",
            positive,
        ),
        "fine_speed_step_rpm": _number(
            "finer spacing, to say what the resolution costs [rpm]", positive
        ),
        "max_speed_rate_rpm_per_s": _number(
            "fastest engine speed change dp control allows [rpm/s]", positive
        ),
        "full_load_reserve": Key(
            "number",
            "torque reserve dp keeps below the full-load curve where the cycle allows [-]",
            checks=(at_most_below_one,),
        ),
        "reserve_droop": Key(
            "number",
            "the reserve is taken from the full-load curve this "
            "fraction below the planned speed [-]",
            checks=(at_most_below_one,),
        ),
        "work_lead_s": Key(
            "number",
            "dp plans the work hydraulics' power this long before it comes [s]",
            checks=(non_negative,),
        ),
    },
    rules=(below("fine_speed_step_rpm", "speed_step_rpm"),),
)

# --- dynamic-model parameter sets (catalog/data/dynamic/*.toml) ----------------------------------


def _table(description: str, keys: dict[str, Key]) -> Key:
    return Key("table", description, keys=keys)


def _moved_inertias(value) -> tuple[str, None]:
    """A parameter set's ``[inertias]`` table (older sets had one): always wrong, saying where
    the values went."""
    return (
        "the gear, shaft and wheel inertias moved to the vehicle file's [inertias] table "
        "(input_shaft_kgm2, ring_kgm2 -> planetary_member_kgm2, sun_kgm2 -> "
        "output_shaft_kgm2, wheels_kgm2), which the quasi-static model reads too; "
        "remove this table",
        None,
    )


DYNAMIC = TomlSpec(
    keys={
        **HEADER,
        "engine": _table(
            "engine model options",
            {
                "full_load_curve": Key(
                    "string",
                    "how to read the engine file's curve",
                    checks=(one_of("brake", "combustion"),),
                ),
            },
        ),
        "engine_controller": _table(
            "engine speed PID (Fig. 5)",
            {
                "kp_per_radps": _number("proportional gain [1/(rad/s)]", non_negative),
                "ki_per_rad": _number("integral gain [1/rad]", non_negative),
                "kd_s_per_rad": _number("derivative gain [s/rad]", non_negative),
                "derivative_filter_s": _number("derivative filter time constant [s]", positive),
                "throttle_time_constant_s": _number("t_E, throttle lag [s]", positive),
                "anti_windup_time_s": _number("back-calculation time constant [s]", positive),
            },
        ),
        "speed_controller": _table(
            "vehicle speed controller (Fig. 6)",
            {
                "kp": _number("proportional gain [-]", non_negative),
                "ki_per_s": _number("integral gain [1/s]", non_negative),
                "lead_s": _number("feed-forward preview of the command [s]", non_negative),
                "unit1_time_constant_s": _number("t_1, Unit 1 swash plate lag [s]", positive),
                "unit2_time_constant_s": _number("t_2, Unit 2 swash plate lag [s]", positive),
                "max_unit2_pumping": _number(
                    "largest over-centre displacement of Unit 2 [-]", unit_interval
                ),
                "anti_stall_droop_start": _number(
                    "engine speed droop below its set speed where the "
                    "anti-stall limiter starts to cut the output speed "
                    "command [-]",
                    unit_interval,
                ),
                "anti_stall_droop_full": _number(
                    "droop where the command is cut to its floor [-]", unit_interval
                ),
                "anti_stall_floor": _number(
                    "the cut command's floor, this fraction below the vehicle's speed [-]",
                    unit_interval,
                ),
            },
        ),
        "gearbox": _table(
            "two-stage gearbox",
            {
                "shift_time_s": _number("torque interruption of a gear shift [s]", non_negative),
            },
        ),
        "brakes": _table(
            "service brakes",
            {
                "hold_fraction_of_weight": _number(
                    "holding force at standstill / (m g) [-]", non_negative
                ),
                "max_fraction_of_weight": _number("largest brake force / (m g) [-]", non_negative),
                "feedback_per_s": _number("deceleration per speed excess [1/s]", non_negative),
                "deadband_kmh": _number("speed excess before braking [km/h]", non_negative),
                "standstill_speed_kmh": _number(
                    "speed below which a zero command holds [km/h]", positive
                ),
                "engine_overspeed_start": _number(
                    "engine overspeed where the brakes start [-]", non_negative
                ),
                "engine_overspeed_full": _number(
                    "engine overspeed where they are full [-]", positive
                ),
            },
        ),
        "circuit": _table(
            "hydraulic circuit (Eqs. 16-18)",
            {
                "line_volume_a_l": _number("oil volume of line A [l]", positive),
                "line_volume_b_l": _number("oil volume of line B [l]", positive),
                "bulk_modulus_pa": _number("effective bulk modulus [Pa]", positive),
                "relief_pressure_bar": _number("p_r, relief valve setting [bar]", positive),
                "relief_flow_coefficient": _number("K_r [m^3/(s Pa)]", positive),
                "charge_pressure_bar": _number("p_c, charge pressure [bar]", positive),
                "charge_flow_coefficient": _number("K_c [m^3/(s Pa)]", positive),
            },
        ),
        "inertias": Key(
            "any table",
            "no longer here: the vehicle file's [inertias]",
            required=False,
            checks=(_moved_inertias,),
        ),
        "numerics": _table(
            "integration",
            {
                "time_step_s": _number("fixed time step [s]", positive),
                "friction_sign_speed_radps": _number(
                    "speed below which friction's sign is smoothed [rad/s]", positive
                ),
            },
        ),
        "limits": _table(
            "what ends a design as infeasible",
            {
                "relief_max_time_s": _number("longest relief opening [s]", positive),
                "tracking_error_kmh": _number(
                    "speed error that counts as not following [km/h]", positive
                ),
                "tracking_time_s": _number("... for this long [s]", positive),
                "engine_droop": _number(
                    "speed droop at full throttle counted as overload [-]", unit_interval
                ),
                "overload_time_s": _number(
                    "longest the engine may lug (full throttle, engine_droop "
                    "below its set speed) before it counts as overloaded; 0: "
                    "every instant counts [s]",
                    non_negative,
                ),
            },
        ),
    },
    rules=(
        below("circuit.charge_pressure_bar", "circuit.relief_pressure_bar"),
        below("brakes.engine_overspeed_start", "brakes.engine_overspeed_full"),
        below("speed_controller.anti_stall_droop_start", "speed_controller.anti_stall_droop_full"),
    ),
)


# --- drive-cycle segments (catalog/data/cycles/*.segments.toml) ---------------------------------


def starts_at_zero(points) -> str | None:
    return None if points and points[0][0] == 0 else "the first point's time must be 0"


def times_in_order(points):
    """Times of ``[time, value]`` points never decrease; a time at most twice (a step)."""
    times = [t for t, _ in points]
    for i in range(1, len(times)):
        if times[i] < times[i - 1]:
            return "times must not decrease", times[i]
        if i >= 2 and times[i] == times[i - 1] == times[i - 2]:
            return "a time may appear at most twice (a step)", times[i]
    return None


SEGMENT_COLUMNS = {  # the cycle table's columns after time_s (CycleTable), as breakpoints
    "speed_kmh": "target vehicle speed [km/h]",
    "gear": "gearbox stage, 1 = low (optional: without it the vehicle's shift rule) [-]",
    "rolling_resistance": "rolling resistance coefficient [-]",
    "slope": "slope as rise/run, uphill > 0 [-]",
    "pull_n": "drawbar pull [N]",
    "cargo_kg": "payload carried [kg]",
    "work_power_kw": "power to the work hydraulics (optional: 0 without it) [kW]",
}
#: Columns a cycle may leave out (CycleTable's optional ones).
OPTIONAL_CYCLE_COLUMNS = ("gear", "work_power_kw")


def _segments_cover(data: dict) -> Iterator[tuple[str, str, object]]:
    """Rule: every column's points reach end_s; not too many samples."""
    end, dt = data.get("end_s"), data.get("dt_s")
    if end is None:
        return
    for column in SEGMENT_COLUMNS:
        points = data.get(column)
        if points and points[-1][0] < end:
            yield column, f"the last point's time must be >= end_s ({end:g})", points[-1][0]
    if dt is not None and end / dt > MAX_CYCLE_SAMPLES:
        yield "dt_s", f"gives more than {MAX_CYCLE_SAMPLES:g} samples over end_s ({end:g})", dt


SEGMENTS = TomlSpec(
    keys={
        **HEADER,
        "dt_s": _number("sampling step of the cycle table [s]", positive),
        "end_s": _number("duration of the cycle [s]", positive),
        **{
            column: Key(
                "points",
                f"{what}: [time [s], value] points, linear between, a repeated time is a step",
                checks=(non_empty, starts_at_zero, times_in_order),
                required=column not in OPTIONAL_CYCLE_COLUMNS,
            )
            for column, what in SEGMENT_COLUMNS.items()
        },
    },
    rules=(not_above("dt_s", "end_s"), _segments_cover),
)


# --- architectures (catalog/data/architectures/*.toml) ------------------------------------------

#: The family of the architectures without hydraulic units: engine, torque converter, gearbox.
CONVERTER_FAMILY = "torque-converter"
FAMILIES = ("hst", "output-coupled", "input-coupled", "multi-mode", "compound", CONVERTER_FAMILY)
#: The family without hydraulic units (a converter design's keys: TC_DESIGN).
CONVERTER_FAMILY = "torque-converter"
#: Ratio variables a unit's fixed gear may use.
LINK_RATIOS = ("split_ratio_1", "split_ratio_2")
_LINK = re.compile(r"^\s*([A-Za-z_0-9.]+)\s*(?:([*/])\s*([A-Za-z_0-9]*)\s*)?$")


def parse_link(text: str) -> tuple[str, str | None, bool]:
    """``"shaft"``, ``"shaft * ratio"`` or ``"shaft / ratio"`` -> (shaft, ratio, multiply).

    Raises ValueError with what is wrong."""
    m = _LINK.match(text)
    if m is None:
        raise ValueError('must read "SHAFT", "SHAFT * RATIO" or "SHAFT / RATIO"')
    shaft, op, ratio = m.groups()
    if op and not ratio:
        raise ValueError(f"missing the ratio after {op!r} (one of {', '.join(LINK_RATIOS)})")
    if ratio and ratio not in LINK_RATIOS:
        raise ValueError(f"unknown ratio {ratio!r}; use one of {', '.join(LINK_RATIOS)}")
    return shaft, ratio or None, op == "*"


def _link_text(value) -> str | None:
    if not isinstance(value, str):
        return None
    try:
        parse_link(value)
    except ValueError as e:
        return str(e)
    return None


def _planetary_table(what: str) -> Key:
    shaft = "engine, output or another planetary's position (planetary.s ...); untied: a unit's"
    return Key(
        "table",
        f"{what}: the shaft each Willis position (Eq. 6: n_s + i_o n_r = (1 + i_o) n_c) is tied to",
        required=False,
        keys={x: Key("string", f"position {x}: {shaft}", required=False) for x in ("s", "r", "c")},
    )


def _architecture_layout(data: dict) -> Iterator[tuple[str, str, object]]:
    """Rule: a layout file has both units and a sound kinematics; a multi-mode file has
    only modes."""
    from pstopt.kinematics import check_layout  # core: the layout's linear algebra

    modes = data.get("modes")
    has_units = "unit1" in data or "unit2" in data
    if data.get("family") == CONVERTER_FAMILY:
        for key in ("unit1", "unit2", "planetary", "planetary_2", "modes"):
            if key in data:
                yield key, "a torque-converter architecture has no units, planetary or modes", None
        return
    if modes is not None:
        if has_units or "planetary" in data or "planetary_2" in data:
            yield "modes", "a multi-mode file lists modes only (each mode is an architecture)", None
        numbers = sorted(int(k) for k in modes if str(k).isdigit())
        if any(not str(k).isdigit() for k in modes) or numbers != list(range(1, len(numbers) + 1)):
            yield "modes", "keys must be the gearbox ranges 1, 2, ... in full", sorted(modes)
        return
    for key in ("unit1", "unit2"):
        if key not in data:
            yield key, "missing required key (or give modes)", None
    if "planetary_2" in data and "planetary" not in data:
        yield "planetary_2", "needs a [planetary] table first", None
    if any(k not in data for k in ("unit1", "unit2")) or (
        "planetary_2" in data and "planetary" not in data
    ):
        return
    layout = layout_of(data)
    for key, message in check_layout(layout):
        yield key, message, None


def layout_of(data: dict):
    """The :class:`pstopt.domain.Layout` of a validated architecture file's data."""
    from pstopt.domain import Layout, UnitLink

    planetaries = tuple(
        (name, dict(data[name])) for name in ("planetary", "planetary_2") if name in data
    )
    links = [UnitLink(*parse_link(data[k])) for k in ("unit1", "unit2")]
    return Layout(planetaries, links[0], links[1])


ARCHITECTURE = TomlSpec(
    keys={
        **HEADER,
        "family": Key(
            "string",
            "hst, output-coupled, input-coupled, multi-mode or compound",
            checks=(one_of(*FAMILIES),),
        ),
        "unit1": Key(
            "string",
            'Unit 1\'s shaft, directly or through split gear 1 ("planetary.r / split_ratio_1")',
            required=False,
            checks=(_link_text,),
        ),
        "unit2": Key(
            "string",
            'Unit 2\'s shaft, directly or through split gear 2 ("output * split_ratio_2")',
            required=False,
            checks=(_link_text,),
        ),
        "planetary": _planetary_table("the planetary gear set"),
        "planetary_2": _planetary_table("a second planetary (compound layouts)"),
        "modes": Key(
            "table",
            "multi-mode: gearbox range (1, 2, ...) -> the architecture used in it",
            required=False,
            values=Key("string", "an architecture with units", ref="architectures"),
        ),
    },
    rules=(_architecture_layout,),
)


TOML_SPECS = {
    "architectures": ARCHITECTURE,
    "vehicles": VEHICLE,
    "designs": DESIGN,
    "engines": ENGINE,
    "loss_models": LOSS_MODEL,
    "planetary": PLANETARY,
    "dynamic": DYNAMIC,
    "segments": SEGMENTS,
    "torque_converters": TORQUE_CONVERTER,
}


def is_finite_number(value) -> bool:
    """An int or float (TOML's booleans are not numbers), not inf or nan."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def is_integer(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)
