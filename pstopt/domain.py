"""Domain objects shared by every layer: a vehicle specification, an engine, a transmission
design, a loss model's parameters, the dynamic model's parameter set.

Fields keep the units of the data files in their names (``_kmh``, ``_bar``, ``_rpm``); the
``*_si`` properties give SI values for computation. Thin containers: no algorithms here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pstopt.units import BAR_TO_PA, KMH_TO_MPS, KW_TO_W, RPM_TO_RADPS


@dataclass(frozen=True)
class SizingEfficiencies:
    """Constant efficiencies assumed for sizing only (paper Table 1). [-]"""

    unit1_torque: float
    unit1_volumetric: float
    unit2_torque: float
    unit2_volumetric: float
    gearbox: float
    axle: float
    planetary: float
    split_gear_1: float
    split_gear_2: float


@dataclass(frozen=True)
class Scenarios:
    """Definitions of the load scenarios of the paper's Table 2."""

    accel_time_max_speed_s: float
    low_speed_kmh: float
    low_speed_accel_time_s: float


@dataclass(frozen=True)
class DrivelineInertias:
    """Lumped inertias of the rotating parts other than the units' rotating groups
    (``units.csv``) and the engine's flywheel (the engine file): the vehicle file's
    ``[inertias]``, the one source the quasi-static and the dynamic model both read. [kg m^2]

    ``input_shaft_kgm2`` turns with the engine (the planetary members tied to it, the HST's
    coupling), ``planetary_member_kgm2`` is each planetary member that carries a unit (with its
    side of the split gear) at its own speed, ``output_shaft_kgm2`` turns with the gearbox input
    (with the members tied to it), ``wheels_kgm2`` with the wheels (it adds
    ``wheels_kgm2 / r^2`` to the vehicle's mass in Eq. 24).
    """

    input_shaft_kgm2: float
    planetary_member_kgm2: float
    output_shaft_kgm2: float
    wheels_kgm2: float


@dataclass(frozen=True)
class Vehicle:
    """A vehicle specification: the paper's Table 1 for the 10 t wheel loader."""

    name: str
    mass_kg: float
    max_cargo_kg: float
    rolling_radius_m: float
    rolling_resistance_soil: float
    rolling_resistance_asphalt: float
    max_speed_kmh: float
    shift_speed_kmh: float
    max_slope: float
    max_pull_n: float
    axle_ratio: float
    rated_power_kw: float
    rated_speed_rpm: float
    max_dp_bar: float
    efficiency: SizingEfficiencies
    scenarios: Scenarios
    inertias: DrivelineInertias
    gravity_mps2: float = 9.81
    description: str = ""
    source: str = ""
    # Shift rule for cycles without a gear column: gear k -> k+1 once |v| >= upshift[k-1],
    # back once |v| <= downshift[k-1]. Empty: the paper's rule (Section 5), up at
    # shift_speed_kmh, down at standstill.
    upshift_speeds_kmh: tuple[float, ...] = ()
    downshift_speeds_kmh: tuple[float, ...] = ()
    # Precision of a proposed gearbox ratio where no integer fits its interval; default one
    # decimal (assumed: what a gear maker quotes without a tooth count).
    gear_ratio_step: float = 0.1

    @property
    def shift_rule_kmh(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(upshift, downshift) speeds of the shift rule, one pair per shift. [km/h]"""
        up = self.upshift_speeds_kmh or (self.shift_speed_kmh,)
        down = self.downshift_speeds_kmh or tuple(0.0 for _ in up)  # 0: at standstill
        return tuple(up), tuple(down)

    @property
    def max_speed_mps(self) -> float:
        return self.max_speed_kmh * KMH_TO_MPS

    @property
    def shift_speed_mps(self) -> float:
        return self.shift_speed_kmh * KMH_TO_MPS

    @property
    def max_dp_pa(self) -> float:
        return self.max_dp_bar * BAR_TO_PA

    @property
    def rated_power_w(self) -> float:
        return self.rated_power_kw * KW_TO_W

    @property
    def rated_speed_radps(self) -> float:
        return self.rated_speed_rpm * RPM_TO_RADPS


@dataclass(frozen=True)
class UnitLink:
    """Where a hydraulic unit hangs: a shaft (``engine``, ``output`` or a planetary position such
    as ``planetary.r``), directly or through a fixed gear of ratio variable ``ratio``:
    n_unit = n_shaft * ratio (``multiply``) or n_shaft / ratio."""

    shaft: str
    ratio: str | None = None
    multiply: bool = False


@dataclass(frozen=True)
class Layout:
    """How the shafts of a transmission connect (one mode of an architecture).

    ``planetaries`` is a tuple of (name, {position: shaft}) with positions ``s``, ``r``, ``c``
    of the Willis form Eq. (6) and names ``planetary``, ``planetary_2``; a position not tied
    carries a unit. See :mod:`pstopt.kinematics`.
    """

    planetaries: tuple[tuple[str, dict], ...]
    unit1: UnitLink
    unit2: UnitLink


@dataclass(frozen=True)
class Architecture:
    """A transmission architecture (``catalog/data/architectures/NAME.toml``).

    ``layouts`` holds one layout per gearbox range (multi-mode: a clutch per range selects the
    layout; otherwise the same layout in every range, ``modes`` empty). ``family`` is one of
    ``hst``, ``output-coupled``, ``input-coupled``, ``multi-mode``, ``compound``.
    """

    name: str
    family: str
    layouts: tuple[Layout, ...]
    modes: tuple[str, ...] = ()
    description: str = ""
    source: str = ""

    def layout(self, gear: int) -> Layout:
        """The layout in gear ``gear`` (0-based; the last one for higher gears)."""
        return self.layouts[min(gear, len(self.layouts) - 1)]

    @property
    def ratio_variables(self) -> tuple[str, ...]:
        """The ratio variables its layouts use (planetary ratios, then split ratios)."""
        names = set()
        for lay in self.layouts:
            names |= {
                "planetary_ratio" if p == "planetary" else "planetary_ratio_2"
                for p, _ in lay.planetaries
            }
            names |= {link.ratio for link in (lay.unit1, lay.unit2) if link.ratio}
        order = ("planetary_ratio", "planetary_ratio_2", "split_ratio_1", "split_ratio_2")
        return tuple(n for n in order if n in names)

    @property
    def is_split(self) -> bool:
        """Whether any of its layouts has a planetary (a power split)."""
        return any(lay.planetaries for lay in self.layouts)


@dataclass(frozen=True)
class Design:
    """One transmission design: architecture, catalogue units and ratios (paper Tables 4 and 7).

    ``architecture`` names an architecture file (``hst``, ``pst-oc-paper``, ...).
    ``gearbox_ratios`` lists the gearbox ratios low gear first (i_I, i_II, ...). Many designs
    as one table: :mod:`pstopt.sizing.design_table` (the one converter each way). The ratio
    variables its architecture uses are set, the others ``None``: for the paper's PST
    ``planetary_ratio`` is i_o of the Willis form Eq. (6), ``split_ratio_1`` is i1 = |n_R/n_1|
    and ``split_ratio_2`` is i2 = |n_2/n_S|.
    """

    name: str
    architecture: str
    unit1: str
    unit2: str
    gearbox_ratios: tuple[float, ...]
    axle_ratio: float
    engine: str
    engine_speed_rpm: float
    planetary_ratio: float | None = None
    split_ratio_1: float | None = None
    split_ratio_2: float | None = None
    planetary_ratio_2: float | None = None
    vehicle: str | None = None
    control: str | None = None  # engine-speed control strategy (None: paper)
    description: str = ""
    source: str = ""
    extra: dict = field(default_factory=dict, compare=False, repr=False)
    #: A torque-converter machine only (an architecture of the ``torque-converter`` family):
    #: the converter's name and the upshift speeds [km/h] (the design has no hydraulic units,
    #: ``unit1 = unit2 = ""``, and no fixed engine speed, nan).
    torque_converter: str | None = None
    shift_speeds_kmh: tuple[float, ...] = ()
    #: Its planetaries as built, where the file (or a decoded design) gives them: the topology
    #: (which shaft the sun and the ring drive) and the tooth counts z_S, z_P, z_R of the first
    #: and second planetary [teeth] (None: not given; the ratio variables alone define the design).
    topology: str = ""
    sun_teeth: int | None = None
    planet_teeth: int | None = None
    ring_teeth: int | None = None
    sun_teeth_2: int | None = None
    planet_teeth_2: int | None = None
    ring_teeth_2: int | None = None

    @property
    def has_converter(self) -> bool:
        """A torque-converter machine (it names its converter): no hydraulic units, scored by
        :mod:`pstopt.simulate.torque_converter`."""
        return self.torque_converter is not None


@dataclass(frozen=True)
class FuelMap:
    """An engine's fuel map on a full rectangular grid, as its file gives it.

    ``fuel_g_per_h[i][k]`` is the fuel rate at ``speed_rpm[i]`` and ``torque_nm[k]`` (both
    increasing) [g/h]; a map given as BSFC [g/kWh] is converted on loading (rate = BSFC x brake
    power). ``given`` names the file's column, ``file`` the file.
    """

    speed_rpm: tuple[float, ...]
    torque_nm: tuple[float, ...]
    fuel_g_per_h: tuple[tuple[float, ...], ...]
    given: str = "bsfc_g_per_kwh"
    file: str = ""


@dataclass(frozen=True)
class Engine:
    """A combustion engine: full-load torque curve, the Willans-line fuel model and, where its
    file names one, a fuel map (which then gives the fuel; the Willans line is the fallback).

    ``curve_speed_rpm`` and ``curve_torque_nm`` are the full-load points (Eq. 13's T_E,100%),
    increasing in speed. ``friction_torque_per_rpm`` is k_f of Eq. (14). [N m/rpm]
    ``fuel_density_kg_per_l`` turns fuel mass into volume. [kg/l]
    """

    name: str
    curve_speed_rpm: tuple[float, ...]
    curve_torque_nm: tuple[float, ...]
    rated_power_kw: float
    rated_speed_rpm: float
    low_idle_rpm: float
    high_idle_rpm: float
    inertia_kgm2: float
    friction_torque_per_rpm: float
    willans_efficiency: float
    fuel_lhv_mj_per_kg: float
    fuel_density_kg_per_l: float
    fuel_map: FuelMap | None = None
    description: str = ""
    source: str = ""


@dataclass(frozen=True)
class TorqueConverter:
    """A hydrodynamic torque converter, VDI 2153 characteristics as its file gives them.

    Per speed ratio ``speed_ratio`` (nu = n_T/n_P, increasing from 0): ``torque_ratio`` (mu =
    T_T/T_P) and ``input_torque_nm``, the pump torque at ``reference_speed_rpm``; the pump torque
    at pump speed n_P is ``capacity_scale * input_torque_nm * (n_P / reference_speed_rpm)**2``.
    ``lockup_speed_ratio`` (None: no lock-up clutch) is the open converter's speed ratio from which
    the clutch closes, in ranges from ``lockup_min_gear`` (1-based) up, passing
    ``lockup_efficiency`` of the power.
    """

    name: str
    speed_ratio: tuple[float, ...]
    torque_ratio: tuple[float, ...]
    input_torque_nm: tuple[float, ...]
    reference_speed_rpm: float
    capacity_scale: float = 1.0
    lockup_speed_ratio: float | None = None
    lockup_efficiency: float = 1.0
    lockup_min_gear: int = 1
    description: str = ""
    source: str = ""


@dataclass(frozen=True)
class LossModelSpec:
    """A named parameter set of a hydraulic-unit loss model (``form`` picks the equations)."""

    name: str
    form: str  # "wilson" or "polynomial" (the paper's Eq. 19)
    params: dict
    source: str = ""


@dataclass(frozen=True)
class DynamicParams:
    """Parameters of the dynamic model (paper Section 4) that the paper leaves out, SI units.

    Read from a catalogue parameter set (``Catalog.dynamic``, ``catalog/data/dynamic/default.toml``).
    Hardware is not among them (the quasi-static model reads the same): the inertias are the
    batch's units' and the vehicle's :class:`DrivelineInertias`, the engine's its own.
    """

    name: str
    curve_is_brake: bool
    # engine speed controller (Fig. 5)
    engine_kp: float  # [1/(rad/s)]
    engine_ki: float  # [1/rad]
    engine_kd: float  # [s/rad]
    engine_derivative_filter_s: float
    throttle_time_constant_s: float  # t_E
    engine_anti_windup_s: float
    # vehicle speed controller (Fig. 6)
    speed_kp: float  # [-]
    speed_ki: float  # [1/s]
    speed_lead_s: float
    unit1_time_constant_s: float  # t_1
    unit2_time_constant_s: float  # t_2
    max_unit2_pumping: float  # [-]
    anti_stall_start: (
        float  # engine droop below its set speed where the speed command starts to fall [-]
    )
    anti_stall_full: float  # droop where it has fallen to its floor [-]
    anti_stall_floor: float  # the floor: this fraction below the vehicle's speed [-]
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
    relief_coefficient: float  # K_r [m^3/(s Pa)]
    charge_pressure_pa: float
    charge_coefficient: float  # K_c [m^3/(s Pa)]
    # numerics
    time_step_s: float
    friction_sign_speed_radps: float
    # limits
    relief_max_time_s: float
    tracking_error_mps: float
    tracking_time_s: float
    engine_droop: float
    overload_time_s: float
    source: str = ""


@dataclass(frozen=True)
class DesignBatch:
    """A batch of designs as a structure of arrays, one entry per design (shape ``(n,)``).

    SI units throughout. ``gear_ratios`` has shape ``(n, G)`` (low gear first; unused gears of
    designs with fewer gears repeat the last ratio). ``loss1``/``loss2`` hold each unit's
    Wilson loss coefficients, shape ``(n, 7)`` in the order of :data:`WILSON_KEYS`.
    ``architecture`` names each design's architecture; per gearbox range its kinematics
    (:func:`pstopt.kinematics.batch_kinematics`): ``speed_coefficients`` ``(n, G, 4)`` = a1, b1,
    a2, b2 with n_i = a_i n_E + b_i n_O, ``link_gear`` ``(n, G, 2)`` whether each unit sits
    behind its split gear, ``planetaries`` ``(n, G, 2)`` how many planetaries its engine share
    passes. ``is_pst`` is True where the architecture has a planetary. Ratio variables an
    architecture does not use are NaN.

    ``layout_mode`` ``(n, G)`` is the index of the first range with the same layout (a change
    between ranges engages other clutches: a multi-mode shift).

    Rotating inertias [kg m^2]: ``inertia1_kgm2``/``inertia2_kgm2`` the units' rotating groups
    (``units.csv``); the shafts and planetary members are the vehicle's
    (:class:`DrivelineInertias`); ``member_speed_coefficients`` ``(n, G, 4)`` and
    ``member_carries`` ``(n, G, 2)`` say how fast each unit's member turns
    (:func:`pstopt.kinematics.batch_kinematics`).
    """

    names: tuple[str, ...]
    architecture: tuple[str, ...]
    is_pst: np.ndarray
    displacement1_m3rad: np.ndarray
    displacement2_m3rad: np.ndarray
    max_speed1_radps: np.ndarray
    max_speed2_radps: np.ndarray
    loss1: np.ndarray
    loss2: np.ndarray
    gear_ratios: np.ndarray
    axle_ratio: np.ndarray
    planetary_ratio: np.ndarray
    split_ratio_1: np.ndarray
    split_ratio_2: np.ndarray
    planetary_ratio_2: np.ndarray
    engine_speed_radps: np.ndarray
    speed_coefficients: np.ndarray
    link_gear: np.ndarray
    planetaries: np.ndarray
    member_speed_coefficients: np.ndarray
    member_carries: np.ndarray
    layout_mode: np.ndarray
    inertia1_kgm2: np.ndarray
    inertia2_kgm2: np.ndarray
    #: Eq. (19) polynomial loss coefficients in SI, shape (n, K, 2) (torque, flow), zero for
    #: units on the Wilson model (whose ``loss`` rows are then zero for polynomial units);
    #: None when no unit of the batch uses the polynomial.
    poly1: np.ndarray | None = None
    poly2: np.ndarray | None = None
    poly_degree: int = 5

    def __len__(self) -> int:
        return len(self.is_pst)

    def reflected_inertias(self, shafts: DrivelineInertias) -> tuple[np.ndarray, np.ndarray]:
        """The rotating inertia seen from the output shaft (gearbox input) at a constant engine
        speed, per design and gearbox range, ``(n, G)`` each: ``J_OO = J_out + sum J b^2``, the
        torque the output shaft needs per unit of its acceleration, and ``J_EO = sum J a b``,
        the torque the engine shaft gives per unit of the output's acceleration, summed over
        the units and the planetary members carrying them (n = a n_E + b n_O, so with n_E held
        dn/dt = b dn_O/dt; the kinetic energy 1/2 J n^2 then changes at J_OO w_O + J_EO w_E per
        unit of dw_O/dt). ``shafts`` gives J_out (``output_shaft_kgm2``) and each member's J
        (``planetary_member_kgm2``), the vehicle's. [kg m^2]"""
        a1, b1, a2, b2 = (self.speed_coefficients[..., c] for c in range(4))
        c1, e1, c2, e2 = (self.member_speed_coefficients[..., c] for c in range(4))
        col = lambda v: np.asarray(v, float)[:, None]  # noqa: E731
        j1, j2 = col(self.inertia1_kgm2), col(self.inertia2_kgm2)
        m1 = shafts.planetary_member_kgm2 * self.member_carries[..., 0]
        m2 = shafts.planetary_member_kgm2 * self.member_carries[..., 1]
        oo = shafts.output_shaft_kgm2 + j1 * b1**2 + j2 * b2**2 + m1 * e1**2 + m2 * e2**2
        eo = j1 * a1 * b1 + j2 * a2 * b2 + m1 * c1 * e1 + m2 * c2 * e2
        return oo, eo


#: Order of the Wilson loss coefficients in :attr:`DesignBatch.loss1` / ``loss2``.
WILSON_KEYS = ("Cs", "Cv", "Cf", "Ch", "viscosity_pas", "bulk_modulus_pa", "density_kgm3")
