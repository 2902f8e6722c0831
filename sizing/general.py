"""Sizing norms for any architecture: every unit's speed and torque over the operating envelope.

The paper sizes its two layouts with Eqs. (3)-(11); with the kinematics of
:mod:`pstopt.kinematics` the same norms hold for every layout of ``catalog/data/architectures``:

- **Speed norm** (Eqs. 3, 8, 10): a unit turns at ``n_u = s_u (alpha_u n_E + beta_u n_O)``,
  ``s_u`` its link factor (the split ratio, its inverse, or 1) and ``(alpha_u, beta_u)`` its
  shaft's coefficients, which only the planetary ratios set. Linear in the output speed
  ``n_O``, its largest magnitude in gear g lies at a corner of the envelope: standstill
  (``n_O = 0``) or the gear's top speed (``n_O = v_g i_g / r``: ``v_1 = v_shift``, ``v_2 =
  v_max``, Eq. 2), at the design's engine speed, with gear g's layout (multi-mode). So
  ``s_u <= n_max / max|shaft speed|``.
- **Torque norm** (Eqs. 4, 5, 9, 11): by the lossless torque map ``T_E = a1 T1 + a2 T2``,
  ``T_O = -(b1 T1 + b2 T2)``, ``T_u = tau_u / s_u`` with ``tau = S^-1 (T_E, -T_O)``, ``S``
  the shaft coefficients. Two load cases: the Table 2 load of gear g at standstill (``T_E =
  0``: a lossless transmission at standstill takes no engine power; ``T_O = M_g / (i_g eta_g
  eta_axle)``, M_III in gear 1, M_I in gear 2, as Eqs. 4 and 9 pair them), met when ``|T_u| <=
  dp_max D_u eta_u``; and the rated engine torque ``P_E / omega_E`` with the output free of
  torque (``T_O = 0``, as Eq. 5 loads the HST's Unit 1), met when ``|T_u| eta_u <= dp_max D_u``
  (efficiency in the numerator, as Eqs. 5 and 11 print it), for the units that turn with the
  engine (``alpha_u != 0``: they absorb its torque, Eq. 5's pump, Eq. 11's ring); a unit that
  turns with the output only is loaded by the output torque, whose worst case is Table 2's. ``eta_u`` is the unit's torque
  efficiency, times its split gear's where it has one and the planetary's per planetary its
  shaft belongs to (Table 1: Eq. 9's eta_t2 eta_g2, Eq. 11's eta_g1 eta_o eta_t1). So
  ``s_u >= |tau_u| / (dp_max D_u eta_u)`` and ``>= |tau_u| eta_u / (dp_max D_u)``.

The speed norm bounds ``s_u`` from above, the torque norm from below: each split ratio gets
an interval (:func:`split_ratio_bounds`; ``n_u = n_shaft / ratio`` turns it round), independent
of the other split ratio. A unit linked without ratio (the HST, a multi-mode's hydrostatic
range) bounds the gear ratio instead (:func:`direct_bounds`: Eqs. 3-4) or the engine speed and
its displacement (Eq. 5).

For the paper's layouts these are Eqs. (3)-(5) and (8)-(11) term by term (with Eq. 10 also at
each gear's top speed where the ring runs backwards, as ``pstopt size`` does). :func:`check` evaluates every norm of complete
designs; :func:`mechanical_points` gives the vehicle speeds where a unit stands still.

The same split-ratio norms compiled (:func:`fits`, numba): many designs against many
candidate planetary ratios at once, from the shaft coefficients of each candidate
(:func:`coefficient_table`, exactly :func:`unit_shaft_coefficients`' solve) and the terms of
:func:`shaft_loads`, :func:`factor_bounds` and :func:`split_ratio_bounds` in their own order of
operations, so every interval end is the numpy one bit for bit (:func:`split_intervals`, for
the tests) and every answer the numpy test's; the general decoder of
:mod:`pstopt.sizing.decode` asks it whether a candidate leaves every split ratio an interval.

Vectorised numpy (and the compiled check); SI units: speeds [rad/s], torques [N m],
displacements [m^3/rad].
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from pstopt.domain import Architecture, Layout, UnitLink, Vehicle
from pstopt.kinematics import on_planetary, shaft_speeds
from pstopt.sizing.loads import GearTorques

#: The split gear efficiency (Table 1) of each split ratio variable.
SPLIT_GEAR_EFFICIENCY = {"split_ratio_1": "split_gear_1", "split_ratio_2": "split_gear_2"}
#: Each unit's torque efficiency (Table 1).
UNIT_EFFICIENCY = ("unit1_torque", "unit2_torque")


def gear_top_speeds(vehicle: Vehicle, n_gears: int = 2) -> tuple[float, ...]:
    """Each gear's top vehicle speed: v_shift in the low gear, v_max in the last. [m/s]"""
    return (vehicle.shift_speed_mps,) * (n_gears - 1) + (vehicle.max_speed_mps,)


def gear_wheel_torques(torques: GearTorques, n_gears: int = 2) -> tuple[float, ...]:
    """Each gear's Table 2 wheel torque: M_III in the low gear, M_I in the last. [N m]"""
    return (torques.low,) * (n_gears - 1) + (torques.high,)


def link_factor(link: UnitLink, ratios: dict):
    """``s`` of n_unit = s n_shaft: the ratio, its inverse, or 1. [-]"""
    if link.ratio is None:
        return 1.0
    r = np.asarray(ratios[link.ratio], float)
    return r if link.multiply else 1.0 / r


def unit_efficiency(vehicle: Vehicle, layout: Layout, unit: int) -> float:
    """eta_u of the torque norms: the unit's torque efficiency, its split gear's, and the
    planetary's per planetary its shaft belongs to (Eqs. 4, 5, 9, 11). [-]"""
    eff = vehicle.efficiency
    link = (layout.unit1, layout.unit2)[unit]
    eta = getattr(eff, UNIT_EFFICIENCY[unit])
    if link.ratio is not None:
        eta *= getattr(eff, SPLIT_GEAR_EFFICIENCY[link.ratio])
    if on_planetary(link):
        eta *= eff.planetary ** len(layout.planetaries)
    return eta


@dataclass(frozen=True)
class ShaftLoads:
    """One unit's shaft in one gear: speeds at the envelope's corners and torques in the load
    cases, before the unit's link factor (``n_u = s |speed|``, ``T_u = torque / s``)."""

    link: UnitLink
    efficiency: float  # eta_u [-]
    alpha: np.ndarray  # shaft speed coefficient of n_E [-]
    beta: np.ndarray  # shaft speed coefficient of n_O [-]
    speed_standstill: np.ndarray  # |shaft speed| at n_O = 0 [rad/s]
    speed_top: np.ndarray  # |shaft speed| at the gear's top speed [rad/s]
    torque_wheel: np.ndarray  # |tau| in the gear's Table 2 load at standstill [N m]
    torque_engine: np.ndarray  # |tau| at the rated engine torque, output held (0 for a
    # unit not turning with the engine) [N m]

    @property
    def speed(self):
        """Largest |shaft speed| in the gear. [rad/s]"""
        return np.maximum(self.speed_standstill, self.speed_top)


def shaft_loads(
    arch: Architecture,
    vehicle: Vehicle,
    torques: GearTorques,
    ratios: dict,
    gear_ratios,
    engine_speed,
) -> list[tuple[ShaftLoads, ShaftLoads]]:
    """Per gear, both units' :class:`ShaftLoads`.

    Parameters
    ----------
    arch : Architecture
    vehicle : pstopt.domain.Vehicle
    torques : GearTorques
        Table 2 wheel torques (:func:`pstopt.sizing.loads.gear_torques`). [N m]
    ratios : dict of str to array_like
        The planetary ratios the layouts use (``planetary_ratio``, ``planetary_ratio_2``). [-]
    gear_ratios : sequence of array_like
        Overall ratio of each gear, i_low, i_high of Eq. (2). [-]
    engine_speed : array_like
        The design's engine speed n_E. [rad/s]
    """
    n_gears = len(gear_ratios)
    tops, wheel = gear_top_speeds(vehicle, n_gears), gear_wheel_torques(torques, n_gears)
    eff = vehicle.efficiency
    t_rated = vehicle.rated_power_w / vehicle.rated_speed_radps
    w_e = np.asarray(engine_speed, float)
    out = []
    for g in range(n_gears):
        layout = arch.layout(g)
        (a1, b1), (a2, b2) = unit_shaft_coefficients(layout, ratios)
        det = a1 * b2 - a2 * b1
        n_top = tops[g] * np.asarray(gear_ratios[g], float) / vehicle.rolling_radius_m
        t_out = wheel[g] / (np.asarray(gear_ratios[g], float) * eff.gearbox * eff.axle)
        # tau = S^-1 (T_E, -T_O): wheel case (0, T_O), engine case (T_rated, 0)
        wheel_tau = (a2 * t_out / det, -a1 * t_out / det)
        engine_tau = (b2 * t_rated / det, -b1 * t_rated / det)
        pair = []
        for u, (a, b) in enumerate(((a1, b1), (a2, b2))):
            pair.append(
                ShaftLoads(
                    (layout.unit1, layout.unit2)[u],
                    unit_efficiency(vehicle, layout, u),
                    a,
                    b,
                    np.abs(a * w_e),
                    np.abs(a * w_e + b * n_top),
                    np.abs(wheel_tau[u]),
                    np.where(np.abs(a) > 1e-12 * np.abs(b), np.abs(engine_tau[u]), 0.0) + 0 * w_e,
                )
            )
        out.append(tuple(pair))
    return out


def unit_shaft_coefficients(layout: Layout, ratios: dict):
    """``((alpha1, beta1), (alpha2, beta2))`` of both units' shafts (:func:`shaft_speeds`),
    solved once per distinct set of planetary ratios (the candidates are tooth sets). [-]"""
    names = sorted(_planetary_ratios(layout))
    if not names:
        speeds = shaft_speeds(layout, {})
        return speeds[layout.unit1.shaft], speeds[layout.unit2.shaft]
    arrays = np.broadcast_arrays(*[np.asarray(ratios[k], float) for k in names])
    shape = arrays[0].shape
    key = arrays[0].ravel() + (1j * arrays[1].ravel() if len(arrays) > 1 else 0)
    distinct, inverse = np.unique(key, return_inverse=True)
    parts = (distinct.real, distinct.imag)
    speeds = shaft_speeds(layout, {k: parts[j] for j, k in enumerate(names)})
    inverse = inverse.ravel()
    return tuple(
        tuple(c[inverse].reshape(shape) for c in speeds[link.shaft])
        for link in (layout.unit1, layout.unit2)
    )


def _planetary_ratios(layout: Layout) -> set:
    return {
        "planetary_ratio" if p == "planetary" else "planetary_ratio_2"
        for p, _ in layout.planetaries
    }


def factor_bounds(load: ShaftLoads, vehicle: Vehicle, displacement, max_speed):
    """Bounds on a unit's link factor s in one gear, with the rule of each:
    ``([(low, rule), ...], [(high, rule)])``. [-]"""
    dp, d = vehicle.max_dp_pa, np.asarray(displacement, float)
    with np.errstate(divide="ignore"):
        high = np.asarray(max_speed, float) / load.speed
    lows = [
        (load.torque_wheel / (dp * d * load.efficiency), "torque norm, Table 2 load"),
        (load.torque_engine * load.efficiency / (dp * d), "torque norm, rated engine torque"),
    ]
    return lows, [(high, "speed norm")]


def split_ratio_bounds(
    arch: Architecture,
    vehicle: Vehicle,
    torques: GearTorques,
    ratios: dict,
    gear_ratios,
    engine_speed,
    displacement,
    max_speed,
) -> dict:
    """Each split ratio's interval from the speed and torque norms, with the rules.

    ``displacement``, ``max_speed``: per unit (Unit 1, Unit 2) [m^3/rad], [rad/s], arrays.
    Returns ``{ratio: (lows, highs)}``, each a list of ``(value, rule)``; the interval is
    ``[max lows, min highs]``. Every gear whose layout gears a unit through the ratio adds its
    bounds (rules name the unit and the gear).
    """
    out: dict = {}
    for g, pair in enumerate(
        shaft_loads(arch, vehicle, torques, ratios, gear_ratios, engine_speed)
    ):
        for u, load in enumerate(pair):
            ratio = load.link.ratio
            if ratio is None:
                continue
            lows, highs = factor_bounds(load, vehicle, displacement[u], max_speed[u])
            where = f"Unit {u + 1}, gear {g + 1}"
            lo, hi = out.setdefault(ratio, ([], []))
            with np.errstate(divide="ignore"):
                if load.link.multiply:
                    lo += [(v, f"{rule} ({where})") for v, rule in lows]
                    hi += [(v, f"{rule} ({where})") for v, rule in highs]
                else:  # n_unit = n_shaft / ratio: bounds swap
                    lo += [(1.0 / v, f"{rule} ({where})") for v, rule in highs]
                    hi += [(1.0 / v, f"{rule} ({where})") for v, rule in lows]
    return out


def interval(bounds) -> tuple[np.ndarray, np.ndarray]:
    """``(max lows, min highs)`` of :func:`split_ratio_bounds`'s ``(lows, highs)``."""
    lows, highs = bounds
    return (
        np.maximum.reduce(np.broadcast_arrays(*[v for v, _ in lows])),
        np.minimum.reduce(np.broadcast_arrays(*[v for v, _ in highs])),
    )


@dataclass(frozen=True)
class DirectBounds:
    """What units linked without a ratio (in a layout without planetary) ask of the others:
    per gear, bounds on the overall ratio i_g (Eqs. 3-4); a cap on the engine speed (a unit on
    the engine shaft); and the smallest displacement per unit (Eq. 5). Each with its rules."""

    gear_lows: tuple  # per gear: [(value, rule), ...] on i_g [-]
    gear_highs: tuple
    engine_speed_caps: list  # [(value [rad/s], rule)]
    min_displacement: tuple  # per unit: [(value [m^3/rad], rule)]


def direct_bounds(
    arch: Architecture,
    vehicle: Vehicle,
    torques: GearTorques,
    displacement,
    max_speed,
    n_gears: int = 2,
) -> DirectBounds:
    """:class:`DirectBounds` of an architecture; ``displacement``, ``max_speed`` per unit
    [m^3/rad], [rad/s]."""
    eff, dp = vehicle.efficiency, vehicle.max_dp_pa
    tops, wheel = gear_top_speeds(vehicle, n_gears), gear_wheel_torques(torques, n_gears)
    t_rated = vehicle.rated_power_w / vehicle.rated_speed_radps
    lows, highs = tuple([] for _ in range(n_gears)), tuple([] for _ in range(n_gears))
    caps, smallest = [], ([], [])
    for g in range(n_gears):
        layout = arch.layout(g)
        links = (layout.unit1, layout.unit2)
        if all(link.ratio is not None for link in links):
            continue
        if layout.planetaries:
            raise ValueError(
                f"{arch.name}: a unit without ratio in a layout with a planetary "
                "is not supported by the general decoder"
            )
        speeds = shaft_speeds(layout, {})
        (a1, b1), (a2, b2) = (tuple(float(x) for x in speeds[link.shaft]) for link in links)
        det = a1 * b2 - a2 * b1
        wheel_c, engine_c = (a2 / det, -a1 / det), (b2 / det, -b1 / det)  # tau per T_O, T_E
        for u, link in enumerate(links):
            if link.ratio is not None:
                continue
            a, b = (a1, b1) if u == 0 else (a2, b2)
            eta, where = unit_efficiency(vehicle, layout, u), f"Unit {u + 1}, gear {g + 1}"
            if a:
                caps.append((np.asarray(max_speed[u], float) / abs(a), f"Unit {u + 1} max speed"))
            if b:  # |a n_E + b v i / r| <= n_max at the top speed: i <= (n_max - |a| n_E) r / |b| v
                if a:
                    raise ValueError(f"{arch.name}: unit {u + 1} on a shaft mixing n_E and n_O")
                highs[g].append(
                    (
                        np.asarray(max_speed[u], float)
                        * vehicle.rolling_radius_m
                        / (abs(b) * tops[g]),
                        f"speed norm Eq. (3) ({where})",
                    )
                )
            if wheel_c[u]:
                lows[g].append(
                    (
                        abs(wheel_c[u])
                        * wheel[g]
                        / (dp * np.asarray(displacement[u], float) * eta * eff.gearbox * eff.axle),
                        f"torque norm Eq. (4) ({where})",
                    )
                )
            if engine_c[u]:
                smallest[u].append(
                    (
                        abs(engine_c[u]) * t_rated * eta / dp,
                        f"Unit {u + 1}: displacement below Eq. (5)",
                    )
                )
    return DirectBounds(lows, highs, caps, smallest)


def check(
    arch: Architecture,
    vehicle: Vehicle,
    torques: GearTorques,
    ratios: dict,
    gear_ratios,
    engine_speed,
    displacement,
    max_speed,
) -> dict:
    """Every norm of complete designs as a relative excess (<= 0: met), by name.

    ``ratios``: every ratio variable the architecture uses (arrays); ``displacement``,
    ``max_speed`` per unit. Names: ``unit<u> speed, gear <g>``, ``unit<u> torque (Table 2),
    gear <g>``, ``unit<u> torque (rated engine), gear <g>``.
    """
    dp = vehicle.max_dp_pa
    out = {}
    for g, pair in enumerate(
        shaft_loads(arch, vehicle, torques, ratios, gear_ratios, engine_speed)
    ):
        for u, load in enumerate(pair):
            s = link_factor(load.link, ratios)
            cap = dp * np.asarray(displacement[u], float)
            out[f"unit{u + 1} speed, gear {g + 1}"] = s * load.speed / max_speed[u] - 1
            out[f"unit{u + 1} torque (Table 2), gear {g + 1}"] = (
                load.torque_wheel / s / (cap * load.efficiency) - 1
            )
            out[f"unit{u + 1} torque (rated engine), gear {g + 1}"] = (
                load.torque_engine / s * load.efficiency / cap - 1
            )
    return out


def mechanical_points(
    arch: Architecture, vehicle: Vehicle, ratios: dict, gear_ratios, engine_speed
) -> np.ndarray:
    """Vehicle speed at which each unit stands still, per gear: ``(..., gears, 2)`` [m/s].

    A unit stops where ``alpha n_E + beta n_O = 0``, ``n_O = -alpha n_E / beta``, at ``v = n_O
    r / i_g``; NaN where it has none while the vehicle moves forward (a unit on the output
    shaft stops only at standstill). For the paper's PST, Unit 1's is Eq. (7)'s full mechanical point
    ``v = (1 + i_o) n_E r / i_g``.
    """
    points = []
    for g in range(len(gear_ratios)):
        layout = arch.layout(g)
        pair = []
        for a, b in unit_shaft_coefficients(layout, ratios):
            with np.errstate(divide="ignore", invalid="ignore"):
                n_o = np.where(
                    np.abs(b) > 1e-12,
                    -a * np.asarray(engine_speed, float) / np.where(np.abs(b) > 1e-12, b, 1.0),
                    np.nan,
                )
                v = n_o * vehicle.rolling_radius_m / np.asarray(gear_ratios[g], float)
            pair.append(np.where(v > 0, v, np.nan))
        points.append(np.stack(np.broadcast_arrays(*pair), axis=-1))
    return np.stack(np.broadcast_arrays(*points), axis=-2)


# --- the split-ratio norms compiled: many designs against many planetary ratios at once ------


@dataclass(frozen=True)
class SplitNorms:
    """The terms of :func:`split_ratio_bounds` (and of the mechanical points' check) that do not
    depend on the design, as arrays for :func:`fits`: per gear g and unit u, which split ratio
    gears the unit (-1: none), whether the unit turns at the shaft's speed times it, whether it
    hangs on a planetary position, its eta_u; per gear its layout (an index into the distinct
    ``layouts``), top speed and Table 2 wheel torque."""

    layouts: tuple  # the distinct layouts of the gears
    layout_of_gear: np.ndarray  # (G,) index into ``layouts``
    ratio_of: np.ndarray  # (G, 2) 0: split_ratio_1, 1: split_ratio_2, -1: none
    multiply: np.ndarray  # (G, 2) n_unit = n_shaft * ratio (else / ratio)
    planet: np.ndarray  # (G, 2) the unit on a planetary position
    efficiency: np.ndarray  # (G, 2) eta_u [-]
    top_speed: np.ndarray  # (G,) v_g [m/s]
    wheel_torque: np.ndarray  # (G,) Table 2 wheel torque [N m]
    constants: np.ndarray  # r [m], eta_gearbox, eta_axle, rated torque [N m], dp_max [Pa]


#: Split ratio variables in :class:`SplitNorms` order.
SPLIT_RATIOS = ("split_ratio_1", "split_ratio_2")


def split_norms(
    arch: Architecture, vehicle: Vehicle, torques: GearTorques, n_gears: int = 2
) -> SplitNorms:
    """:class:`SplitNorms` of an architecture (the constants of :func:`shaft_loads` and
    :func:`factor_bounds`, computed as they compute them)."""
    layouts, of_gear = [], []
    for g in range(n_gears):
        layout = arch.layout(g)
        if not any(layout is x for x in layouts):
            layouts.append(layout)
        of_gear.append(next(k for k, x in enumerate(layouts) if x is layout))
    ratio_of, multiply = np.full((n_gears, 2), -1), np.zeros((n_gears, 2), bool)
    planet, eta = np.zeros((n_gears, 2), bool), np.zeros((n_gears, 2))
    for g in range(n_gears):
        layout = arch.layout(g)
        for u, link in enumerate((layout.unit1, layout.unit2)):
            ratio_of[g, u] = SPLIT_RATIOS.index(link.ratio) if link.ratio is not None else -1
            multiply[g, u] = link.multiply
            planet[g, u] = on_planetary(link)
            eta[g, u] = unit_efficiency(vehicle, layout, u)
    eff = vehicle.efficiency
    return SplitNorms(
        tuple(layouts),
        np.array(of_gear),
        ratio_of,
        multiply,
        planet,
        eta,
        np.array(gear_top_speeds(vehicle, n_gears)),
        np.array(gear_wheel_torques(torques, n_gears)),
        np.array(
            [
                vehicle.rolling_radius_m,
                eff.gearbox,
                eff.axle,
                vehicle.rated_power_w / vehicle.rated_speed_radps,
                vehicle.max_dp_pa,
            ]
        ),
    )


def coefficient_table(norms: SplitNorms, ratios: dict) -> np.ndarray:
    """Both units' shaft coefficients in each distinct layout for the planetary ratios
    ``ratios`` (arrays that broadcast to shape S; Willis, Eq. 6): shape S + (layouts, 4),
    (alpha1, beta1, alpha2, beta2), exactly :func:`unit_shaft_coefficients`'s (a layout
    without planetary: constants). [-]"""
    shape = np.broadcast_shapes(*(np.shape(v) for v in ratios.values())) if ratios else ()
    out = np.empty(shape + (len(norms.layouts), 4))
    for k, layout in enumerate(norms.layouts):
        (a1, b1), (a2, b2) = unit_shaft_coefficients(layout, ratios)
        for j, c in enumerate((a1, b1, a2, b2)):
            out[..., k, j] = c
    return out


def fits(
    norms: SplitNorms,
    coefficients,
    group,
    design,
    gear_ratios,
    need,
    displacement,
    max_speed,
    engine_speed,
    low,
    high,
    *,
    mechanical_point: bool = False,
    tolerance: float = 0.0,
    first: bool = False,
) -> np.ndarray:
    """For elements e (a design with its overall gear ratios) and candidates k (a set of
    planetary ratios, through ``coefficients``), whether every split ratio has a value inside
    its speed and torque norms (:func:`split_ratio_bounds`: Eqs. 8-11 for the paper's PST) and
    within ``[low, high]`` and (``mechanical_point``) no unit on a planetary stops within a
    gear (:func:`mechanical_points`, Eq. 7 generalised, as reached within the relative
    ``tolerance``): the same arithmetic as those functions, compiled.

    Parameters
    ----------
    coefficients : numpy.ndarray, shape (P, K, layouts, 4)
        :func:`coefficient_table` of the candidate ratios, per group p of elements.
    group, design : numpy.ndarray of int, shape (E,)
        Each element's group (into ``coefficients``) and design (into the unit arrays).
    gear_ratios : numpy.ndarray, shape (E, G)
        Overall ratio of each gear, i_g of Eq. (2). [-]
    need : numpy.ndarray of bool, shape (E,)
        False: the element is not judged (False).
    displacement, max_speed : numpy.ndarray, shape (R, 2)
        Per design and unit [m^3/rad], [rad/s]; ``engine_speed`` shape (R,) [rad/s].
    low, high : sequence of 2 floats
        The study's bounds of split_ratio_1 and split_ratio_2. [-]
    first : bool
        True: whether *some* candidate fits, shape (E,) (stops at the first that does);
        False: each candidate, shape (E, K).
    """
    norms_args = (
        norms.layout_of_gear.astype(np.int64),
        norms.ratio_of.astype(np.int64),
        norms.multiply,
        norms.planet,
        norms.efficiency,
        norms.top_speed,
        norms.wheel_torque,
        norms.constants,
    )
    out = _fits_kernel(
        *_element_args(coefficients, group, design, gear_ratios),
        _array(need, np.bool_),
        *_design_args(displacement, max_speed, engine_speed),
        *norms_args,
        np.array(low, float),
        np.array(high, float),
        norms.top_speed * (1 - tolerance),
        bool(mechanical_point),
        bool(first),
    )
    return out[:, 0] if first else out


def split_intervals(
    norms: SplitNorms,
    coefficients,
    group,
    design,
    gear_ratios,
    displacement,
    max_speed,
    engine_speed,
) -> np.ndarray:
    """The intervals :func:`fits` tests, compiled: per element and candidate each split ratio's
    ``(max lows, min highs)`` of :func:`split_ratio_bounds` (:func:`interval`), shape
    (E, K, 2, 2), NaN where either is NaN or the ratio is not used (arguments as :func:`fits`)."""
    return _intervals_kernel(
        *_element_args(coefficients, group, design, gear_ratios),
        *_design_args(displacement, max_speed, engine_speed),
        norms.layout_of_gear.astype(np.int64),
        norms.ratio_of.astype(np.int64),
        norms.multiply,
        norms.efficiency,
        norms.top_speed,
        norms.wheel_torque,
        norms.constants,
    )


def _array(a, dtype):
    """``a`` as the kernels take it: C-contiguous and writeable (one compiled signature)."""
    return np.require(a, dtype, ("C_CONTIGUOUS", "WRITEABLE"))


def _element_args(coefficients, group, design, gear_ratios):
    return (
        _array(coefficients, float),
        _array(group, np.int64),
        _array(design, np.int64),
        _array(gear_ratios, float),
    )


def _design_args(displacement, max_speed, engine_speed):
    return (_array(displacement, float), _array(max_speed, float), _array(engine_speed, float))


@numba.njit(error_model="numpy", cache=True)
def _speed_bound(a, b, w, n_top, n_max):
    """A unit's speed norm on its link factor, :func:`factor_bounds`' high: ``n_max`` over the
    largest |shaft speed| of :func:`shaft_loads` (standstill, top speed; NaN carried)."""
    standstill = abs(a * w)
    top = abs(a * w + b * n_top)
    if standstill != standstill or top != top:
        return np.nan
    return n_max / (standstill if standstill >= top else top)


@numba.njit(error_model="numpy", cache=True)
def _torque_bounds(u, a1, b1, a2, b2, det, t_out, t_rated, w, cap, cap_eta, eta):
    """Unit ``u``'s torque norms on its link factor, :func:`factor_bounds`' lows (Table 2 load,
    rated engine torque), from :func:`shaft_loads`' torques; ``cap`` = dp_max D_u and
    ``cap_eta`` = dp_max D_u eta_u as :func:`factor_bounds` forms them."""
    if u == 0:
        a, b = a1, b1
        tau_w = abs(a2 * t_out / det)
        tau_e = abs(b2 * t_rated / det)
    else:
        a, b = a2, b2
        tau_w = abs(-a1 * t_out / det)
        tau_e = abs(-b1 * t_rated / det)
    if not abs(a) > 1e-12 * abs(b):
        tau_e = 0.0
    tau_e = tau_e + 0 * w
    return tau_w / cap_eta, tau_e * eta / cap


@numba.njit(error_model="numpy", cache=True)
def _gear_terms(gears, e, tops, wheel, r, eta_gearbox, eta_axle, n_top, t_out):
    """n_O at each gear's top speed and the output torque of its Table 2 load
    (:func:`shaft_loads`) for element ``e``, into ``n_top`` and ``t_out``."""
    for g in range(gears.shape[1]):
        n_top[g] = tops[g] * gears[e, g] / r
        t_out[g] = wheel[g] / (gears[e, g] * eta_gearbox * eta_axle)


@numba.njit(error_model="numpy", cache=True)
def _used_ratios(ratio_of):
    """Which of the two split ratios any gear's unit is linked by (``ratio_of`` >= 0)."""
    used = np.zeros(2, np.bool_)
    for g in range(ratio_of.shape[0]):
        for u in range(2):
            if ratio_of[g, u] >= 0:
                used[ratio_of[g, u]] = True
    return used


@numba.njit(error_model="numpy", inline="always")
def _same_element(e, before, design, gears) -> bool:
    """Whether element ``e`` has the design and gear ratios of element ``before`` (>= 0)."""
    if before < 0 or design[e] != design[before]:
        return False
    for g in range(gears.shape[1]):
        if gears[e, g] != gears[before, g]:
            return False
    return True


@numba.njit(error_model="numpy", inline="always")
def _clears_mechanical_points(
    coef, p, k, gears, e, layout_of_gear, planet, w, r, threshold
) -> bool:
    """:func:`mechanical_points`' check for candidate ``k`` of group ``p`` at element ``e``
    (``coef`` as :func:`_fits_kernel` takes it): no planetary unit stops (a full mechanical point) at a vehicle speed
    v = -a w_e / b r / i_g [m/s] between standstill and the gear's ``threshold``."""
    for g in range(gears.shape[1]):
        c = layout_of_gear[g]
        for u in range(2):
            if not planet[g, u]:
                continue
            a, b = coef[p, k, c, 2 * u], coef[p, k, c, 2 * u + 1]
            if abs(b) > 1e-12:
                v = -a * w / b * r / gears[e, g]
                if v > 0 and not v >= threshold[g]:
                    return False
    return True


# A compiled kernel's flat scalar argument lists, kept packed by hand: one argument a line
# would take it past 130 lines, and a split is 2-6 times slower in numba (measured).
# fmt: off
@numba.njit(error_model="numpy", cache=True)
def _fits_kernel(coef, group, design, gears, need, disp, nmax, w_e, layout_of_gear, ratio_of,
                 multiply, planet, eta, tops, wheel, constants, low, high, threshold,
                 mechanical, first):
    """:func:`fits`: per element and candidate, each used split ratio's interval from the
    terms of :func:`_speed_bound` and :func:`_torque_bounds` (unit by unit, gear by gear)
    against the study's bounds as the decoder tests it, ``max(lows, low) <= min(highs, high)
    (1 + 1e-12)``, then :func:`mechanical_points`' check. A term can only raise the lower
    bound or lower the upper one (a NaN fails the test, as numpy's maximum and minimum carry
    it), so a candidate stops at the first term that empties an interval; with ``first``, the
    search for a fitting candidate starts at the one that fitted the element before (an
    order that changes no answer)."""
    n_el, n_cand, n_gears = design.shape[0], coef.shape[1], gears.shape[1]
    r, eta_gearbox, eta_axle, t_rated, dp = (constants[0], constants[1], constants[2],
                                             constants[3], constants[4])
    out = np.zeros((n_el, 1 if first else n_cand), np.bool_)
    used = _used_ratios(ratio_of)
    slack = 1 + 1e-12
    n_top, t_out = np.empty(n_gears), np.empty(n_gears)
    cap, cap_eta = np.empty((n_gears, 2)), np.empty((n_gears, 2))
    last, before = 0, -1
    fails = np.zeros(2, np.int64)
    for e in range(n_el):
        if not need[e]:
            continue
        d, p = design[e], group[e]
        w = w_e[d]
        if not _same_element(e, before, design, gears):     # else the terms of the one before
            _gear_terms(gears, e, tops, wheel, r, eta_gearbox, eta_axle, n_top, t_out)
            for g in range(n_gears):
                for u in range(2):
                    cap[g, u] = dp * disp[d, u]
                    cap_eta[g, u] = dp * disp[d, u] * eta[g, u]
        before = e
        order = (0, 1) if fails[0] >= fails[1] else (1, 0)
        for step in range(n_cand):
            k = (last + step) % n_cand if first else step
            ok = True
            for j in order:         # each split ratio's interval (the one failing more first)
                if not used[j]:
                    continue
                lo, hi = low[j], high[j]
                for g in range(n_gears):
                    c = layout_of_gear[g]
                    a1, b1 = coef[p, k, c, 0], coef[p, k, c, 1]
                    a2, b2 = coef[p, k, c, 2], coef[p, k, c, 3]
                    for u in range(2):
                        if ratio_of[g, u] != j:
                            continue
                        s_high = _speed_bound(a1 if u == 0 else a2, b1 if u == 0 else b2, w,
                                              n_top[g], nmax[d, u])
                        if s_high != s_high:
                            ok = False
                            break
                        if multiply[g, u]:
                            hi = s_high if s_high < hi else hi
                        else:                   # n_unit = n_shaft / ratio: bounds swap
                            x = 1.0 / s_high
                            lo = x if x > lo else lo
                        if lo > hi * slack:
                            ok = False
                            break
                        det = a1 * b2 - a2 * b1
                        s_low1, s_low2 = _torque_bounds(u, a1, b1, a2, b2, det, t_out[g],
                                                        t_rated, w, cap[g, u], cap_eta[g, u],
                                                        eta[g, u])
                        if multiply[g, u]:
                            if s_low1 != s_low1 or s_low2 != s_low2:
                                ok = False
                                break
                            lo = s_low1 if s_low1 > lo else lo
                            lo = s_low2 if s_low2 > lo else lo
                        else:
                            x1, x2 = 1.0 / s_low1, 1.0 / s_low2
                            if x1 != x1 or x2 != x2:
                                ok = False
                                break
                            hi = x1 if x1 < hi else hi
                            hi = x2 if x2 < hi else hi
                        if lo > hi * slack:
                            ok = False
                            break
                    if not ok:
                        break
                if not ok:
                    fails[j] += 1
                    break
            if ok and mechanical:
                ok = _clears_mechanical_points(coef, p, k, gears, e, layout_of_gear, planet, w,
                                               r, threshold)
            if first:
                if ok:
                    out[e, 0] = True
                    last = k
                    break
            else:
                out[e, k] = ok
    return out
# fmt: on


@numba.njit(error_model="numpy", cache=True)
def _intervals_kernel(
    coef,
    group,
    design,
    gears,
    disp,
    nmax,
    w_e,
    layout_of_gear,
    ratio_of,
    multiply,
    eta,
    tops,
    wheel,
    constants,
):
    """Each split ratio's ``(max lows, min highs)`` per element and candidate from the terms
    :func:`_fits_kernel` tests, shape (E, K, 2, 2), NaN where either is NaN or the ratio is
    not used (for the tests)."""
    n_el, n_cand, n_gears = design.shape[0], coef.shape[1], gears.shape[1]
    r, eta_gearbox, eta_axle, t_rated, dp = (
        constants[0],
        constants[1],
        constants[2],
        constants[3],
        constants[4],
    )
    out = np.full((n_el, n_cand, 2, 2), np.nan)
    n_top, t_out = np.empty(n_gears), np.empty(n_gears)
    for e in range(n_el):
        d, p = design[e], group[e]
        w = w_e[d]
        _gear_terms(gears, e, tops, wheel, r, eta_gearbox, eta_axle, n_top, t_out)
        for k in range(n_cand):
            for j in range(2):
                if not (ratio_of == j).any():
                    continue
                lo, hi, nan = -np.inf, np.inf, False
                for g in range(n_gears):
                    c = layout_of_gear[g]
                    a1, b1 = coef[p, k, c, 0], coef[p, k, c, 1]
                    a2, b2 = coef[p, k, c, 2], coef[p, k, c, 3]
                    for u in range(2):
                        if ratio_of[g, u] != j:
                            continue
                        s_high = _speed_bound(
                            a1 if u == 0 else a2, b1 if u == 0 else b2, w, n_top[g], nmax[d, u]
                        )
                        s_low1, s_low2 = _torque_bounds(
                            u,
                            a1,
                            b1,
                            a2,
                            b2,
                            a1 * b2 - a2 * b1,
                            t_out[g],
                            t_rated,
                            w,
                            dp * disp[d, u],
                            dp * disp[d, u] * eta[g, u],
                            eta[g, u],
                        )
                        if multiply[g, u]:
                            lows, highs = (s_low1, s_low2), (s_high, s_high)
                        else:
                            lows = (1.0 / s_high, 1.0 / s_high)
                            highs = (1.0 / s_low1, 1.0 / s_low2)
                        for x in lows:
                            nan = nan or x != x
                            lo = x if x > lo else lo
                        for x in highs:
                            nan = nan or x != x
                            hi = x if x < hi else hi
                if not nan:
                    out[e, k, j, 0], out[e, k, j, 1] = lo, hi
    return out
