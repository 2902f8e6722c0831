"""What the dynamic model runs on, as the arrays its loops read (:mod:`.layout`): the cycle
resampled at the time step, the designs' constants, the shared parameters and the initial
state.

The inertias are the quasi-static model's, from the same objects: the units' from the batch
(``DesignBatch.inertia1_kgm2``/``inertia2_kgm2``, ``units.csv``), the shafts', planetary
members' and wheels' from the scenario's driveline (the vehicle file's ``[inertias]``), the
engine's from the engine file. The parameter set holds no hardware.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from pstopt.domain import DesignBatch, DynamicParams, Engine, Vehicle
from pstopt.errors import InputError, Problem
from pstopt.simulate.dynamic.layout import A, A_FIRST, D, K, P, S, U, WILSON_TERMS, pack
from pstopt.simulate.dynamic.model import make_model
from pstopt.simulate.losses import wilson_terms
from pstopt.simulate.cycles import sample_gears, sample_work_power_w
from pstopt.simulate.engine import NUMPY as ENGINE, friction_per_radps, willans_per_joule
from pstopt.simulate.quasistatic import Driveline, Scenario
from pstopt.units import KMH_TO_MPS, RPM_TO_RADPS

_command = make_model(np.where)[3]  # the controller's displacement commands (numpy)


@dataclass(frozen=True)
class DynamicScenario:
    """What the dynamic model runs on: the cycle's samples, the vehicle, the engine, the gears.

    ``quasistatic`` is the quasi-static :class:`~pstopt.simulate.quasistatic.Scenario` of the
    same cycle, vehicle and engine (for comparisons and the vehicle's limits). Within a sample
    interval the commanded speed is linear; gear is the interval's end sample's, the rolling
    resistance, slope, pull, cargo and work power its first sample's (as
    :func:`cycles.road_load`); without a gear column, the vehicle's shift rule gives the gear.
    """

    time_s: np.ndarray
    speed_mps: np.ndarray
    gear_index: np.ndarray
    rolling_resistance: np.ndarray
    slope: np.ndarray
    pull_n: np.ndarray
    cargo_kg: np.ndarray
    vehicle_mass_kg: float
    rolling_radius_m: float
    gravity_mps2: float
    engine: Engine
    driveline: Driveline
    quasistatic: Scenario
    name: str = "cycle"
    _inputs: dict = field(default_factory=dict, compare=False, repr=False)  # step_inputs cache
    work_power_w: np.ndarray | None = None  # power to the work hydraulics per sample [W]; None: 0

    def __post_init__(self):
        if self.work_power_w is None:
            object.__setattr__(self, "work_power_w", np.zeros(len(self.time_s)))

    @classmethod
    def build(
        cls, cycle: pd.DataFrame, vehicle: Vehicle, engine: Engine, name: str = "cycle"
    ) -> DynamicScenario:
        speed = cycle["speed_kmh"].to_numpy(float) * KMH_TO_MPS
        return cls(
            time_s=cycle["time_s"].to_numpy(float),
            speed_mps=speed,
            gear_index=sample_gears(cycle, vehicle) - 1,
            work_power_w=sample_work_power_w(cycle, name),
            rolling_resistance=cycle["rolling_resistance"].to_numpy(float),
            slope=cycle["slope"].to_numpy(float),
            pull_n=cycle["pull_n"].to_numpy(float),
            cargo_kg=cycle["cargo_kg"].to_numpy(float),
            vehicle_mass_kg=vehicle.mass_kg,
            rolling_radius_m=vehicle.rolling_radius_m,
            gravity_mps2=vehicle.gravity_mps2,
            engine=engine,
            driveline=Driveline.of(vehicle),
            quasistatic=Scenario.build(cycle, vehicle, engine),
            name=name,
        )

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])


@dataclass(frozen=True)
class StepInputs:
    """The cycle resampled at the time step: one row of ``U`` per step (columns
    :data:`.layout.U`)."""

    U: np.ndarray
    gear: np.ndarray  # 0-based gear per step
    event: np.ndarray  # a shift, load change or shuttle change before the step (bool)
    flip: np.ndarray  # the shuttle changes the direction of travel before the step (bool)
    step_interval: np.ndarray  # cycle interval of each step
    interval_len: np.ndarray  # duration of each interval [s]
    t0: np.ndarray  # time at the start of each step [s]
    dt: float


#: Most time steps the dynamic model takes over a cycle: its per-step inputs hold about a
#: hundred bytes a step, so 2e6 steps (120 s at 60 us) is some 200 MB.
MAX_DYNAMIC_STEPS = 2_000_000


def time_step_problem(
    dt, time_s: np.ndarray, params: DynamicParams, where: str = "dt"
) -> Problem | None:
    """What is wrong with ``dt`` [s] as the dynamic model's step on a cycle sampled at ``time_s``
    [s], or None.

    The step must be a finite number > 0 that divides every sample interval of the cycle (the
    model steps through each interval, Section 4), gives at most :data:`MAX_DYNAMIC_STEPS`
    steps over the cycle, and is no longer than the shortest time
    constant of the parameter set's controllers and lags (engine derivative filter, throttle lag
    t_E, anti-windup, swash lags t_1, t_2; Figs. 5-6): sampled slower than that, the discrete
    controller is no longer the model (on paper-120s, 20 ms flags the paper HST over speed, 50 ms
    ends both paper designs infeasible; 10 ms, the default set's limit, agrees within 0.3 %).
    """
    try:
        value = float(dt)
    except (TypeError, ValueError):
        return Problem(where, None, None, "must be a number of seconds", dt)
    if not math.isfinite(value) or value <= 0.0:
        return Problem(where, None, None, "must be a finite number of seconds > 0", dt)
    times = np.asarray(time_s, float)
    lengths = np.diff(times)
    steps = (times[-1] - times[0]) / value
    if steps > MAX_DYNAMIC_STEPS:
        return Problem(
            where,
            None,
            None,
            f"too small: {steps:.3g} steps over the cycle, at most {MAX_DYNAMIC_STEPS:.0e}",
            value,
        )
    sub = np.rint(lengths / value)
    if np.any(sub < 1) or np.any(np.abs(sub * value - lengths) > 1e-9 * np.maximum(lengths, 1.0)):
        return Problem(
            where,
            None,
            None,
            "must divide every sample interval of the cycle "
            f"({lengths.min():g} to {lengths.max():g} s)",
            value,
        )
    limits = {
        "engine derivative filter": params.engine_derivative_filter_s,
        "throttle lag": params.throttle_time_constant_s,
        "anti-windup": params.engine_anti_windup_s,
        "Unit 1 swash lag": params.unit1_time_constant_s,
        "Unit 2 swash lag": params.unit2_time_constant_s,
    }
    name, limit = min(limits.items(), key=lambda item: item[1])
    if value > limit * (1 + 1e-9):
        return Problem(
            where,
            None,
            None,
            f"too large for the dynamic model: at most the shortest "
            f"time constant of parameter set {params.name!r} ({name}, {limit:g} s)",
            value,
        )
    return None


def step_inputs(
    scenario: DynamicScenario, dt: float, lead_s: float = 0.0, shift_time_s: float = 0.0
) -> StepInputs:
    """Per-step commands and conditions; ``dt`` must divide every sample interval of the cycle.

    The gearbox is open for ``shift_time_s`` from each gear change (``U.FREE``). Cached on the
    scenario (the arrays are read-only).
    """
    key = (float(dt), float(lead_s), float(shift_time_s))
    if key not in scenario._inputs:
        scenario._inputs[key] = _step_inputs(scenario, *key)
    return scenario._inputs[key]


def _step_inputs(
    scenario: DynamicScenario, dt: float, lead_s: float, shift_time_s: float
) -> StepInputs:
    t = scenario.time_s
    lengths = np.diff(t)
    sub = np.rint(lengths / dt).astype(np.int64)
    k = np.repeat(np.arange(len(lengths)), sub)
    first = np.repeat(np.cumsum(sub) - sub, sub)
    t0 = t[k] + (np.arange(len(k)) - first) * dt
    # Reverse mirrors forward (as in the quasi-static model): the gearbox's shuttle reverses the
    # wheels, the model runs on the speed along the direction of travel and the grade along it.
    # An interval at rest keeps the direction of the one before, so the shuttle changes over
    # when the next motion starts, from rest.
    v_signed = scenario.speed_mps
    mid = 0.5 * (v_signed[1:] + v_signed[:-1])
    direction = np.where(mid != 0.0, np.sign(mid), np.sign(np.diff(v_signed)))
    for i in range(len(direction)):  # intervals, not time steps
        if direction[i] == 0.0:
            direction[i] = direction[i - 1] if i > 0 else 1.0
    if direction[0] == 0.0:
        direction[0] = 1.0
    dirk = direction[k]
    v = v_signed
    slope_v = np.diff(v) / lengths
    vc = dirk * (v[k] + slope_v[k] * (t0 - t[k]))
    accel = dirk * slope_v[k]
    vlead = np.maximum(dirk * np.interp(t0 + lead_s, t, v), 0.0)
    theta = np.arctan(scenario.slope[k])
    mass = scenario.vehicle_mass_kg + scenario.cargo_kg[k]
    grade = dirk * np.sin(theta)
    still = (vc <= 0.0) & (accel <= 0.0)
    gear = scenario.gear_index[1:][k].copy()
    changes = t0[1:][gear[1:] != gear[:-1]]
    free = np.zeros(len(k), bool)
    for tc in changes:  # a few shifts per cycle, not time steps
        free |= (t0 >= tc - 1e-9) & (t0 < tc + shift_time_s - 1e-9)
    table = pack(
        U,
        {
            "VC": vc,
            "VLEAD": vlead,
            "SIN": grade,
            "COS": np.cos(theta),
            "R": scenario.rolling_resistance[k],
            "PULL": scenario.pull_n[k],
            "MASS": mass,
            "STILL": still,
            "FREE": free,
            "DIR": dirk,
            "PWORK": scenario.work_power_w[k],
        },
        rows=len(k),
    )
    event, flip = np.zeros(len(k), bool), np.zeros(len(k), bool)
    flip[1:] = dirk[1:] != dirk[:-1]
    event[1:] = (
        (gear[1:] != gear[:-1]) | (mass[1:] != mass[:-1]) | (free[1:] != free[:-1]) | flip[1:]
    )
    for array in (table, gear, event, flip, k, lengths, t0):
        array.flags.writeable = False
    return StepInputs(
        U=table,
        gear=gear,
        event=event,
        flip=flip,
        step_interval=k,
        interval_len=lengths,
        t0=t0,
        dt=dt,
    )


#: How an engine-speed schedule given per cycle interval becomes a set speed per time step.
SCHEDULE_MAPPINGS = ("hold", "linear")


@dataclass(frozen=True)
class ScheduleSteps:
    """The engine set speed per design and time step, from a schedule per design and cycle
    interval ``speed_radps`` (n, intervals) [rad/s]: at step k, ``speed[:, lo[k]] + frac[k]
    (speed[:, hi[k]] - speed[:, lo[k]])``. The constant speed of the paper's control is a
    schedule whose rows are constant (every step then gets exactly that speed)."""

    speed_radps: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    frac: np.ndarray
    mapping: str


def schedule_per_interval(
    batch: DesignBatch, scenario: DynamicScenario, schedule=None
) -> np.ndarray:
    """The engine-speed schedule per design and cycle interval, (n, intervals) [rad/s]:
    ``schedule`` as given (a quasi-static control strategy's,
    :attr:`pstopt.simulate.control.ControlRun.engine_speed_radps`), one speed per design (n,)
    held over the cycle, or None: each design's constant ``engine_speed_rpm``."""
    n, intervals = len(batch), len(scenario.time_s) - 1
    if schedule is None:
        schedule = batch.engine_speed_radps
    w = np.asarray(schedule, float)
    if w.ndim == 1 and len(w) == n:
        w = w[:, None]
    if w.ndim != 2 or w.shape[0] != n or w.shape[1] not in (1, intervals):
        raise InputError(
            Problem(
                "engine_speed_schedule",
                None,
                None,
                f"must have shape ({n}, {intervals}): a speed per design and "
                f"interval of {scenario.name} [rad/s], or ({n},)",
                str(w.shape),
            )
        )
    if not np.all(np.isfinite(w)) or np.any(w <= 0.0):
        bad = np.flatnonzero(~(np.isfinite(w) & (w > 0.0)).all(1))[0]
        raise InputError(
            Problem(
                "engine_speed_schedule",
                None,
                batch.names[bad],
                "must be finite speeds > 0 [rad/s]",
                None,
            )
        )
    return np.ascontiguousarray(np.broadcast_to(w, (n, intervals)))


def schedule_steps(
    speed_radps: np.ndarray, inp: StepInputs, time_s: np.ndarray, mapping: str = "hold"
) -> ScheduleSteps:
    """Map a schedule per design and cycle interval (n, intervals) [rad/s] to the time steps.

    ``hold``: each step of interval i gets the interval's speed w_i, as the quasi-static
    scorer assumes it all through the interval (the set speed steps at the interval's start;
    the PID follows with the engine's inertia). ``linear``: linear between the intervals' mid
    times (at the step's mid time; before the first and after the last mid time, the end
    intervals' speeds), a ramp with the same mean that the PID follows more smoothly.
    """
    if mapping not in SCHEDULE_MAPPINGS:
        raise ValueError(
            f"unknown schedule mapping {mapping!r}; use one of {', '.join(SCHEDULE_MAPPINGS)}"
        )
    k = inp.step_interval
    if mapping == "hold":
        lo = hi = np.ascontiguousarray(k, np.int64)
        frac = np.zeros(len(k))
    else:
        t = np.asarray(time_s, float)
        centre = 0.5 * (t[1:] + t[:-1])
        mid = inp.t0 + 0.5 * inp.dt
        last = len(centre) - 1
        i = np.searchsorted(centre, mid, side="right") - 1
        lo = np.clip(i, 0, last).astype(np.int64)
        hi = np.clip(i + 1, 0, last).astype(np.int64)
        span = centre[hi] - centre[lo]
        frac = np.where(hi > lo, (mid - centre[lo]) / np.where(hi > lo, span, 1.0), 0.0)
        frac = np.clip(frac, 0.0, 1.0)
    return ScheduleSteps(np.ascontiguousarray(speed_radps, float), lo, hi, frac, mapping)


def design_constants(
    batch: DesignBatch, driveline: Driveline, brake_reference_radps: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-design constants (columns :data:`.layout.D`; the units' inertias the batch's),
    total gear ratios i_g i_axle, shape ``(n, gears)``, and each design's kinematics per gear
    (columns :data:`.layout.K`), shape ``(n, gears, len(K))``. ``brake_reference_radps`` (n,):
    the engine speed the service brakes' overspeed counts from, the highest set speed of each
    design's schedule (default: its own speed, the paper's control). [rad/s]"""
    if getattr(batch, "poly1", None) is not None or getattr(batch, "poly2", None) is not None:
        raise InputError(
            Problem(
                "loss_models",
                None,
                "form",
                "the dynamic model has the Wilson loss model only",
                "polynomial",
            )
        )
    terms = {}
    for unit, d, loss in (
        (1, batch.displacement1_m3rad, batch.loss1),
        (2, batch.displacement2_m3rad, batch.loss2),
    ):
        values = wilson_terms(d, loss)
        terms.update({f"{name}{unit}": values[:, k] for k, name in enumerate(WILSON_TERMS)})
    design = pack(
        D,
        {
            "D1": batch.displacement1_m3rad,
            "D2": batch.displacement2_m3rad,
            **terms,
            "J1": batch.inertia1_kgm2,
            "J2": batch.inertia2_kgm2,
            "WDES": (
                batch.engine_speed_radps if brake_reference_radps is None else brake_reference_radps
            ),
            "MAX1": batch.max_speed1_radps,
            "MAX2": batch.max_speed2_radps,
        },
        rows=len(batch),
    )
    GR = np.ascontiguousarray(batch.gear_ratios * np.asarray(batch.axle_ratio)[:, None])
    return design, GR, design_kinematics(batch, driveline)


def design_kinematics(batch: DesignBatch, driveline: Driveline) -> np.ndarray:
    """Each design's kinematics per gearbox range (columns :data:`.layout.K`), ``(n, G, len(K))``.

    The units' speed coefficients, the efficiency placement and the layout mode are the
    batch's (as the quasi-static engine's: split gear efficiency where a unit sits behind its
    gear, the planetary's to the power of the planetaries its engine share passes); the
    planetary member a unit hangs on (its speed coefficients the batch's,
    :func:`pstopt.kinematics.batch_kinematics`) spins with the driveline's
    ``planetary_member_kgm2``; members tied to the engine or output shaft are in those shafts'
    inertias.
    """
    coef = batch.speed_coefficients
    link = np.asarray(batch.link_gear, bool)
    eta_split = np.array([driveline.split_gear_1, driveline.split_gear_2])
    member = batch.member_speed_coefficients  # MA1, MB1, MA2, MB2 (batch_kinematics)
    has = batch.member_carries.astype(float)
    mode = np.asarray(batch.layout_mode, float)
    ka1, kb1, ka2, kb2 = (coef[..., c] for c in range(4))
    return _pack_kinematics(
        ka1, kb1, ka2, kb2, member, has, link, eta_split, driveline, batch, mode
    )


def _pack_kinematics(ka1, kb1, ka2, kb2, member, has, link, eta_split, driveline, batch, mode):
    n, G = ka1.shape
    kin = np.zeros((n, G, len(K)))
    j_member = driveline.inertias.planetary_member_kgm2
    cols = {
        "KA1": ka1,
        "KB1": kb1,
        "KA2": ka2,
        "KB2": kb2,
        "MA1": member[..., 0],
        "MB1": member[..., 1],
        "MA2": member[..., 2],
        "MB2": member[..., 3],
        "JM1": has[..., 0] * j_member,
        "JM2": has[..., 1] * j_member,
        "ETL1": np.where(link[..., 0], eta_split[0], 1.0),
        "ETL2": np.where(link[..., 1], eta_split[1], 1.0),
        "ETP1": driveline.planetary ** np.asarray(batch.planetaries)[..., 0].astype(float),
        "ETP2": driveline.planetary ** np.asarray(batch.planetaries)[..., 1].astype(float),
        "MODE": mode,
    }
    for name, value in cols.items():
        kin[..., getattr(K, name)] = value
    # Unit 2's command at standstill (omega_O = 0), by the controller's own rule.
    kin[..., K.X2SIDE] = -1.0
    one = np.ones(n)
    d = pack(
        D, {"D1": batch.displacement1_m3rad, "D2": batch.displacement2_m3rad}, rows=n, fill=0.0
    )
    shared = pack(P, {"B2MAX": 1.0}, fill=0.0)
    for g in range(G):
        _, x2, _ = _command(kin[:, g, :].T, d.T, shared, one, 0.0 * one)
        kin[:, g, K.X2SIDE] = np.where(x2 > 0.0, 1.0, -1.0)
    return kin


def shared_parameters(params: DynamicParams, scenario: DynamicScenario, dt: float) -> np.ndarray:
    """The parameters every design shares (columns :data:`.layout.P`), SI units; the inertias
    the engine's and the driveline's (the vehicle file's ``[inertias]``)."""
    e, dl = scenario.engine, scenario.driveline
    j = dl.inertias
    return pack(
        P,
        {
            "JE": e.inertia_kgm2,
            "JIN": j.input_shaft_kgm2,
            "JS": j.output_shaft_kgm2,
            "JW": j.wheels_kgm2,
            "R": scenario.rolling_radius_m,
            "G": scenario.gravity_mps2,
            "KF": friction_per_radps(e),  # Eq. (14) per rad/s [N m s/rad]
            "CURVE_BRAKE": float(params.curve_is_brake),
            "EKP": params.engine_kp,
            "EKI": params.engine_ki,
            "EKD": params.engine_kd,
            "ETD": params.engine_derivative_filter_s,
            "EAW": params.engine_anti_windup_s,
            "SKP": params.speed_kp,
            "SKI": params.speed_ki,
            "B2MAX": params.max_unit2_pumping,
            "AS0": params.anti_stall_start,
            "AS1": params.anti_stall_full,
            "AS2": params.anti_stall_floor,
            "HOLD": params.brake_hold_fraction,
            "BMAX": params.brake_max_fraction,
            "BFB": params.brake_feedback_per_s,
            "BDB": params.brake_deadband_mps,
            "VSTOP": params.standstill_speed_mps,
            "CA": params.volume_a_m3 / params.bulk_modulus_pa,
            "CB": params.volume_b_m3 / params.bulk_modulus_pa,
            "PR": params.relief_pressure_pa,
            "KR": params.relief_coefficient,
            "PC": params.charge_pressure_pa,
            "KC": params.charge_coefficient,
            "WEPS": params.friction_sign_speed_radps,
            "EOS0": params.engine_overspeed_start,
            "EOS1": params.engine_overspeed_full,
            "RELMAX": params.relief_max_time_s,
            "TRKERR": params.tracking_error_mps,
            "TRKTIME": params.tracking_time_s,
            "DROOP": params.engine_droop,
            "OVLTIME": params.overload_time_s,
            "ETA_G": dl.gearbox,
            "ETA_A": dl.axle,
            "IDLE": e.low_idle_rpm * RPM_TO_RADPS,
            "DT": dt,
            "FUEL": willans_per_joule(e),
            "MAP": 0.0 if e.fuel_map is None else 1.0,
            # exact first-order lags over one step: x += (target - x) (1 - exp(-dt / tau))
            "F1": np.exp(-dt / params.unit1_time_constant_s),
            "F2": np.exp(-dt / params.unit2_time_constant_s),
            "FTD": np.exp(-dt / params.engine_derivative_filter_s),
            "FTE": np.exp(-dt / params.throttle_time_constant_s),
        },
    )


def initial_state(
    design: np.ndarray, kin0: np.ndarray, shared: np.ndarray, xp, fp, w_start: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """States (:data:`.layout.S`) and accumulators (:data:`.layout.A`) at the start: the
    vehicle at rest, the engine at its set speed of the first step ``w_start`` (n,) [rad/s]
    with the throttle that holds it there unloaded
    (its friction, Eq. 14), both lines at the charge pressure, the displacements the controller
    commands at standstill in the first gear's layout ``kin0`` (:data:`.layout.K`, ``(n,
    len(K))``; the HST and the paper's PST: Unit 2 at full motoring displacement, Unit 1 at zero,
    the sequential control's start), power directions of a drive (Unit 1 absorbing, Unit 2
    delivering, the engine supplying), the reasons' first times at -1 (never)."""
    n = design.shape[0]
    w = np.asarray(w_start, float)
    friction = ENGINE.friction_torque(shared[P.KF], w)
    full = ENGINE.full_load_torque(xp, fp, w) + (friction if shared[P.CURVE_BRAKE] > 0.5 else 0.0)
    thr = np.clip(friction / np.maximum(full, 1.0), 0.0, 1.0)
    b1, b2, _ = _command(kin0.T, design.T, shared, w, 0.0 * w)
    state = pack(
        S,
        {
            "WE": w,
            "V": 0.0,
            "PA": shared[P.PC],
            "PB": shared[P.PC],
            "B1": b1,
            "B2": b2,
            "THR": thr,
            "IE": thr,
            "WF": w,
            "XI": 0.0,
            "ABS1": 1.0,
            "ABS2": 0.0,
            "SUP1": 1.0,
            "SUP2": 1.0,
            "EG": shared[P.ETA_G] * shared[P.ETA_A],
            "TREL": 0.0,
            "TTRK": 0.0,
            "TOVL": 0.0,
            "ALIVE": 1.0,
            "FDRIVE": 0.0,
            "SLIP": 0.0,
        },
        rows=n,
    )
    first_times = {name: -1.0 for name in A._fields[A_FIRST:]}
    acc = pack(A, {"MINWE": np.inf, "MINP": np.inf, "ASMIN": 1.0, **first_times}, rows=n, fill=0.0)
    return state, acc
