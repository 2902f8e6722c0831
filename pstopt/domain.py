"""Domain objects shared by every layer: a vehicle specification and a transmission design.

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
    gravity_mps2: float = 9.81
    description: str = ""
    source: str = ""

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
class Design:
    """One transmission design: architecture, catalogue units and ratios (paper Tables 4 and 7).

    ``gearbox_ratios`` lists the two-stage gearbox ratios low gear first (i_I, i_II). For a PST,
    ``planetary_ratio`` is i_o of the Willis form Eq. (6), ``split_ratio_1`` is i1 = |n_R/n_1|
    and ``split_ratio_2`` is i2 = |n_2/n_S|; they are ``None`` for an HST.
    """

    name: str
    architecture: str  # "hst" or "pst"
    unit1: str
    unit2: str
    gearbox_ratios: tuple[float, ...]
    axle_ratio: float
    engine: str
    engine_speed_rpm: float
    planetary_ratio: float | None = None
    split_ratio_1: float | None = None
    split_ratio_2: float | None = None
    vehicle: str | None = None
    description: str = ""
    source: str = ""
    extra: dict = field(default_factory=dict, compare=False, repr=False)


@dataclass(frozen=True)
class Engine:
    """A combustion engine: full-load torque curve and the Willans-line fuel model.

    ``curve_speed_rpm`` and ``curve_torque_nm`` are the full-load points (Eq. 13's T_E,100%),
    increasing in speed. ``friction_torque_per_rpm`` is k_f of Eq. (14). [N m/rpm]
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
class DesignBatch:
    """A batch of designs as a structure of arrays, one entry per design (shape ``(n,)``).

    SI units throughout. ``gear_ratios`` has shape ``(n, G)`` (low gear first; unused gears of
    designs with fewer gears repeat the last ratio). ``loss1``/``loss2`` hold each unit's
    Wilson loss coefficients, shape ``(n, 7)`` in the order of :data:`WILSON_KEYS`.
    ``is_pst`` is True for a power split, False for an HST (whose PST fields are ignored).
    """

    names: tuple[str, ...]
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
    engine_speed_radps: np.ndarray
    #: Eq. (19) polynomial loss coefficients in SI, shape (n, K, 2) (torque, flow), zero for
    #: units on the Wilson model (whose ``loss`` rows are then zero for polynomial units);
    #: None when no unit of the batch uses the polynomial.
    poly1: np.ndarray | None = None
    poly2: np.ndarray | None = None
    poly_degree: int = 5

    def __len__(self) -> int:
        return len(self.is_pst)


#: Order of the Wilson loss coefficients in :attr:`DesignBatch.loss1` / ``loss2``.
WILSON_KEYS = ("Cs", "Cv", "Cf", "Ch", "viscosity_pas", "bulk_modulus_pa", "density_kgm3")
