"""Today's machine as the baseline: engine, torque converter, powershift gearbox and axle, scored
by the quasi-static (backward) method on the same cycles and with the same results columns as
:func:`pstopt.simulate.quasistatic.simulate_batch` (architectures of the ``torque-converter`` family, such as ``tc-powershift``).

Per design and interval of the cycle, vectorised over ``(designs, steps)``:

* **range** from the design's shift rule: range k + 1 above the k-th of ``shift_speeds_kmh``
  (vehicle speed, the interval's mean; the cycle's own ``gear`` column is for the HST/PST
  two-stage gearbox and is not used);
* **turbine** speed and torque from the wheel demand back through axle and gearbox, w_T = i w_W,
  T_T = T_W / (i eta_g eta_a), i = i_gear i_axle (eta from the vehicle, as for the HST/PST);
* **converter** (VDI 2153 characteristics, :class:`pstopt.domain.TorqueConverter`): pump torque
  T_P = s MP(nu) (w_P / w_ref)^2 (the capacity relation, MP the input torque at the reference
  speed, s the capacity scale), T_T = mu(nu) T_P, w_T = nu w_P. Given (w_T, T_T) the speed ratio
  solves nu / sqrt(mu s MP) = w_T / (w_ref sqrt(T_T)); the left side rises monotonically from 0
  at stall to infinity at the no-load point nu_0 (MP = 0), so it is inverted on a fine grid of nu
  (:data:`GRID_POINTS`) with ``np.interp``, as the angle arctan2(nu, sqrt(mu s MP)) that stays
  finite at both ends (stall, w_T = 0: nu = 0 and w_P = w_ref sqrt(T_P / (s MP(0)))). The pump
  (engine) speed is then w_P = w_T / nu and T_P = T_T / mu(nu), so that the power balance closes
  exactly; the capacity relation holds to the grid's resolution;
* **low idle**: the engine never runs below low idle. Where the converter would need less pump
  speed (light load, standstill, braking) the engine runs at low idle and the converter delivers
  the creep torque of the characteristic at nu = w_T / w_idle, more than the demand: the service
  brakes take the excess (``brake_energy_kj``; at standstill in gear the converter stalls at idle);
* **work hydraulics**: where the engine at that speed cannot carry the pump torque and the
  work hydraulics' P_work / w_E (at low idle while lifting, say), it runs at the lowest faster
  speed that can (:func:`_raised_for_work`: the operator's throttle); the open converter then
  gives more turbine torque than the demand and the service brakes take the excess;
* **lock-up** (converters with a ``[lockup]`` table): in ranges from its ``min_gear``, where the
  open converter would run at nu >= the lock-up speed ratio and the turbine turns at least at low
  idle, the clutch closes: w_E = w_T, T_E = T_T / eta_lockup;
* **braking** (negative wheel demand): the service brakes take all of it, as for the HST/PST
  (:mod:`pstopt.simulate.quasistatic`); the engine is at idle throttle and carries no load but
  the converter's: creep torque at low idle, braked too, while the turbine turns slower than
  w_idle nu_0, else the engine turns with the turbine at the no-load point (w_E = w_T / nu_0,
  no torque). The characteristic's overrun rows (nu > 1, engine braking) are not used: no fuel
  cut-off while coasting, which errs towards more fuel for the converter machine;
* **engine**: brake torque T_E = T_P (+ the work hydraulics' power over w_E where the road load
  has ``work_power_w``); fuel from the engine's map, else its Willans line
  (:mod:`pstopt.simulate.fuel`). Infeasible where T_E exceeds the full-load curve or w_E exceeds
  high idle.

Energy balance per point: P_E = P_W + P_brake + L_converter + L_lockup + L_gearbox + L_axle
+ P_work, with L_gearbox = (1 - eta_g) P_T and L_axle = eta_g (1 - eta_a) P_T.

Why ``paper-tc`` is infeasible on two field cycles (measured 2026-12-20):

* ``v-loading-27s`` (first at 9.4 s, engine load 1.012): physics. Reversing to 8 km/h needs
  range 2 (range 1 ends at 6.5 km/h); accelerating there at 1.1 m/s2 with the 3 t payload asks
  53 kW at the wheels while the work hydraulics take 15 kW; the open converter at speed ratio
  0.63 (about 70 % efficient) holds the engine at 2071 rpm and asks 407.5 N m of its 403 N m:
  88 kW of a 90 kW engine that cannot give more at any speed. A real machine accelerates a
  little slower there.
* ``load-carry-90m`` (first at 45.7 s, engine load 1.24, before the governor was raised for
  the work hydraulics): a limit of the model, not of the machine. Slowing to the dump with
  26 kW of lifting, the converter needs less than low idle, so the engine was held at 850 rpm
  (295 N m there, 26 kW) and asked for the lift and the converter's creep torque together
  (301-365 N m). Now the engine runs faster there (the bullet *work hydraulics* above): feasible,
  fuel 0.09470 -> 0.09497 kg, brakes 163.8 -> 165.7 kJ, engine load at most 0.9998.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from pstopt.domain import Design, TorqueConverter
from pstopt.errors import InputError, Problem
from pstopt.simulate.cycles import work_energy_kj
from pstopt.simulate.engine import engine_fuel_rate
from pstopt.simulate.pointsolve import LOSS_NAMES
from pstopt.simulate.results import CycleTotals, instant_efficiency, reasons_text
from pstopt.simulate.results import results_frame as build_results
from pstopt.sizing.design_table import designs_table, gear_ratios, shift_columns
from pstopt.units import RPM_TO_RADPS

#: Points of the speed-ratio grid the capacity relation is inverted on (0 to the no-load point).
GRID_POINTS = 4001
#: Designs per numpy chunk.
CHUNK = 256
#: Engine speeds tried, converter speed to high idle, where the governor is raised for the work
#: hydraulics (:func:`_raised_for_work`; 401: under 5 rpm apart on the paper engine).
GOVERNOR_GRID_POINTS = 401
#: Losses of a tc-powershift design, in the order of :func:`evaluate_points`' ``losses_w``.
TC_LOSS_NAMES = ("converter", "lockup", "gearbox", "axle")
REASONS = ("engine_torque_above_curve", "engine_over_high_idle")
REASON_TEXT = {
    "engine_torque_above_curve": "engine torque above its full-load curve",
    "engine_over_high_idle": "engine speed above its high idle",
}


@dataclass(frozen=True)
class ConverterCurves:
    """A converter's drive part as arrays, SI: speed ratios ``nu`` (K,) from 0 to the no-load
    point ``nu_0`` (the first row with input torque <= 0), torque ratios ``mu`` (K,), scaled
    capacity ``capacity_nm`` = s MP (K,) [N m] at ``reference_radps``; the inversion grid
    ``grid_angle`` (increasing, 0 to pi/2) -> ``grid_nu``; lock-up (``lockup_nu`` None: none)."""

    name: str
    nu: np.ndarray
    mu: np.ndarray
    capacity_nm: np.ndarray
    reference_radps: float
    grid_angle: np.ndarray
    grid_nu: np.ndarray
    lockup_nu: float | None
    lockup_efficiency: float
    lockup_min_gear: int

    @property
    def nu_0(self) -> float:
        return float(self.nu[-1])

    @classmethod
    def of(cls, tc: TorqueConverter, points: int = GRID_POINTS) -> ConverterCurves:
        nu_all = np.asarray(tc.speed_ratio, float)
        mp_all = np.asarray(tc.input_torque_nm, float) * tc.capacity_scale
        end = int(np.flatnonzero(mp_all <= 0.0)[0])  # the no-load point (validated)
        nu, mu = nu_all[: end + 1], np.asarray(tc.torque_ratio, float)[: end + 1]
        capacity = np.maximum(mp_all[: end + 1], 0.0)
        grid_nu = np.linspace(0.0, nu[-1], points)
        turbine = np.interp(grid_nu, nu, mu) * np.interp(grid_nu, nu, capacity)
        angle = np.arctan2(grid_nu, np.sqrt(turbine))  # rises from 0 (stall) to pi/2 (no load)
        return cls(
            tc.name,
            nu,
            mu,
            capacity,
            tc.reference_speed_rpm * RPM_TO_RADPS,
            angle,
            grid_nu,
            tc.lockup_speed_ratio,
            tc.lockup_efficiency,
            tc.lockup_min_gear,
        )

    def torque_ratio(self, nu):
        """mu(nu), linear between the rows. [-]"""
        return np.interp(nu, self.nu, self.mu)

    def capacity(self, nu):
        """s MP(nu): the pump torque at the reference speed, linear between the rows. [N m]"""
        return np.interp(nu, self.nu, self.capacity_nm)

    def pump_torque(self, nu, pump_radps):
        """Pump torque from the capacity relation T_P = s MP(nu) (w_P / w_ref)^2. [N m]"""
        return self.capacity(nu) * (np.asarray(pump_radps) / self.reference_radps) ** 2

    def operating_point(self, turbine_radps, turbine_torque_nm):
        """Open converter at a turbine speed [rad/s] and torque >= 0 [N m]: (nu, pump speed
        [rad/s], pump torque [N m]), any broadcastable shapes."""
        w_t = np.asarray(turbine_radps, float)
        t_t = np.maximum(np.asarray(turbine_torque_nm, float), 0.0)
        angle = np.arctan2(w_t, self.reference_radps * np.sqrt(t_t))
        nu = np.interp(angle, self.grid_angle, self.grid_nu)
        pump_torque = t_t / self.torque_ratio(nu)
        stall = self.reference_radps * np.sqrt(pump_torque / self.capacity_nm[0])
        pump = np.where(w_t > 0.0, w_t / np.maximum(nu, self.grid_nu[1] * 1e-6), stall)
        return nu, pump, pump_torque


@dataclass(frozen=True)
class TcBatch:
    """Torque-converter designs as arrays: ``gear_ratios`` (n, G) (shorter gearboxes repeat their
    last ratio), ``shift_speeds_kmh`` (n, G - 1) (padded with inf: never shifts up), ``axle``
    (n,), the converters and each design's index into them, each design's ``architecture``."""

    names: tuple[str, ...]
    gear_ratios: np.ndarray
    shift_speeds_kmh: np.ndarray
    axle: np.ndarray
    converters: tuple[ConverterCurves, ...]
    converter_index: np.ndarray
    architecture: tuple[str, ...] = ()

    def __len__(self) -> int:
        return len(self.names)


def tc_batch_from_table(table: pd.DataFrame, catalog) -> TcBatch:
    """The one builder of a :class:`TcBatch`: rows of a designs table
    (:mod:`pstopt.sizing.design_table`) that name a ``torque_converter``; the converters are
    looked up in ``catalog``. Vectorised over the rows."""
    converter = table["torque_converter"] if "torque_converter" in table else None
    missing = np.ones(len(table), bool) if converter is None else converter.isna().to_numpy()
    if missing.any():
        where = int(np.flatnonzero(missing)[0])
        raise InputError(
            Problem(
                str(table.index[where]),
                None,
                "torque_converter",
                "not a torque-converter design (it names no converter)",
                table["architecture"].iloc[where],
            )
        )
    names = sorted(set(converter))
    converters = tuple(ConverterCurves.of(catalog.torque_converter(n)) for n in names)
    ratios = gear_ratios(table)
    shifts = table[shift_columns(table)].to_numpy(float)[:, : ratios.shape[1] - 1]
    shifts = np.where(np.isnan(shifts), np.inf, shifts)
    shifts = np.pad(
        shifts, ((0, 0), (0, ratios.shape[1] - 1 - shifts.shape[1])), constant_values=np.inf
    )
    return TcBatch(
        tuple(str(i) for i in table.index),
        ratios,
        shifts,
        table["axle_ratio"].to_numpy(float),
        converters,
        converter.map({n: k for k, n in enumerate(names)}).to_numpy(int),
        tuple(table["architecture"]),
    )


def tc_batch(designs: list[Design], catalog) -> TcBatch:
    """Arrays for a list of torque-converter designs: their designs table
    (:func:`pstopt.sizing.design_table.designs_table`) through :func:`tc_batch_from_table`."""
    return tc_batch_from_table(designs_table(designs, catalog), catalog)


def gear_index(shift_speeds_kmh: np.ndarray, speed_kmh: np.ndarray) -> np.ndarray:
    """0-based range per design and step: how many upshift speeds the |speed| exceeds, (n, T)."""
    return (np.abs(speed_kmh)[None, :, None] > shift_speeds_kmh[:, None, :]).sum(-1)


def evaluate_points(batch: TcBatch, scenario, rows) -> dict:
    """Operating points of designs ``rows`` (all on one converter) at every step, ``(n, T)``.

    ``scenario`` is a :class:`pstopt.simulate.quasistatic.Scenario` (road load, driveline
    efficiencies, engine)."""
    rows = np.atleast_1d(np.arange(len(batch))[rows])
    used = np.unique(batch.converter_index[rows])
    if len(used) != 1:
        raise ValueError("evaluate_points takes designs on one converter")
    tc = batch.converters[int(used[0])]
    load, engine = scenario.load, scenario.engine
    eta_g, eta_a = scenario.driveline.gearbox, scenario.driveline.axle
    demand, w_w = load.wheel_torque_nm[None, :], load.wheel_speed_radps[None, :]
    gear = gear_index(batch.shift_speeds_kmh[rows], load.speed_cmd_kmh)
    ratio = np.take_along_axis(batch.gear_ratios[rows], gear, 1) * batch.axle[rows, None]
    w_t = w_w * ratio
    need = np.maximum(demand, 0.0) / (ratio * eta_g * eta_a)  # turbine torque wanted
    nu, w_p, t_p = tc.operating_point(w_t, need)
    t_t = need
    # Low idle: the engine runs at w_idle, the converter gives its creep torque there.
    w_idle = engine.low_idle_rpm * RPM_TO_RADPS
    idle = w_p < w_idle
    nu_idle = np.minimum(w_t / w_idle, tc.nu_0)
    creep_pump = tc.pump_torque(nu_idle, w_idle)
    nu = np.where(idle, nu_idle, nu)
    w_p = np.where(idle, w_idle, w_p)
    t_p = np.where(idle, creep_pump, t_p)
    t_t = np.where(idle, tc.torque_ratio(nu_idle) * creep_pump, t_t)
    # Lock-up: a rigid coupling through the clutch where the open converter runs fast enough.
    if tc.lockup_nu is not None:
        locked = (
            (gear + 1 >= tc.lockup_min_gear) & (nu >= tc.lockup_nu) & (need > 0.0) & (w_t >= w_idle)
        )
    else:
        locked = np.zeros(w_t.shape, bool)
    w_e = np.where(locked, w_t, w_p)
    t_p = np.where(locked, need / tc.lockup_efficiency, t_p)
    t_t = np.where(locked, need, t_t)
    nu = np.where(locked, 1.0, nu)
    work = np.asarray(getattr(load, "work_power_w", 0.0), float)
    work = np.broadcast_to(work[None, :] if work.ndim else work, w_e.shape)
    # The governor raised for the work hydraulics: where the engine at the converter's speed
    # cannot carry the converter's and the hydraulics' torque, the lowest faster speed that can.
    w_e, t_p, t_t, nu = _raised_for_work(tc, scenario, w_e, t_p, t_t, nu, locked, w_t, work)
    t_e = t_p + work / w_e
    p_e, p_pump, p_t = t_e * w_e, t_p * w_e, t_t * w_t
    delivered = t_t * ratio * eta_g * eta_a
    p_hydro = p_pump - p_t
    losses = np.stack(
        [
            np.where(locked, 0.0, p_hydro),
            np.where(locked, p_hydro, 0.0),
            (1.0 - eta_g) * p_t,
            eta_g * (1.0 - eta_a) * p_t,
        ],
        axis=-1,
    )
    rate = engine_fuel_rate(engine, w_e, t_e, scenario.fuel_table)  # its map, else Willans
    max_torque = scenario.max_engine_torque(w_e)
    with np.errstate(divide="ignore", invalid="ignore"):  # (no torque left above high idle)
        load_fraction = np.where(max_torque > 0.0, t_e / max_torque, np.inf)
    flags = np.stack([t_e > max_torque, w_e > engine.high_idle_rpm * RPM_TO_RADPS], axis=-1)
    return dict(
        gear=gear,
        speed_ratio=nu,
        locked=locked,
        turbine_speed_radps=w_t,
        turbine_torque_nm=t_t,
        engine_speed_radps=w_e,
        pump_torque_nm=t_p,
        engine_torque_nm=t_e,
        engine_power_w=p_e,
        work_power_w=work,
        wheel_power_w=delivered * w_w,
        brake_power_w=(delivered - demand) * w_w,
        fuel_rate_kgps=rate,
        engine_load_fraction=load_fraction,
        losses_w=losses,
        flags=flags,
    )


def _raised_for_work(tc: ConverterCurves, scenario, w_e, t_p, t_t, nu, locked, w_t, work):
    """Engine speed, pump and turbine torque and speed ratio where the engine is raised for the
    work hydraulics (``evaluate_points``): at each open-converter point whose engine torque
    T_P + P_work / w_E exceeds the full-load curve, the lowest speed of a grid from the
    converter's speed to high idle (:data:`GOVERNOR_GRID_POINTS`) at which the engine carries
    the converter at that speed, T_P = s MP(nu) (w / w_ref)^2 with nu = w_T / w (at most nu_0),
    plus the hydraulics; the turbine then gives mu(nu) T_P, more than the demand, and the
    service brakes take the excess (the operator's throttle and brake). Points no grid speed
    helps keep the converter's speed (and stay infeasible)."""
    over = ~locked & (t_p + work / w_e > scenario.max_engine_torque(w_e))
    if not over.any():
        return w_e, t_p, t_t, nu
    e = scenario.engine
    rows = np.nonzero(over)
    w0, wt, pw = w_e[rows], w_t[rows], work[rows]
    high = e.high_idle_rpm * RPM_TO_RADPS
    frac = np.linspace(0.0, 1.0, GOVERNOR_GRID_POINTS)
    w = w0[:, None] + (high - w0[:, None]) * frac[None, :]  # (points, grid)
    nu_w = np.minimum(wt[:, None] / w, tc.nu_0)
    pump = tc.pump_torque(nu_w, w)
    ok = pump + pw[:, None] / w <= scenario.max_engine_torque(w)
    found = ok.any(1)
    pick = ok.argmax(1)
    take = lambda a: np.take_along_axis(a, pick[:, None], 1)[:, 0]  # noqa: E731
    w_e, t_p, t_t, nu = (np.array(a, float) for a in (w_e, t_p, t_t, nu))
    sel = tuple(r[found] for r in rows)
    nu_new = take(nu_w)[found]
    w_e[sel] = take(w)[found]
    t_p[sel] = take(pump)[found]
    t_t[sel] = tc.torque_ratio(nu_new) * t_p[sel]
    nu[sel] = nu_new
    return w_e, t_p, t_t, nu


def reduce_points(points: dict, dt: np.ndarray):
    """Per-design sums (engine +/-, wheel +/-, brake, fuel, the :data:`TC_LOSS_NAMES`), first
    flagged step per reason (-1: never) and maxima (peak efficiency, engine load)."""
    pe, pw, pb = points["engine_power_w"], points["wheel_power_w"], points["brake_power_w"]
    sums = np.column_stack(
        [
            (np.maximum(pe, 0.0) * dt).sum(1),
            (np.minimum(pe, 0.0) * dt).sum(1),
            (np.maximum(pw - pb, 0.0) * dt).sum(1),
            (np.minimum(pw - pb, 0.0) * dt).sum(1),
            (pb * dt).sum(1),
            (points["fuel_rate_kgps"] * dt).sum(1),
            *(points["losses_w"] * dt[None, :, None]).sum(1).T,
        ]
    )
    flags = points["flags"]
    first = np.where(flags.any(1), flags.argmax(1), -1)
    efficiency = instant_efficiency(pw, pe, points["work_power_w"], otherwise=0.0)
    maxima = np.column_stack([efficiency.max(1), points["engine_load_fraction"].max(1)])
    return sums, first, maxima


def _row_groups(batch: TcBatch, chunk: int):
    """Row indices by converter, in chunks of at most ``chunk`` designs."""
    for k in range(len(batch.converters)):
        rows = np.flatnonzero(batch.converter_index == k)
        for s in range(0, len(rows), chunk):
            yield rows[s : s + chunk]


def simulate_tc(batch: TcBatch, scenario, *, chunk: int = CHUNK) -> pd.DataFrame:
    """Score tc-powershift designs on one cycle; one row per design, the columns of
    :func:`pstopt.simulate.quasistatic.simulate_batch` (the hydraulic ones, ``max_dp_bar``,
    ``max_speed1_rpm``, ``max_speed2_rpm``, NaN; the HST/PST losses 0) plus
    ``loss_converter_kj`` and ``loss_lockup_kj``."""
    n, dt = len(batch), scenario.load.dt_s
    sums = np.zeros((n, 6 + len(TC_LOSS_NAMES)))
    first = np.full((n, len(REASONS)), -1)
    maxima = np.zeros((n, 2))
    for rows in _row_groups(batch, chunk):
        sums[rows], first[rows], maxima[rows] = reduce_points(
            evaluate_points(batch, scenario, rows), dt
        )
    return results_frame(batch, scenario, sums, first, maxima)


def results_frame(batch: TcBatch, scenario, sums, first, maxima) -> pd.DataFrame:
    """The per-design results table (:func:`pstopt.simulate.results.results_frame`) from
    :func:`reduce_points`' sums: the HST/PST losses and rotating energy 0 (the converter and
    gearbox inertias are not modelled), the hydraulic maxima NaN, then ``loss_converter_kj`` and
    ``loss_lockup_kj``; the efficiency without the work hydraulics, as every model's."""
    n = len(batch)
    engine_pos, engine_neg, wheel_pos, wheel_neg, brake, fuel = sums[:, :6].T
    tc_losses = dict(zip(TC_LOSS_NAMES, sums[:, 6:].T))
    losses = {name: tc_losses.get(name, np.zeros(n)) for name in LOSS_NAMES}
    losses.update(converter=tc_losses["converter"], lockup=tc_losses["lockup"])
    totals = CycleTotals(
        engine_pos_j=engine_pos,
        engine_neg_j=engine_neg,
        wheel_pos_j=wheel_pos,
        wheel_neg_j=wheel_neg,
        brake_j=brake,
        fuel_kg=fuel,
        work_j=1e3 * work_energy_kj(scenario.load),
        losses_j=losses,
        ring_reversed_s=0.0,
        rotating_j=0.0,
        max_dp_pa=np.nan,
        max_speed1_radps=np.nan,
        max_speed2_radps=np.nan,
        peak_efficiency=maxima[:, 0],
        max_engine_load=maxima[:, 1],
    )
    reasons = reasons_text(first, scenario.load.time_s, REASON_TEXT, REASONS)
    return build_results(
        batch.names,
        batch.architecture,
        totals,
        reasons,
        scenario.engine,
        float(scenario.load.dt_s.sum()),
    )


def trace(batch: TcBatch, scenario, index: int = 0) -> pd.DataFrame:
    """Per-step time trace of one design, the columns of the HST/PST trace that apply
    (``time_s, speed_cmd_kmh, speed_kmh, gear, engine_speed_rpm, engine_power_kw,
    wheel_power_kw, efficiency, engine_torque_nm, fuel_rate_g_per_h``) plus ``speed_ratio``,
    ``locked``, ``turbine_speed_rpm`` and ``turbine_torque_nm``."""
    pts = {k: v[0] for k, v in evaluate_points(batch, scenario, slice(index, index + 1)).items()}
    load = scenario.load
    pe = pts["engine_power_w"]
    pw = pts["wheel_power_w"] - pts["brake_power_w"]
    return pd.DataFrame(
        {
            "time_s": load.time_s,
            "speed_cmd_kmh": load.speed_cmd_kmh,
            "speed_kmh": load.speed_cmd_kmh,
            "gear": pts["gear"] + 1,
            "engine_speed_rpm": pts["engine_speed_radps"] / RPM_TO_RADPS,
            "engine_power_kw": pe / 1e3,
            "wheel_power_kw": pw / 1e3,
            "efficiency": instant_efficiency(pw, pe, pts["work_power_w"]),
            "engine_torque_nm": pts["engine_torque_nm"],
            "fuel_rate_g_per_h": pts["fuel_rate_kgps"] * 3.6e6,
            "speed_ratio": pts["speed_ratio"],
            "locked": pts["locked"],
            "turbine_speed_rpm": pts["turbine_speed_radps"] / RPM_TO_RADPS,
            "turbine_torque_nm": pts["turbine_torque_nm"],
        }
    )


__all__ = [
    "ConverterCurves",
    "TcBatch",
    "tc_batch",
    "tc_batch_from_table",
    "gear_index",
    "evaluate_points",
    "simulate_tc",
    "trace",
]
