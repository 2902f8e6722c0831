"""The parameter set of the dynamic model: what the paper leaves out, as a validated data file.

A parameter set is a TOML file in the catalogue folder ``dynamic/`` (``default.toml`` ships);
:func:`load_dynamic_params` takes a bundled name or a path, checks every key with the
catalogue's rules (:mod:`pstopt.catalog.schemas`, :func:`pstopt.catalog.validate.read_toml`)
and returns :class:`DynamicParams` in SI units. Each key's meaning, unit and source are in the
file itself; the key specification below repeats the units.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

from pstopt.catalog.schemas import Key, TomlSpec, non_negative, one_of, positive, unit_interval
from pstopt.errors import InputError, Problem
from pstopt.units import BAR_TO_PA, KMH_TO_MPS

FOLDER = "dynamic"


def _n(description: str, *checks) -> Key:
    return Key("number", description, checks=checks)


def _table(description: str, keys: dict[str, Key]) -> Key:
    return Key("table", description, keys=keys)


SPEC = TomlSpec(keys={
    "name": Key("string", "name, as the file name", required=False),
    "description": Key("string", "one-line description", required=False),
    "source": Key("string", "where the figures come from", required=False),
    "engine": _table("engine model options", {
        "full_load_curve": Key("string", "how to read the engine file's curve",
                               checks=(one_of("brake", "combustion"),)),
    }),
    "engine_controller": _table("engine speed PID (Fig. 5)", {
        "kp_per_radps": _n("proportional gain [1/(rad/s)]", non_negative),
        "ki_per_rad": _n("integral gain [1/rad]", non_negative),
        "kd_s_per_rad": _n("derivative gain [s/rad]", non_negative),
        "derivative_filter_s": _n("derivative filter time constant [s]", positive),
        "throttle_time_constant_s": _n("t_E, throttle lag [s]", positive),
        "anti_windup_time_s": _n("back-calculation time constant [s]", positive),
    }),
    "speed_controller": _table("vehicle speed controller (Fig. 6)", {
        "kp": _n("proportional gain [-]", non_negative),
        "ki_per_s": _n("integral gain [1/s]", non_negative),
        "lead_s": _n("feed-forward preview of the command [s]", non_negative),
        "unit1_time_constant_s": _n("t_1, Unit 1 swash plate lag [s]", positive),
        "unit2_time_constant_s": _n("t_2, Unit 2 swash plate lag [s]", positive),
        "max_unit2_pumping": _n("largest over-centre displacement of Unit 2 [-]", unit_interval),
    }),
    "gearbox": _table("two-stage gearbox", {
        "shift_time_s": _n("torque interruption of a gear shift [s]", non_negative),
    }),
    "brakes": _table("service brakes", {
        "hold_fraction_of_weight": _n("holding force at standstill / (m g) [-]", non_negative),
        "max_fraction_of_weight": _n("largest brake force / (m g) [-]", non_negative),
        "feedback_per_s": _n("deceleration per speed excess [1/s]", non_negative),
        "deadband_kmh": _n("speed excess before braking [km/h]", non_negative),
        "standstill_speed_kmh": _n("speed below which a zero command holds [km/h]", positive),
        "engine_overspeed_start": _n("engine overspeed where the brakes start [-]", non_negative),
        "engine_overspeed_full": _n("engine overspeed where they are full [-]", positive),
    }),
    "circuit": _table("hydraulic circuit (Eqs. 16-18)", {
        "line_volume_a_l": _n("oil volume of line A [l]", positive),
        "line_volume_b_l": _n("oil volume of line B [l]", positive),
        "bulk_modulus_pa": _n("effective bulk modulus [Pa]", positive),
        "relief_pressure_bar": _n("p_r, relief valve setting [bar]", positive),
        "relief_flow_coefficient": _n("K_r [m^3/(s Pa)]", positive),
        "charge_pressure_bar": _n("p_c, charge pressure [bar]", positive),
        "charge_flow_coefficient": _n("K_c [m^3/(s Pa)]", positive),
    }),
    "inertias": _table("lumped gear and shaft inertias", {
        "input_shaft_kgm2": _n("carrier and input shaft (HST: coupling) [kg m^2]", non_negative),
        "ring_kgm2": _n("ring gear side [kg m^2]", non_negative),
        "sun_kgm2": _n("sun gear side and gearbox input [kg m^2]", non_negative),
        "wheels_kgm2": _n("wheels and axle [kg m^2]", non_negative),
    }),
    "numerics": _table("integration", {
        "time_step_s": _n("fixed time step [s]", positive),
        "friction_sign_speed_radps": _n("speed below which friction's sign is smoothed [rad/s]",
                                        positive),
    }),
    "limits": _table("what ends a design as infeasible", {
        "relief_max_time_s": _n("longest relief opening [s]", positive),
        "tracking_error_kmh": _n("speed error that counts as not following [km/h]", positive),
        "tracking_time_s": _n("... for this long [s]", positive),
        "engine_droop": _n("speed droop at full throttle counted as overload [-]", unit_interval),
    }),
})


@dataclass(frozen=True)
class DynamicParams:
    """Parameters of the dynamic model, SI units (see ``catalog/dynamic/default.toml``)."""

    name: str
    curve_is_brake: bool
    # engine speed controller (Fig. 5)
    engine_kp: float              # [1/(rad/s)]
    engine_ki: float              # [1/rad]
    engine_kd: float              # [s/rad]
    engine_derivative_filter_s: float
    throttle_time_constant_s: float   # t_E
    engine_anti_windup_s: float
    # vehicle speed controller (Fig. 6)
    speed_kp: float               # [-]
    speed_ki: float               # [1/s]
    speed_lead_s: float
    unit1_time_constant_s: float  # t_1
    unit2_time_constant_s: float  # t_2
    max_unit2_pumping: float      # [-]
    # gearbox
    shift_time_s: float
    # brakes
    brake_hold_fraction: float
    brake_max_fraction: float
    brake_feedback_per_s: float
    brake_deadband_mps: float
    standstill_speed_mps: float
    engine_overspeed_start: float
    engine_overspeed_full: float
    # circuit
    volume_a_m3: float
    volume_b_m3: float
    bulk_modulus_pa: float
    relief_pressure_pa: float
    relief_coefficient: float     # K_r [m^3/(s Pa)]
    charge_pressure_pa: float
    charge_coefficient: float     # K_c [m^3/(s Pa)]
    # inertias [kg m^2]
    input_shaft_inertia: float
    ring_inertia: float
    sun_inertia: float
    wheels_inertia: float
    # numerics
    time_step_s: float
    friction_sign_speed_radps: float
    # limits
    relief_max_time_s: float
    tracking_error_mps: float
    tracking_time_s: float
    engine_droop: float
    source: str = ""


def _from_data(data: dict) -> DynamicParams:
    e, c, s, b = data["engine_controller"], data["circuit"], data["speed_controller"], data["brakes"]
    i, num, lim = data["inertias"], data["numerics"], data["limits"]
    return DynamicParams(
        name=data["name"], curve_is_brake=data["engine"]["full_load_curve"] == "brake",
        engine_kp=e["kp_per_radps"], engine_ki=e["ki_per_rad"], engine_kd=e["kd_s_per_rad"],
        engine_derivative_filter_s=e["derivative_filter_s"],
        throttle_time_constant_s=e["throttle_time_constant_s"],
        engine_anti_windup_s=e["anti_windup_time_s"],
        speed_kp=s["kp"], speed_ki=s["ki_per_s"], speed_lead_s=s["lead_s"],
        unit1_time_constant_s=s["unit1_time_constant_s"],
        unit2_time_constant_s=s["unit2_time_constant_s"],
        max_unit2_pumping=s["max_unit2_pumping"], shift_time_s=data["gearbox"]["shift_time_s"],
        brake_hold_fraction=b["hold_fraction_of_weight"], brake_max_fraction=b["max_fraction_of_weight"],
        brake_feedback_per_s=b["feedback_per_s"], brake_deadband_mps=b["deadband_kmh"] * KMH_TO_MPS,
        standstill_speed_mps=b["standstill_speed_kmh"] * KMH_TO_MPS,
        engine_overspeed_start=b["engine_overspeed_start"], engine_overspeed_full=b["engine_overspeed_full"],
        volume_a_m3=c["line_volume_a_l"] * 1e-3, volume_b_m3=c["line_volume_b_l"] * 1e-3,
        bulk_modulus_pa=c["bulk_modulus_pa"],
        relief_pressure_pa=c["relief_pressure_bar"] * BAR_TO_PA,
        relief_coefficient=c["relief_flow_coefficient"],
        charge_pressure_pa=c["charge_pressure_bar"] * BAR_TO_PA,
        charge_coefficient=c["charge_flow_coefficient"],
        input_shaft_inertia=i["input_shaft_kgm2"], ring_inertia=i["ring_kgm2"],
        sun_inertia=i["sun_kgm2"], wheels_inertia=i["wheels_kgm2"],
        time_step_s=num["time_step_s"], friction_sign_speed_radps=num["friction_sign_speed_radps"],
        relief_max_time_s=lim["relief_max_time_s"],
        tracking_error_mps=lim["tracking_error_kmh"] * KMH_TO_MPS,
        tracking_time_s=lim["tracking_time_s"], engine_droop=lim["engine_droop"],
        source=data.get("source", ""),
    )


def _rules(data: dict):
    """Rules between keys: the relief setting above the charge pressure; the overspeed band."""
    c = data.get("circuit", {})
    if c.get("relief_pressure_bar", 1e9) <= c.get("charge_pressure_bar", 0.0):
        yield "circuit.relief_pressure_bar", "must be above circuit.charge_pressure_bar", \
            c.get("relief_pressure_bar")
    b = data.get("brakes", {})
    if b.get("engine_overspeed_full", 1e9) <= b.get("engine_overspeed_start", 0.0):
        yield "brakes.engine_overspeed_full", "must be above brakes.engine_overspeed_start", \
            b.get("engine_overspeed_full")


SPEC = TomlSpec(keys=SPEC.keys, rules=(_rules,))


def load_dynamic_params(name_or_path: str | Path = "default", catalog_root: str | Path | None = None
                        ) -> DynamicParams:
    """A dynamic-model parameter set by name (``catalog/dynamic/NAME.toml``) or path.

    Raises :class:`InputError` listing every problem (file, line, key) of a bad file.
    """
    from pstopt.catalog.loader import DEFAULT_CATALOG_DIR
    from pstopt.catalog.validate import read_toml

    folder = Path(catalog_root or DEFAULT_CATALOG_DIR) / FOLDER
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml":
        path = candidate
        if not path.exists():
            raise InputError(Problem(str(path), None, None, "file not found"))
    else:
        path = folder / f"{name_or_path}.toml"
        if not path.exists():
            known = ", ".join(sorted(p.stem for p in folder.glob("*.toml"))) or "none"
            raise InputError(Problem(str(name_or_path), None, None,
                                     f"no dynamic parameter set of that name or path; known: {known}"))
    data, problems = read_toml(path, SPEC)
    if problems:
        raise InputError(problems)
    data.setdefault("name", path.stem)
    return _from_data(data)


def check_dynamic_folder(catalog_root: str | Path) -> list[Problem]:
    """Problems of every parameter set in a catalogue's ``dynamic/`` folder (for ``catalog check``)."""
    from pstopt.catalog.validate import read_toml

    problems = []
    for path in sorted((Path(catalog_root) / FOLDER).glob("*.toml")):
        _, found = read_toml(path, SPEC, expect_name=path.stem)
        problems += found
    return problems


#: Names of the :class:`DynamicParams` fields (for tests that the file maps onto every field).
PARAM_FIELDS = tuple(f.name for f in fields(DynamicParams))
