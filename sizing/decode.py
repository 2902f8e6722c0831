"""Decoding designs from search coordinates: every variable placed inside its sizing-norm interval.

A design is given by *coordinates*: each categorical choice (Unit 1, Unit 2, planetary topology)
as an index into its list of choices, and each free continuous variable as a position
``u`` in [0, 1] *inside its feasible interval given the variables before it*. The interval is
the study's bounds intersected with the sizing norms of the paper's Section 3 for the chosen
units (:mod:`pstopt.sizing.intervals`, the same bounds as ``pstopt size``'s tables), so every
position decodes to a design that meets the norms;
the search and the grid never spend a simulation on a design the norms rule out. Variables are
decoded in this order (PST-only ones marked *):

    unit1, unit2 -> axle_ratio -> engine_speed_rpm -> gear_ratio_1 -> gear_ratio_2
    -> topology*, planetary_ratio* (a buildable tooth set) -> split_ratio_1* -> split_ratio_2*

Norms as intervals (SI inside; i_low = i_I i_axle, i_high = i_II i_axle, Eq. 2):

- HST: i_low, i_high within the torque norm Eq. (4) and the speed norm Eq. (3) of Unit 2;
  Unit 1 at least the displacement of Eq. (5) and not slower than the engine.
- PST: i2 within Eqs. (8)-(9), which is non-empty exactly when the step i_high/i_low lies in
  a range set by Unit 2, so gear_ratio_2 is placed inside it; with the constraint
  ``mechanical_point``, i_o at least Eq. (7) (the full mechanical point at or beyond each gear's
  top speed, read as a lower bound); i_o built from a tooth set of the chosen topology
  (:func:`pstopt.sizing.planetary.tooth_sets`); i1 within Eqs. (10)-(11), Eq. (10) also with
  the ring reversed. Speed norms use the design's engine speed, torque norms the rated power
  and speed (as the paper).

Architectures are catalogue names (``catalog/data/architectures``). :func:`decode` runs the paper's
decoders for ``hst`` and ``pst-oc-paper`` (``_decode_hst``, ``_decode_pst``: the paper's
Eqs. 3-11, as above) and ``_decode_general`` for every other one: the general norms of
:mod:`pstopt.sizing.general` (each unit within its speed limit at the envelope's corners and
its torque within ``max_dp`` in the Table 2 loads and at the rated engine torque; they reduce
to Eqs. 3-11 for the paper's layouts), in the order axle, engine speed, gears, i_o of each
planetary (a buildable tooth set of the design's topology), split ratios; the gears look
ahead on a grid (a value is kept where some i_o of a sample of tooth sets leaves every split
ratio an interval), i_o among every tooth set that does. Each placement is a pure step
returning the value, whether its interval was empty and the rules that bind it; ``_verdict``
names the first empty one. The general decoder's look-ahead questions (does some candidate
i_o leave every split ratio an interval?) are answered by the compiled norms
(:func:`pstopt.sizing.general.fits`) on the shaft coefficients of the tooth-set candidates,
solved once per space (:class:`pstopt.sizing.shafts.ShaftTables`); ``decode(..., backend="numpy")`` answers them
with the numpy norms instead (the reference: the same designs, bit for bit, tested).

A combination whose interval is still empty (an unbuildable topology, bounds that cut a norm
interval away) decodes with ``norm_violation > 0`` and a ``norm_reason``; it is not simulated.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Protocol

import numba
import numpy as np
import pandas as pd

from pstopt.kinematics import on_planetary
from pstopt.sizing import general, intervals
from pstopt.sizing.design_table import DESIGN_COLUMNS, RATIO_VARIABLES
from pstopt.sizing.teeth import ALL_TEETH, teeth_at
from pstopt.units import RPM_TO_RADPS, cc_per_rev_to_m3_per_rad

#: Continuous variables in decoding order; an architecture has the ratio variables its file
#: uses (:attr:`pstopt.domain.Architecture.ratio_variables`).
CONTINUOUS = (
    "axle_ratio",
    "engine_speed_rpm",
    "gear_ratio_1",
    "gear_ratio_2",
    "planetary_ratio",
    "planetary_ratio_2",
    "split_ratio_1",
    "split_ratio_2",
)
# The ratio variables and the columns of a decoded table: those of the one designs table.

#: The architectures decoded by the paper's own norms (Eqs. 3-11, :mod:`pstopt.sizing.intervals`);
#: every other one by the general norms (:mod:`pstopt.sizing.general`), which reduce to them.
PAPER_HST, PAPER_PST = "hst", "pst-oc-paper"

#: A value within this relative distance of a bound counts as held by that bound ("binds").
BIND_RTOL = 5e-3

STUDY_BOUND = "study bound"
FIXED = "value fixed by the study"


class VariableBounds(Protocol):
    """A design variable's bounds (:class:`pstopt.studies.study.Variable`): free on
    ``[low, high]``, fixed when they are equal, on multiples of ``step`` when it is set."""

    name: str
    low: float
    high: float
    step: float | None

    @property
    def fixed(self) -> bool: ...


class DecodingSpace(Protocol):
    """What decoding reads of a design space (:class:`pstopt.studies.space.Space` is one):
    the study's bounds per variable, the unit data (SI), the Table 2 gear torques, the tooth
    tables per topology and their ratio tolerance, the vehicle, the architectures, the shaft
    tables of the general decoder (:class:`pstopt.sizing.shafts.ShaftTables`), the choices per
    architecture and the study's constraints (``spec.constraints``) and topologies."""

    spec: object
    vehicle: object
    unit_ids: tuple
    displacement: np.ndarray
    max_speed: np.ndarray
    torques: object
    teeth: dict
    ratio_tolerance: float
    choices: dict
    shaft_tables: object

    def variable(self, name: str) -> VariableBounds: ...

    def architecture(self, arch: str): ...


# --- decoding ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Interval:
    """Lower and upper bound candidates of one variable with the rule behind each.

    With ``norms`` False (a study without the "norms" constraint) the sizing norms are
    dropped and only the study's bounds and the structural rules (``norm=False``) remain.
    Immutable: :meth:`low` and :meth:`high` return the interval with one more candidate.
    """

    lows: tuple  # ((values, label), ...), the study's bound first
    highs: tuple
    norms: bool = True

    @classmethod
    def of(cls, space: DecodingSpace, name: str, n: int) -> _Interval:
        """The study's bounds of variable ``name`` for ``n`` designs."""
        var = space.variable(name)
        label = FIXED if var.fixed else STUDY_BOUND
        return cls(
            ((np.full(n, var.low), label),),
            ((np.full(n, var.high), label),),
            "norms" in space.spec.constraints,
        )

    def low(self, value, label: str, norm: bool = True) -> _Interval:
        if self.norms or not norm:
            return replace(self, lows=(*self.lows, (np.asarray(value, float), label)))
        return self

    def high(self, value, label: str, norm: bool = True) -> _Interval:
        if self.norms or not norm:
            return replace(self, highs=(*self.highs, (np.asarray(value, float), label)))
        return self

    def bounds(self):
        """``(lo, lo_by, hi, hi_by)``: the tightest bounds per design and the rule of each."""
        lows = np.array(np.broadcast_arrays(*[v for v, _ in self.lows]))
        highs = np.array(np.broadcast_arrays(*[v for v, _ in self.highs]))
        return (
            lows.max(0),
            np.array([lab for _, lab in self.lows])[lows.argmax(0)],
            highs.min(0),
            np.array([lab for _, lab in self.highs])[highs.argmin(0)],
        )


@dataclass(frozen=True)
class _Placed:
    """One variable placed in its interval: value, whether the interval holds it, what binds."""

    name: str
    label: str  # the variable as a rejection names it
    value: np.ndarray
    ok: np.ndarray  # False: the interval is empty (or no tooth set lies in it)
    lo: np.ndarray
    lo_by: np.ndarray
    hi: np.ndarray
    hi_by: np.ndarray
    binds: np.ndarray  # per design, the rules holding the value at a bound ("; "-joined)
    #: Design k -> why no value of a non-empty interval will do ("" : not known), e.g. the
    #: failing bound of a look-ahead (:func:`_nearest_failure`); None: no such text.
    explain: Callable[[int], str] | None = None

    def reason(self, k: int) -> str:
        """Why design ``k`` has no value: the bounds that cross, or, when its interval is not
        empty, that no value in it meets what the label's brackets ask (a look-ahead, a tooth
        set, the step, a fixed value), and, where :attr:`explain` knows it, the bound that
        fails with its numbers."""
        lo, hi = self.lo[k], self.hi[k]
        if lo > hi * (1 + 1e-12):
            return (
                f"{self.label}: needs >= {lo:.4g} ({self.lo_by[k]}) but <= {hi:.4g} "
                f"({self.hi_by[k]})"
            )
        why = self.explain(k) if self.explain is not None else ""
        return (
            f"{self.label}: no value from {lo:.4g} ({self.lo_by[k]}) to {hi:.4g} "
            f"({self.hi_by[k]}) will do, though that interval is not empty"
            + (f"; {why}" if why else "")
        )


def _place(u, lo, hi, var: VariableBounds):
    """Value at position ``u`` in [lo, hi] (snapped to ``var.step``), and whether it exists."""
    if var.step:
        lo = np.ceil(lo / var.step - 1e-9) * var.step
        hi = np.floor(hi / var.step + 1e-9) * var.step
    ok = lo <= hi * (1 + 1e-12)
    if var.fixed:
        value = np.full(lo.shape, var.low)
        return value, ok & (lo <= value * (1 + 1e-12)) & (value <= hi * (1 + 1e-12))
    with np.errstate(invalid="ignore"):  # an empty interval's infinite ends: not ``ok``
        value = lo + np.clip(u, 0.0, 1.0) * (hi - lo)
    if var.step:
        value = lo + np.round((value - lo) / var.step) * var.step
    return value, ok


def _gap(lo, hi):
    """Relative emptiness of an interval (0 when lo <= hi). [-]"""
    return np.maximum((lo - hi) / np.maximum(np.abs(hi), 1e-12), 0.0)


def _binds(name: str, var: VariableBounds, value, ok, lo, lo_by, hi, hi_by) -> np.ndarray:
    """Per design, the rules within :data:`BIND_RTOL` of the value ("" where none binds).

    A norm or rule at a bound reads ``<name> at min (<rule>)``; the study's own bound, only
    where no rule binds, ``<name> at study bound min``. A fixed variable binds nothing.
    """
    if var.fixed:
        return np.full(len(value), "", dtype=object)
    near_lo = ok & (np.abs(value - lo) <= BIND_RTOL * np.abs(value))
    near_hi = ok & (np.abs(value - hi) <= BIND_RTOL * np.abs(value))
    at_lo, at_hi = near_lo & (lo_by != STUDY_BOUND), near_hi & (hi_by != STUDY_BOUND)
    lo_text = np.char.add(np.char.add(f"{name} at min (", lo_by), ")")
    hi_text = np.char.add(np.char.add(f"{name} at max (", hi_by), ")")
    study = np.where(near_lo, f"{name} at {STUDY_BOUND} min", f"{name} at {STUDY_BOUND} max")
    text = np.where(
        at_lo & at_hi,
        np.char.add(np.char.add(lo_text, "; "), hi_text),
        np.where(at_lo, lo_text, np.where(at_hi, hi_text, np.where(near_lo | near_hi, study, ""))),
    )
    return text.astype(object)


def _placed(
    name: str,
    var: VariableBounds,
    bounds,
    value,
    ok,
    label: str | None = None,
    explain: Callable[[int], str] | None = None,
) -> _Placed:
    lo, lo_by, hi, hi_by = bounds
    return _Placed(
        name,
        label or name,
        value,
        ok,
        lo,
        lo_by,
        hi,
        hi_by,
        _binds(name, var, value, ok, lo, lo_by, hi, hi_by),
        explain,
    )


def _position(coords: dict, name: str, n: int) -> np.ndarray:
    """The coordinate ``x_<name>`` in [0, 1] (0 where the variable has none)."""
    return np.asarray(coords.get(f"x_{name}", np.zeros(n)), float)


def _settle(space: DecodingSpace, name: str, interval: _Interval, coords: dict) -> _Placed:
    """Place a continuous variable at its position inside its interval."""
    var = space.variable(name)
    bounds = interval.bounds()
    value, ok = _place(_position(coords, name, len(bounds[0])), bounds[0], bounds[2], var)
    return _placed(name, var, bounds, value, ok)


@dataclass(frozen=True)
class _Units:
    """The units of n designs: index into ``space.unit_ids`` and catalogue data (SI)."""

    index1: np.ndarray
    index2: np.ndarray
    displacement1: np.ndarray  # [m^3/rad]
    displacement2: np.ndarray
    max_speed1: np.ndarray  # [rad/s]
    max_speed2: np.ndarray


def _chosen_units(space: DecodingSpace, choices: dict, coords: dict) -> _Units:
    index = {u: k for k, u in enumerate(space.unit_ids)}
    k1 = np.array([index[u] for u in choices["unit1"]], int)[np.asarray(coords["unit1"], int)]
    k2 = np.array([index[u] for u in choices["unit2"]], int)[np.asarray(coords["unit2"], int)]
    return _Units(
        k1,
        k2,
        space.displacement[k1],
        space.displacement[k2],
        space.max_speed[k1],
        space.max_speed[k2],
    )


@dataclass(frozen=True)
class _UnitNorm:
    """A unit-level norm of n designs, met where ``need <= have``: its reason names both
    numbers, ``"<label>: needs >= <need> (<need_by>) but <have_how> <have> (<have_by>)"`` (no
    brackets where ``have_by`` is empty)
    (values divided by ``scale``, e.g. m^3/rad to cc, and followed by ``unit``)."""

    label: str
    need: np.ndarray
    need_by: str
    have: np.ndarray
    have_by: str
    have_how: str = "<="
    scale: float = 1.0
    unit: str = ""

    @property
    def gap(self) -> np.ndarray:
        """Relative emptiness (0: met). [-]"""
        return _gap(self.need, self.have)

    def reasons(self, rows: np.ndarray) -> np.ndarray:
        """The reason of each design in ``rows`` (formatted for those rows only)."""

        def number(values):
            shown = np.char.mod("%.4g", np.broadcast_to(values, self.gap.shape)[rows] / self.scale)
            return np.char.add(shown, self.unit)

        text = np.char.add(f"{self.label}: needs >= ", number(self.need))
        text = np.char.add(text, f" ({self.need_by}) but {self.have_how} ")
        return np.char.add(
            np.char.add(text, number(self.have)), f" ({self.have_by})" if self.have_by else ""
        )


#: Cubic metres per radian to cubic centimetres per revolution (a unit-level reason's cc).
M3_PER_RAD_PER_CC = cc_per_rev_to_m3_per_rad(1.0)


def _displacement_norm(u: int, need, have) -> _UnitNorm:
    """Unit ``u`` (0-based)'s smallest displacement, Eq. (5) [m^3/rad], against its own."""
    return _UnitNorm(
        f"Unit {u + 1} displacement",
        np.asarray(need, float),
        "Eq. (5)",
        np.asarray(have, float),
        "",
        "is",
        M3_PER_RAD_PER_CC,
        " cc",
    )


@dataclass(frozen=True)
class _Decoded:
    """One architecture's decoding: the placed variables in order and the unit-level norms."""

    steps: tuple[_Placed, ...]  # in decoding order; the first empty one names the reason
    columns: dict  # the other design columns (topology, teeth; NaN for an HST)
    unit_norms: tuple[_UnitNorm, ...]  # checked before any variable is placed


def _place_drive(space: DecodingSpace, coords: dict, n: int, speed_cap, speed_cap_text: str):
    """Axle ratio, then the engine speed up to ``speed_cap`` [rpm] (a unit's norm)."""
    axle = _settle(space, "axle_ratio", _Interval.of(space, "axle_ratio", n), coords)
    speed = _settle(
        space,
        "engine_speed_rpm",
        _Interval.of(space, "engine_speed_rpm", n).high(speed_cap, speed_cap_text),
        coords,
    )
    return axle, speed


def _place_gears(
    space: DecodingSpace,
    coords: dict,
    g1: _Interval,
    g2: _Interval,
    step_lo,
    step_hi,
    step_text: str,
    *,
    structural: bool,
):
    """i_I, then i_II, with the gear step i_II / i_I in [step_lo, step_hi].

    i_I is first kept where some i_II of its own interval gives a step in the range; ``structural``
    bounds stay without the "norms" constraint (the HST's and a norm-free study's "low gear
    first": step in [0, 1]).
    """
    lo2, _, hi2, _ = g2.bounds()
    norm = not structural
    g1 = g1.low(lo2 / step_hi, step_text, norm=norm).high(
        np.where(step_lo > 0, hi2 / np.where(step_lo > 0, step_lo, 1.0), np.inf),
        step_text,
        norm=norm,
    )
    gear1 = _settle(space, "gear_ratio_1", g1, coords)
    gear2 = _settle(
        space,
        "gear_ratio_2",
        g2.low(step_lo * gear1.value, step_text, norm=norm).high(
            step_hi * gear1.value, step_text, norm=norm
        ),
        coords,
    )
    return gear1, gear2


def _decode_hst(space: DecodingSpace, units: _Units, coords: dict) -> _Decoded:
    """HST: Unit 1 by Eq. (5) and its speed; i_low, i_high by Unit 2's Eqs. (3)-(4)."""
    v, n = space.vehicle, len(units.index1)
    axle, speed = _place_drive(
        space, coords, n, units.max_speed1 / RPM_TO_RADPS, "Unit 1 max speed"
    )
    b = intervals.unit2_gear_bounds(
        v,
        space.torques,
        units.displacement2,
        units.max_speed2,
        efficiency=intervals.hst_unit2_efficiency(v.efficiency),
    )
    g1 = (
        _Interval.of(space, "gear_ratio_1", n)
        .low(b.low_min / axle.value, "torque norm Eq. (4)")
        .high(b.low_max / axle.value, "speed norm Eq. (3)")
    )
    g2 = (
        _Interval.of(space, "gear_ratio_2", n)
        .low(b.high_min / axle.value, "torque norm Eq. (4)")
        .high(b.high_max / axle.value, "speed norm Eq. (3)")
    )
    gear1, gear2 = _place_gears(
        space, coords, g1, g2, np.zeros(n), np.ones(n), "low gear first", structural=True
    )
    columns = {
        "topology": np.full(n, "", dtype=object),
        **{
            col: np.full(n, np.nan) for col in ("planetary_ratio", "split_ratio_1", "split_ratio_2")
        },
    }
    return _Decoded(
        (axle, speed, gear1, gear2),
        columns,
        (_displacement_norm(0, intervals.hst_unit1_min_displacement(v), units.displacement1),),
    )


def _tooth_sets(space: DecodingSpace, topologies, topology, u, lo, hi):
    """The buildable tooth set of each design's topology at position ``u`` among those in [lo, hi].

    A fixed i_o takes the set nearest to it, if within the ratio tolerance. Returns i_o (NaN
    where the design's topology is unknown), whether a set was found, and the teeth columns.
    """
    n = len(topology)
    var, tol = space.variable("planetary_ratio"), space.ratio_tolerance
    value, ok = np.full(n, np.nan), np.zeros(n, bool)
    index = np.zeros(n, int)  # into the design's topology table
    for t, name in enumerate(topologies):  # one or two topologies
        mine = topology == t
        ratios = space.teeth[name].planetary_ratio
        if var.fixed:
            k = np.clip(np.searchsorted(ratios, var.low), 1, len(ratios) - 1)
            k = np.full(
                n, np.where(np.abs(ratios[k - 1] - var.low) < np.abs(ratios[k] - var.low), k - 1, k)
            )
            good = np.abs(ratios[k] / var.low - 1) <= tol
            floor = np.minimum(lo, ratios[k])
        else:
            k_lo = np.searchsorted(ratios, lo * (1 - 1e-12), "left")
            count = np.searchsorted(ratios, hi * (1 + 1e-12), "right") - k_lo
            good = count > 0
            k = k_lo + np.minimum(
                np.floor(u * np.maximum(count, 1)), np.maximum(count - 1, 0)
            ).astype(int)
            floor = lo
        k = np.clip(k, 0, len(ratios) - 1)[mine]
        value[mine] = ratios[k]
        ok[mine] = good[mine] & (ratios[k] >= floor[mine] * (1 - 1e-9))
        index[mine] = k
    return value, ok, teeth_at(space.teeth, topologies, topology, index, "planetary_ratio")


def _pst_gears(
    space: DecodingSpace, coords: dict, axle: _Placed, w_e, step_lo, step_hi, later: _Later
):
    """The PST's i_I, i_II: the gear step within Unit 2's range (Eqs. 8-9) and, with the
    constraint ``mechanical_point``, low enough that Eq. (7) can be met by the largest i_o;
    with the norms also within what the later variables need (:class:`_Later`): i2 inside its
    bounds and an i_o whose i1 interval is not empty."""
    n = len(w_e)
    use_norms = "norms" in space.spec.constraints
    g1, g2 = _Interval.of(space, "gear_ratio_1", n), _Interval.of(space, "gear_ratio_2", n)
    if "mechanical_point" in space.spec.constraints:
        # the largest buildable i_o of the design's own topology (ring-on-s ones are < 1)
        io_max = np.where(np.isfinite(later.io_top), later.io_top, 1e-300)
        max1, max2 = intervals.mechanical_point_max_gear_ratios(
            space.vehicle, io_max / (1 - space.ratio_tolerance), axle.value, engine_speed=w_e
        )
        g1 = g1.high(max1, "Eq. (7): i_o within its bounds")
        g2 = g2.high(max2, "Eq. (7): i_o within its bounds")
    if use_norms:
        (lo1, hi1), (lo2, hi2) = later.gear_bounds(axle.value)
        text = "Eqs. (8)-(9): i2 within its bounds"
        g1, g2 = g1.low(lo1, text).high(hi1[0], text), g2.low(lo2, text).high(hi2[0], text)
        text = "Eqs. (10)-(11): an i_o with an i1 (ring reversed)"
        g1, g2 = g1.high(hi1[1], text), g2.high(hi2[1], text)
    else:
        step_lo, step_hi = np.zeros(n), np.ones(n)
    return _place_gears(
        space,
        coords,
        g1,
        g2,
        step_lo,
        step_hi,
        "Eqs. (8)-(9): gear step for Unit 2" if use_norms else "low gear first",
        structural=not use_norms,
    )


@dataclass(frozen=True)
class _Later:
    """What the PST's later variables need of the earlier ones, so that no interval after the
    gears is empty (the "norms first" placement looks ahead):

    - i2 (Eqs. 8-9) lies within its study bounds [L2, H2] exactly when each overall ratio
      does: ``b.low_min / H2 <= i_low <= b.low_max / L2`` and the same for i_high (``b``:
      Unit 2's bounds on i2 i_low and i2 i_high, :func:`intervals.unit2_gear_bounds`).
    - i1 has an interval (Eq. 10 at standstill and with the ring reversed, Eq. 11, the study
      bounds [L1, H1]) exactly when i_o is at least ``S / (n_E + n_1max C) - 1`` and
      ``(S - n_E) / (H1 n_1max + n_E)`` and ``n_E / (H1 n_1max - n_E)``, and at most
      ``C / (L1 - C)`` where ``C < L1``; ``S`` is the sun's speed at each gear's top speed
      (it grows with the gears) and ``C = i1_max i_o / (1 + i_o)`` (Eq. 11). So i_o gets
      these lower bounds, and the gears the upper bound that keeps them below the largest
      buildable i_o of the design's topology.
    """

    space: DecodingSpace
    b: object  # GearBounds of Unit 2 (PST efficiency)
    max_speed1: np.ndarray  # [rad/s]
    c: np.ndarray  # C of Eq. (11) [-]
    w_e: np.ndarray  # engine speed [rad/s]
    io_top: np.ndarray  # the largest buildable i_o of each design's topology in bounds

    @classmethod
    def of(cls, space: DecodingSpace, units: _Units, b, w_e, topologies, topology) -> _Later:
        n = len(w_e)
        _, upper = intervals.pst_split_ratio_1_interval(
            space.vehicle, units.displacement1, units.max_speed1, np.ones(n), engine_speed=w_e
        )
        c = upper / 2.0
        io_var, i1 = space.variable("planetary_ratio"), space.variable("split_ratio_1")
        io_hi = np.full(n, io_var.high * (1 + space.ratio_tolerance if io_var.fixed else 1))
        io_hi = np.where(c < i1.low, np.minimum(io_hi, c / np.maximum(i1.low - c, 1e-300)), io_hi)
        top = np.full(n, np.nan)
        for t, name in enumerate(topologies):
            mine = np.asarray(topology) == t
            ratios = space.teeth[name].planetary_ratio
            k = np.searchsorted(ratios, io_hi[mine] * (1 + 1e-12), "right") - 1
            top[mine] = np.where(k >= 0, ratios[np.clip(k, 0, len(ratios) - 1)], np.nan)
        return cls(space, b, units.max_speed1, c, w_e, top)

    def sun_top(self, low_ratio, high_ratio):
        v = self.space.vehicle
        return (
            np.maximum(v.shift_speed_mps * low_ratio, v.max_speed_mps * high_ratio)
            / v.rolling_radius_m
        )

    def gear_bounds(self, axle):
        """((lo, (hi_i2, hi_i1)) of i_I, the same of i_II): i2 within its bounds, and the sun
        no faster than the largest buildable i_o allows for i1."""
        v, i1, i2 = (
            self.space.vehicle,
            self.space.variable("split_ratio_1"),
            self.space.variable("split_ratio_2"),
        )
        io, w, n1 = self.io_top, self.w_e, self.max_speed1
        s_max = np.minimum((1 + io) * (w + n1 * self.c), w + io * (i1.high * n1 + w))
        s_max = np.where(np.isfinite(io), s_max, 0.0)  # no buildable i_o: no gear either
        r = v.rolling_radius_m
        return (
            (
                self.b.low_min / i2.high / axle,
                (self.b.low_max / i2.low / axle, s_max * r / v.shift_speed_mps / axle),
            ),
            (
                self.b.high_min / i2.high / axle,
                (self.b.high_max / i2.low / axle, s_max * r / v.max_speed_mps / axle),
            ),
        )

    def planetary_bounds(self, low_ratio, high_ratio):
        """Lower bounds of i_o (with their rules) and its upper bound for an i1 to exist."""
        i1 = self.space.variable("split_ratio_1")
        w, n1, c = self.w_e, self.max_speed1, self.c
        s = self.sun_top(low_ratio, high_ratio)
        room = i1.high * n1 - w
        lows = (
            (s / (w + n1 * c) - 1, "Eq. (10), ring reversed: i1 within Eq. (11)"),
            ((s - w) / (i1.high * n1 + w), "Eq. (10), ring reversed: i1 within its bounds"),
            (
                np.where(room > 0, w / np.where(room > 0, room, 1.0), 1e300),  # none
                "Eq. (10): i1 within its bounds",
            ),
        )
        high = np.where(c < i1.low, c / np.maximum(i1.low - c, 1e-300), np.inf)
        return lows, (high, "Eq. (11): i1 within its bounds")


def _pst_planetary(
    space: DecodingSpace, coords: dict, topologies, low_ratio, high_ratio, w_e, later: _Later
):
    """i_o as a buildable tooth set of each design's topology, at least Eq. (7)'s with the
    constraint ``mechanical_point`` and within what i1 needs (:class:`_Later`); returns the
    placed i_o and the teeth columns."""
    n = len(w_e)
    io_int = _Interval.of(space, "planetary_ratio", n)
    lows, (high, high_text) = later.planetary_bounds(low_ratio, high_ratio)
    for value, text in lows:
        io_int = io_int.low(value, text)
    io_int = io_int.high(high, high_text)
    if "mechanical_point" in space.spec.constraints:
        eq7 = intervals.mechanical_point_planetary_ratio(
            space.vehicle, low_ratio, high_ratio, engine_speed=w_e
        )
        io_int = io_int.low(
            eq7 * (1 - space.ratio_tolerance), "Eq. (7): full mechanical point at the top speed"
        )
    topology = np.asarray(coords.get("topology", np.zeros(n)), int)
    bounds = io_int.bounds()
    i_o, ok, teeth = _tooth_sets(
        space, topologies, topology, _position(coords, "planetary_ratio", n), bounds[0], bounds[2]
    )
    names = np.array(topologies, dtype=object)
    columns = {"topology": names[topology] if len(names) else np.full(n, "", dtype=object), **teeth}
    return (
        _placed(
            "planetary_ratio",
            space.variable("planetary_ratio"),
            bounds,
            i_o,
            ok,
            label="planetary_ratio (buildable tooth set of the topology)",
        ),
        columns,
    )


def _pst_split_ratios(
    space: DecodingSpace, units: _Units, coords: dict, i_o, low_ratio, high_ratio, w_e
):
    """i1 within Eqs. (10)-(11) (Eq. 10 also with the ring reversed), i2 within Eqs. (8)-(9)."""
    v, n = space.vehicle, len(w_e)
    safe_io = np.where(np.isfinite(i_o), i_o, 1.0)
    i1_min, i1_max = intervals.pst_split_ratio_1_interval(
        v, units.displacement1, units.max_speed1, safe_io, engine_speed=w_e
    )
    # A design whose gears were refused has gear ratios of 0: its norms divide by them, and its
    # intervals come out infinite or empty, as they should (it stays refused, with the gears'
    # reason); numpy's warning about it is not the user's business.
    with np.errstate(divide="ignore", invalid="ignore"):
        i1_reversed = intervals.pst_split_ratio_1_min_reversed(
            v, units.max_speed1, safe_io, low_ratio, high_ratio, engine_speed=w_e
        )
        i2_min, i2_max = intervals.pst_split_ratio_2_interval(
            v, space.torques, units.displacement2, units.max_speed2, low_ratio, high_ratio
        )
    split1 = _settle(
        space,
        "split_ratio_1",
        _Interval.of(space, "split_ratio_1", n)
        .low(i1_min, "speed norm Eq. (10)")
        .low(i1_reversed, "speed norm Eq. (10), ring reversed")
        .high(i1_max, "torque norm Eq. (11)"),
        coords,
    )
    split2 = _settle(
        space,
        "split_ratio_2",
        _Interval.of(space, "split_ratio_2", n)
        .low(i2_min, "torque norm Eq. (9)")
        .high(i2_max, "speed norm Eq. (8)"),
        coords,
    )
    return split1, split2


def _decode_pst(space: DecodingSpace, units: _Units, coords: dict, topologies) -> _Decoded:
    """PST: Unit 2's Eqs. (8)-(9) as a unit-level check and a gear step range, Unit 1's
    Eqs. (10)-(11) as a cap on the engine speed; then the gears, i_o, i1 and i2."""
    v, n = space.vehicle, len(units.index1)
    b = intervals.unit2_gear_bounds(
        v,
        space.torques,
        units.displacement2,
        units.max_speed2,
        efficiency=intervals.pst_unit2_efficiency(v.efficiency),
    )
    step_lo, step_hi = b.step_range()
    step_hi = np.minimum(step_hi, 1.0)  # low gear first
    torque, speed_norm = "torque norm Eq. (9)", "speed norm Eq. (8)"
    unit_norms = (
        _UnitNorm(
            "Unit 2, ratio to the wheel in the low gear (i2 i_low)",
            b.low_min,
            torque,
            b.low_max,
            speed_norm,
        ),
        _UnitNorm(
            "Unit 2, ratio to the wheel in the high gear (i2 i_high)",
            b.high_min,
            torque,
            b.high_max,
            speed_norm,
        ),
        _UnitNorm(
            "Unit 2, gear step i_high/i_low",
            step_lo,
            "Eqs. (8)-(9)",
            step_hi,
            "Eqs. (8)-(9), low gear first",
        ),
    )
    speed_cap = intervals.pst_max_engine_speed(v, units.displacement1, units.max_speed1)
    axle, speed = _place_drive(
        space,
        coords,
        n,
        speed_cap / RPM_TO_RADPS,
        "Eqs. (10)-(11): Unit 1 too small for this engine speed",
    )
    w_e = speed.value * RPM_TO_RADPS
    later = _Later.of(
        space, units, b, w_e, topologies, np.asarray(coords.get("topology", np.zeros(n)), int)
    )
    gear1, gear2 = _pst_gears(space, coords, axle, w_e, step_lo, step_hi, later)
    low_ratio, high_ratio = gear1.value * axle.value, gear2.value * axle.value
    planetary, columns = _pst_planetary(
        space, coords, topologies, low_ratio, high_ratio, w_e, later
    )
    split1, split2 = _pst_split_ratios(
        space, units, coords, planetary.value, low_ratio, high_ratio, w_e
    )
    return _Decoded((axle, speed, gear1, gear2, planetary, split1, split2), columns, unit_norms)


# --- the general decoder (every other architecture) ------------------------------------------

#: Look-ahead resolution of the general decoder: points per gear ratio, and buildable tooth
#: sets sampled per planetary (one planetary; per planetary of two), when the gears are placed.
LOOKAHEAD_GEAR_POINTS = 9
LOOKAHEAD_TEETH = (48, 6)
#: Tooth sets of the second planetary sampled when the first one's i_o is placed.
LOOKAHEAD_TEETH_2 = 8
#: Designs the general decoder takes at once, per backend (its look-ahead arrays grow with the
#: candidates: the numpy reference broadcasts designs x candidates, the compiled norms keep
#: only the (designs, tooth sets) tables).
GENERAL_CHUNK = {"numpy": 256, "numba": 1024}


@dataclass(frozen=True)
class _General:
    """What the general decoder needs of n designs to judge later variables (broadcasting:
    unit arrays of shape (n, 1, ...) against candidate arrays)."""

    space: DecodingSpace
    arch: object
    displacement: tuple  # per unit [m^3/rad]
    max_speed: tuple  # per unit [rad/s]
    w_e: np.ndarray  # [rad/s]
    backend: str = "numpy"  # the fit_* questions: "numba" compiled, "numpy" by :meth:`feasible`
    norms: object = None  # general.SplitNorms of the architecture (the "numba" backend)

    def at(self, extra: int) -> _General:
        """The same with ``extra`` trailing axes on the design arrays (for candidates)."""
        pad = lambda a: np.asarray(a).reshape(np.shape(a) + (1,) * extra)  # noqa: E731
        return replace(
            self,
            displacement=tuple(map(pad, self.displacement)),
            max_speed=tuple(map(pad, self.max_speed)),
            w_e=pad(self.w_e),
        )

    def rows(self, idx) -> _General:
        """The same for the designs ``idx`` only (arrays of shape (n,))."""
        take = lambda a: np.asarray(a)[idx]  # noqa: E731
        return replace(
            self,
            displacement=tuple(map(take, self.displacement)),
            max_speed=tuple(map(take, self.max_speed)),
            w_e=take(self.w_e),
        )

    def split_bounds(self, planetary: dict, gears) -> dict:
        """Each split ratio's norm bounds (:func:`pstopt.sizing.general.split_ratio_bounds`)."""
        sp = self.space
        return general.split_ratio_bounds(
            self.arch,
            sp.vehicle,
            sp.torques,
            planetary,
            gears,
            self.w_e,
            self.displacement,
            self.max_speed,
        )

    def feasible(self, planetary: dict, gears):
        """Whether every split ratio has a value inside its norms and study bounds and (with
        the constraint ``mechanical_point``) no unit on a planetary stops within a gear."""
        sp = self.space
        ok = (
            np.ones(np.broadcast(*planetary.values(), *gears, self.w_e).shape, bool)
            if planetary
            else np.ones(np.broadcast(*gears, self.w_e).shape, bool)
        )
        if "norms" not in sp.spec.constraints:
            return ok
        for ratio, b in self.split_bounds(planetary, gears).items():
            lo, hi = general.interval(b)
            var = sp.variable(ratio)
            ok = ok & (np.maximum(lo, var.low) <= np.minimum(hi, var.high) * (1 + 1e-12))
        if "mechanical_point" in sp.spec.constraints:
            ok = ok & self.no_mechanical_point(planetary, gears)
        return ok

    def no_mechanical_point(self, planetary: dict, gears):
        """Eq. (7) generalised: every mechanical point of a unit on a planetary lies at or
        beyond its gear's top speed (within the ratio tolerance)."""
        sp = self.space
        points = general.mechanical_points(self.arch, sp.vehicle, planetary, gears, self.w_e)
        ok = True
        for g, top in enumerate(general.gear_top_speeds(sp.vehicle, len(gears))):
            for u, link in enumerate((self.arch.layout(g).unit1, self.arch.layout(g).unit2)):
                if on_planetary(link):
                    v = points[..., g, u]
                    ok = ok & (np.isnan(v) | (v >= top * (1 - sp.ratio_tolerance)))
        return ok

    # --- the decoder's three questions: the compiled norms on the space's shaft tables, or
    # the numpy reference (:meth:`feasible`, by blocks of candidates); the same answers ------

    def fit_any(self, rows, gears, candidates: dict, need=None):
        """Per element of the gears' broadcast shape (designs ``rows`` along the first axis),
        whether some candidate (``candidates``: planetary ratio name to values, shape (K,);
        empty: the layouts have no planetary) leaves every split ratio inside its norms
        (:meth:`feasible`); False where ``need`` is False."""
        shape = np.broadcast_shapes(*(np.shape(g) for g in gears))
        if self.backend == "numpy":
            if candidates:
                return _any_candidate(self, rows, gears, candidates, need=need)
            ok = np.broadcast_to(self.rows(rows).at(len(shape) - 1).feasible({}, gears), shape)
            return ok if need is None else ok & need
        owner = np.broadcast_to(
            np.arange(shape[0]).reshape((-1,) + (1,) * (len(shape) - 1)), shape
        ).ravel()
        flat = np.stack([np.broadcast_to(g, shape).ravel() for g in gears], -1)
        need = np.ones(len(owner), bool) if need is None else np.broadcast_to(need, shape).ravel()
        coef, _ = self.space.shaft_tables.rows(self.arch.name, self.norms, candidates)
        return self._fits(
            coef, np.zeros(len(owner), int), np.asarray(rows)[owner], flat, need, first=True
        ).reshape(shape)

    def fit_pairs(self, rows, gears, p: str, values, second):
        """Per design ``rows`` and value of ``p`` (the first planetary's i_o, shape (C,)),
        whether some second i_o (``second``, shape (L,)) leaves every split ratio inside its
        norms: shape (rows, C). ``gears``: the designs' overall ratios, shape (rows,) each."""
        if self.backend == "numpy":
            # as _any_candidate, by blocks of candidates, on the tooth sets some design has no
            # fit for yet (the sets broadcast: solved once per distinct pair)
            c, g = self.rows(rows).at(2), tuple(x[:, None, None] for x in gears)
            found, start = np.zeros((len(rows), len(values)), bool), 0
            for size in CANDIDATE_BLOCKS:
                todo = np.flatnonzero(~found.all(0))
                if not len(todo) or start >= len(second):
                    break
                block = slice(
                    start, len(second) if size is None else min(start + size, len(second))
                )
                start = block.stop
                found[:, todo] |= c.feasible(
                    {
                        p: values[todo][None, :, None],
                        "planetary_ratio_2": second[block][None, None, :],
                    },
                    g,
                ).any(-1)
            return found
        coef, row = self.space.shaft_tables.rows(
            self.arch.name, self.norms, {"planetary_ratio_2": second}, p, values
        )
        n, m = len(rows), len(values)
        flat = np.repeat(np.stack(gears, -1), m, axis=0)
        return self._fits(
            coef, np.tile(row, n), np.repeat(rows, m), flat, np.ones(n * m, bool), first=True
        ).reshape(n, m)

    def fit_each(self, rows, gears, chosen: dict, p: str, values):
        """Per design ``rows`` and value of ``p`` (shape (C,)), with the other planetary's i_o
        of each design (``chosen``: name to values of every design, at most one), whether
        every split ratio has a value inside its norms: shape (rows, C). ``gears``: the
        designs' overall ratios, shape (rows,) each."""
        if self.backend == "numpy":
            trial = {**{k: val[rows][:, None] for k, val in chosen.items()}, p: values[None, :]}
            return np.broadcast_to(
                self.rows(rows).at(1).feasible(trial, tuple(x[:, None] for x in gears)),
                (len(rows), len(values)),
            )
        if len(chosen) > 1:
            raise ValueError("fit_each: at most one other planetary ratio")
        tables = self.space.shaft_tables
        if chosen:
            ((name, val),) = chosen.items()
            coef, row = tables.rows(self.arch.name, self.norms, {p: values}, name, val[rows])
        else:
            (coef, _), row = (
                tables.rows(self.arch.name, self.norms, {p: values}),
                np.zeros(len(rows), int),
            )
        return self._fits(
            coef, row, rows, np.stack(gears, -1), np.ones(len(rows), bool), first=False
        )

    def _fits(self, coef, group, design, gears, need, first: bool):
        """:func:`pstopt.sizing.general.fits` with this context's designs and the study's
        bounds and constraints (without "norms": every element that is needed fits)."""
        sp = self.space
        if "norms" not in sp.spec.constraints:
            ok = np.broadcast_to(need[:, None], (len(need), coef.shape[1]))
            return ok.any(-1) if first else ok.copy()
        used = {general.SPLIT_RATIOS[j] for j in np.unique(self.norms.ratio_of) if j >= 0}
        low = [sp.variable(r).low if r in used else -np.inf for r in general.SPLIT_RATIOS]
        high = [sp.variable(r).high if r in used else np.inf for r in general.SPLIT_RATIOS]
        return general.fits(
            self.norms,
            coef,
            group,
            design,
            gears,
            need,
            np.stack(self.displacement, -1),
            np.stack(self.max_speed, -1),
            self.w_e,
            low,
            high,
            mechanical_point="mechanical_point" in sp.spec.constraints,
            tolerance=sp.ratio_tolerance,
            first=first,
        )


def _pick(u, feasible):
    """Index of the ``floor(u count)``-th True of each row (``feasible``: shape (n, m)), and
    whether the row has one (index 0 where none, or where ``u`` is NaN)."""
    count = feasible.sum(-1)
    target = np.minimum(np.floor(np.clip(u, 0, 1) * count), np.maximum(count - 1, 0))
    return _first_above(
        np.require(feasible, np.bool_, ("C_CONTIGUOUS", "WRITEABLE")),
        np.require(target, float, ("C_CONTIGUOUS", "WRITEABLE")),
    ), count > 0


@numba.njit(cache=True)
def _first_above(feasible, target):
    """Per row, the first index whose running count of Trues exceeds ``target`` (0 if none):
    ``argmax(cumsum(feasible, -1) > target[:, None], -1)``, without the running counts."""
    out = np.zeros(feasible.shape[0], np.int64)
    for i in range(feasible.shape[0]):
        count = 0
        for j in range(feasible.shape[1]):
            count += feasible[i, j]
            if count > target[i]:
                out[i] = j
                break
    return out


def _place_lookahead(u, lo, hi, var: VariableBounds, feasible_at):
    """A continuous variable at position ``u`` within the part of [lo, hi] where
    ``feasible_at(values)`` (values of shape (n, m)) holds, judged on a grid of
    :data:`LOOKAHEAD_GEAR_POINTS`: the position runs over the grid cells with both ends
    feasible; a value found infeasible snaps to the nearest feasible grid point. Returns the
    value and whether one exists."""
    n = len(lo)
    if var.fixed:
        value = np.full(n, var.low)
        ok = (lo <= value * (1 + 1e-12)) & (value <= hi * (1 + 1e-12))
        return value, ok & feasible_at(value[:, None])[:, 0]
    m = LOOKAHEAD_GEAR_POINTS
    t = np.linspace(0.0, 1.0, m)
    grid = lo[:, None] + t * np.maximum(hi - lo, 0.0)[:, None]
    good = feasible_at(grid) & (lo <= hi * (1 + 1e-12))[:, None]
    cells = good[:, :-1] & good[:, 1:]
    width = np.where(cells, np.diff(grid, axis=1), 0.0)
    total = width.sum(1)
    target = np.clip(u, 0, 1) * total
    ends = np.cumsum(width, 1)
    k = np.minimum(np.argmax(ends >= target[:, None] - 1e-300, 1), m - 2)
    start = ends[np.arange(n), k] - width[np.arange(n), k]
    frac = np.where(
        width[np.arange(n), k] > 0,
        (target - start) / np.where(width[np.arange(n), k] > 0, width[np.arange(n), k], 1.0),
        0.0,
    )
    value = np.where(
        total > 0,
        grid[np.arange(n), k]
        + np.clip(frac, 0, 1) * (grid[np.arange(n), k + 1] - grid[np.arange(n), k]),
        np.nan,
    )
    kp, any_point = _pick(u, good)
    value = np.where(total > 0, value, grid[np.arange(n), kp])
    value = np.where(any_point, value, lo + np.clip(u, 0, 1) * np.maximum(hi - lo, 0.0))
    bad = any_point & ~feasible_at(value[:, None])[:, 0]
    near = np.argmin(np.where(good, np.abs(grid - value[:, None]), np.inf), 1)
    value = np.where(bad, grid[np.arange(n), near], value)
    return value, any_point


def _by_topology(groups, fn, values, shape=None, keys=()):
    """``fn(values[rows], rows, t)`` per topology group ``(t, rows)``, assembled over all
    designs (result of shape ``shape``, default ``values.shape``, bool).

    The tooth-set candidates and tables are the same for every design of one topology, so
    each group passes them once (shape (1, ...)) instead of once per design: the shaft
    coefficients are then solved and deduplicated per distinct ratio, not per design and ratio
    (:func:`pstopt.sizing.general.unit_shaft_coefficients`). With ``keys`` (arrays of shape
    (n,) that, with the row of ``values``, fix ``fn``'s result), designs with equal keys are
    evaluated once: the gear look-ahead of the designs of one cell at one axle ratio and
    engine speed. Elementwise, so the results are those of one call over every design."""
    out = np.zeros(values.shape if shape is None else shape, bool)
    for t, rows in groups:
        v = values[rows]
        if keys:
            key = np.column_stack(
                [v.reshape(len(rows), -1)] + [np.asarray(k, float)[rows][:, None] for k in keys]
            )
            _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
            out[rows] = fn(v[first], rows[first], t)[inverse.ravel()]
        else:
            out[rows] = fn(v, rows, t)
    return out


#: Candidates :func:`_any_candidate` tries at once, in turn (None: the rest).
CANDIDATE_BLOCKS = (1, 4, 16, None)


def _any_candidate(ctx: _General, rows, gears, candidates: dict, need=None, fixed=None):
    """For each element of the broadcast shape of the gears and ``fixed`` (planetary ratios
    per element; designs ``rows`` first), whether some candidate ``l`` (``candidates``:
    planetary ratio name to values, shape (L,)) leaves every split ratio inside its norms
    (``ctx.feasible``); False where ``need`` is False.

    The broadcast over (elements, candidates) gives the same, but this tries the candidates in
    blocks (:data:`CANDIDATE_BLOCKS`) on the elements none has fitted yet: most fit with the
    first few candidates."""
    fixed = fixed or {}
    shape = np.broadcast_shapes(*(np.shape(g) for g in (*gears, *fixed.values())))
    flat = [np.broadcast_to(g, shape).ravel() for g in gears]
    per = {k: np.broadcast_to(v, shape).ravel() for k, v in fixed.items()}
    owner = np.broadcast_to(
        np.arange(shape[0]).reshape((-1,) + (1,) * (len(shape) - 1)), shape
    ).ravel()
    found = np.zeros(owner.shape, bool)
    todo_mask = (
        np.ones(owner.shape, bool) if need is None else np.broadcast_to(need, shape).ravel().copy()
    )
    n_cand = len(next(iter(candidates.values()))) if candidates else 0
    start = 0
    for size in CANDIDATE_BLOCKS:
        todo = np.flatnonzero(todo_mask)
        if not len(todo) or start >= n_cand:
            break
        block = slice(start, n_cand if size is None else min(start + size, n_cand))
        start = block.stop
        ok = (
            ctx.rows(rows[owner[todo]])
            .at(1)
            .feasible(
                {
                    **{k: v[todo][:, None] for k, v in per.items()},
                    **{k: c[block][None, :] for k, c in candidates.items()},
                },
                tuple(g[todo][:, None] for g in flat),
            )
            .any(-1)
        )
        found[todo[ok]] = True
        todo_mask[todo[ok]] = False
    return found.reshape(shape)


def _candidates(space: DecodingSpace, topologies, topology, count: int):
    """Per design, ``count`` buildable i_o of its topology spread over the study's bounds of
    ``planetary_ratio`` (shape (n, count)); NaN past a short table."""
    var = space.variable("planetary_ratio")
    out = np.full((len(topology), count), np.nan)
    for t, name in enumerate(topologies):
        ratios = space.teeth[name].planetary_ratio
        inside = ratios[
            (ratios >= var.low * (1 - space.ratio_tolerance))
            & (ratios <= var.high * (1 + space.ratio_tolerance))
        ]
        if len(inside):
            pick = inside[np.unique(np.linspace(0, len(inside) - 1, count).round().astype(int))]
            out[topology == t, : len(pick)] = pick
    return out


def _teeth_of(space: DecodingSpace, topologies, topology, var_name: str):
    """The buildable i_o of each design's topology within the study's bounds of ``var_name``:
    (values, in bounds, table index) of shape (n, K) padded with NaN."""
    var = space.variable(var_name)
    tables = [space.teeth[t].planetary_ratio for t in topologies]
    k_max = max((len(r) for r in tables), default=0)
    values = np.full((len(topology), k_max), np.nan)
    for t, ratios in enumerate(tables):
        values[topology == t, : len(ratios)] = ratios
    tol = space.ratio_tolerance
    with np.errstate(invalid="ignore"):
        if var.fixed:  # the set nearest the value, if within the tolerance
            near = np.nanargmin(
                np.where(np.isfinite(values), np.abs(values - var.low), np.inf)
                if k_max
                else np.zeros((len(topology), 1)),
                axis=1,
            )
            inside = np.zeros(values.shape, bool)
            inside[np.arange(len(topology)), near] = True
            inside &= np.abs(values / var.low - 1) <= tol
        else:
            inside = (values >= var.low * (1 - 1e-12)) & (values <= var.high * (1 + 1e-12))
    return values, inside


@dataclass(frozen=True)
class _Groups:
    """The designs of the general decoder by topology, with the look-ahead candidates of i_o.

    The candidates of one topology are the same for all its designs, so each group passes
    them once (:func:`_by_topology`)."""

    rows: list  # (topology index t, designs of t) per topology present
    first_of: dict  # t -> the first design of t (shape (1,))
    look: dict  # ratio name -> look-ahead i_o per design, (n, L) (pairs for two planetaries)
    finite: dict  # ratio name -> which of ``look`` are buildable, (n, L)

    def candidates(self, t) -> dict:
        """The look-ahead candidates of topology t, the buildable ones (shape (L',) each)."""
        keep = np.logical_and.reduce([f[self.first_of[t]][0] for f in self.finite.values()])
        return {k: v[self.first_of[t]][0][keep] for k, v in self.look.items()}


def _general_groups(space: DecodingSpace, planetaries, topologies, topology) -> _Groups:
    """The designs by topology and the look-ahead candidates of i_o: :data:`LOOKAHEAD_TEETH`
    tooth sets spread over the study's bounds, (n, L) for one planetary, (n, L1 L2) pairs for
    two, none without a planetary."""
    if len(planetaries) == 1:
        look = {"planetary_ratio": _candidates(space, topologies, topology, LOOKAHEAD_TEETH[0])}
    elif planetaries:
        c1 = _candidates(space, topologies, topology, LOOKAHEAD_TEETH[1])
        c2 = _candidates(space, topologies, topology, LOOKAHEAD_TEETH[1])
        look = {
            "planetary_ratio": np.repeat(c1, c2.shape[1], 1),
            "planetary_ratio_2": np.tile(c2, (1, c1.shape[1])),
        }
    else:
        look = {}
    rows = [(t, np.flatnonzero(topology == t)) for t in np.unique(topology)]
    return _Groups(
        rows, {t: r[:1] for t, r in rows}, look, {k: np.isfinite(c) for k, c in look.items()}
    )


def _general_drive(space: DecodingSpace, arch, units: _Units, coords: dict):
    """The general decoder's first steps: the axle and the engine speed (capped by the speed
    limit of a unit on the engine shaft, Eq. 3 generalised) and the unit-level norms (the
    minimum displacements of units linked without ratio, Eq. 5). Returns the direct bounds
    (:func:`pstopt.sizing.general.direct_bounds`), the axle and engine speed steps and the
    unit-level norms."""
    v, n = space.vehicle, len(units.index1)
    disp, nmax = (units.displacement1, units.displacement2), (units.max_speed1, units.max_speed2)
    direct = general.direct_bounds(arch, v, space.torques, disp, nmax)
    caps = [(np.full(n, np.inf), "")] + list(direct.engine_speed_caps)
    cap = np.min([np.broadcast_to(c, (n,)) for c, _ in caps], 0)
    axle, speed = _place_drive(
        space, coords, n, cap / RPM_TO_RADPS, next((text for _, text in caps[1:]), "unit max speed")
    )
    unit_norms = tuple(
        _displacement_norm(u, need, disp[u])
        for u in range(2)
        for need, _ in direct.min_displacement[u]
    )
    return direct, axle, speed, unit_norms


def _gear_intervals(space: DecodingSpace, direct, axle: _Placed, n: int):
    """The intervals of both gear ratios before the look-ahead: the bounds of the units linked
    without ratio (Eqs. 3-4 generalised, on i_g = gear ratio x axle ratio) and the study's;
    gear 1 at least gear 2's low end (low gear first)."""

    def interval_of(g):
        gi = _Interval.of(space, f"gear_ratio_{g + 1}", n)
        for value, text in direct.gear_lows[g]:
            gi = gi.low(value / axle.value, text)
        for value, text in direct.gear_highs[g]:
            gi = gi.high(value / axle.value, text)
        return gi

    g1i, g2i = interval_of(0), interval_of(1)
    lo2, _, hi2, _ = g2i.bounds()
    return g1i.low(lo2, "low gear first", norm=False), g2i


def _gear2_grid(lo2, hi2, g1):
    """Gear 2's look-ahead grid below each gear 1 ``g1`` (shape (r, m)): (r, m, M) values of
    :data:`LOOKAHEAD_GEAR_POINTS` from gear 2's low end ``lo2`` to min(``hi2``, g1) (low gear
    first), and where that range is not empty."""
    t_ = np.linspace(0.0, 1.0, LOOKAHEAD_GEAR_POINTS)
    top = np.minimum(hi2[:, None], g1)
    g2 = lo2[:, None, None] + t_ * np.maximum(top - lo2[:, None], 0.0)[..., None]
    inside = (lo2[:, None] <= top * (1 + 1e-12))[..., None] & np.ones(g2.shape, bool)
    return g2, inside


def _general_gears(
    space: DecodingSpace,
    ctx: _General,
    coords: dict,
    direct,
    axle: _Placed,
    groups: _Groups,
    n: int,
):
    """The two gear ratios of the general decoder, low gear first: each within the bounds of
    the units linked without ratio (Eqs. 3-4 generalised) and the study's, placed by
    :func:`_place_lookahead` where some look-ahead i_o candidate (and, for gear 1, some
    gear 2 on its grid) leaves every split ratio an interval. Returns both gear steps; where
    no value will do, their reason names the bound that fails nearest
    (:func:`_nearest_failure`)."""
    use_norms = "norms" in space.spec.constraints
    look = groups.look
    g1i, g2i = _gear_intervals(space, direct, axle, n)
    b1 = g1i.bounds()
    lo2, _, hi2, _ = g2i.bounds()

    def feasible_g1_rows(g1, rows, t):  # (r, m) -> any g2 in its grid and any i_o candidate
        g2, inside = _gear2_grid(lo2[rows], hi2[rows], g1)
        if not use_norms:
            return inside.any(-1)
        ax = axle.value[rows]
        ok = ctx.fit_any(
            rows,
            (g1[..., None] * ax[:, None, None], g2 * ax[:, None, None]),
            groups.candidates(t) if look else {},
            need=inside,
        )
        return ok.any(-1)

    def feasible_g1(g1):
        keys = (lo2, hi2, axle.value, ctx.w_e, *ctx.displacement, *ctx.max_speed)
        return _by_topology(groups.rows, feasible_g1_rows, g1, keys=keys)

    told: dict = {}  # the text by all it depends on: refused designs of a cell repeat it

    def explain_g1(k):  # gear 1's grid x gear 2's below it x the i_o
        key = (b1[0][k], b1[2][k], lo2[k], hi2[k], *_row_key(ctx, groups, axle, k))
        if key not in told:
            g1 = np.linspace(b1[0][k], b1[2][k], LOOKAHEAD_GEAR_POINTS)[None, :]
            g2, inside = _gear2_grid(lo2[k : k + 1], hi2[k : k + 1], g1)
            g1 = np.broadcast_to(g1[..., None], g2.shape)
            told[key] = _nearest_failure(ctx, groups, k, axle.value[k], g1[inside], g2[inside])
        return told[key]

    var1 = space.variable("gear_ratio_1")
    value1, ok1 = _place_lookahead(
        _position(coords, "gear_ratio_1", n), b1[0], b1[2], var1, feasible_g1
    )
    gear1 = _placed(
        "gear_ratio_1",
        var1,
        b1,
        value1,
        ok1,
        label="gear_ratio_1 (with a gear_ratio_2, a buildable i_o and split ratios "
        "inside the norms)",
        explain=explain_g1 if use_norms else None,
    )
    b2 = g2i.high(gear1.value, "low gear first", norm=False).bounds()

    def feasible_g2_rows(g2, rows, t):  # (r, m) -> any i_o candidate
        if not use_norms:
            return np.ones(g2.shape, bool)
        ax = axle.value[rows]
        return ctx.fit_any(
            rows,
            ((gear1.value[rows] * ax)[:, None], g2 * ax[:, None]),
            groups.candidates(t) if look else {},
        )

    def explain_g2(k):  # gear 2's grid x the i_o, at gear 1's value
        key = ("g2", b2[0][k], b2[2][k], value1[k], *_row_key(ctx, groups, axle, k))
        if key not in told:
            g2 = np.linspace(b2[0][k], b2[2][k], LOOKAHEAD_GEAR_POINTS)
            g1 = np.full(g2.shape, value1[k])
            told[key] = _nearest_failure(ctx, groups, k, axle.value[k], g1, g2)
        return told[key]

    var2 = space.variable("gear_ratio_2")
    value2, ok2 = _place_lookahead(
        _position(coords, "gear_ratio_2", n),
        b2[0],
        b2[2],
        var2,
        lambda g2: _by_topology(groups.rows, feasible_g2_rows, g2),
    )
    gear2 = _placed(
        "gear_ratio_2",
        var2,
        b2,
        value2,
        ok2,
        label="gear_ratio_2 (with a buildable i_o and split ratios inside the norms)",
        explain=explain_g2 if use_norms else None,
    )
    return gear1, gear2


def _row_key(ctx: _General, groups: _Groups, axle: _Placed, k: int) -> tuple:
    """What :func:`_nearest_failure` reads of design ``k`` besides its gear grid: its topology,
    axle ratio, engine speed and units' displacements and speed limits."""
    per_unit = (v[k] for v in (*ctx.displacement, *ctx.max_speed))
    return (_topology_of(groups, k), axle.value[k], ctx.w_e[k], *per_unit)


def _topology_of(groups: _Groups, k: int):
    """The topology of design ``k`` (its group in ``groups.rows``)."""
    return next(t for t, rows in groups.rows if k in rows)


def _nearest_failure(ctx: _General, groups: _Groups, k: int, axle, gear1, gear2) -> str:
    """Why design ``k``'s look-ahead found nothing: at the point nearest to fitting among the
    gear ratios ``gear1``, ``gear2`` (shape (P,), paired, [-]; the overall ratios are them
    times ``axle``) and every look-ahead i_o candidate of its topology, the split ratio whose
    bounds cross the most (:func:`pstopt.sizing.general.split_ratio_bounds` and the study's
    bounds, as :meth:`_General.feasible` judges them), with the numbers; else the mechanical
    point (Eq. 7 generalised) that a unit on a planetary reaches within its gear. "" where
    every point fits (nothing to name)."""
    sp = ctx.space
    t = _topology_of(groups, k)
    cand = groups.candidates(t) if groups.look else {}
    if cand and not len(next(iter(cand.values()))):
        return "no tooth set of the design's topology within the study's bounds of i_o"
    size = len(next(iter(cand.values()))) if cand else 1
    g1, g2 = np.repeat(gear1, size), np.repeat(gear2, size)
    planetary = {name: np.tile(v, len(gear1)) for name, v in cand.items()}
    one = ctx.rows(np.full(len(g1), k))
    gears = (g1 * axle, g2 * axle)
    # per point, the split ratio whose bounds cross the most so far (the first of equals), its
    # crossing bounds and which rule holds each; the text is written for the nearest point only
    worst = np.zeros(len(g1))
    worst_ratio = np.zeros(len(g1), np.int64)  # meaningful where worst > 0 only, as the rest
    lo_at, hi_at = np.zeros(len(g1)), np.zeros(len(g1))
    lo_rule, hi_rule = np.zeros(len(g1), np.int64), np.zeros(len(g1), np.int64)
    named = []  # per split ratio: its name and the rules of its lower and upper bounds
    for r, (ratio, (lows, highs)) in enumerate(one.split_bounds(planetary, gears).items()):
        var = sp.variable(ratio)
        lows = [*lows, (var.low, STUDY_BOUND)]
        highs = [*highs, (var.high, STUDY_BOUND)]
        named.append((ratio, [rule for _, rule in lows], [rule for _, rule in highs]))
        lo_all = np.array(np.broadcast_arrays(*[np.broadcast_to(v, g1.shape) for v, _ in lows]))
        hi_all = np.array(np.broadcast_arrays(*[np.broadcast_to(v, g1.shape) for v, _ in highs]))
        lo, hi = np.nanmax(lo_all, 0), np.nanmin(hi_all, 0)
        gap = np.where(lo <= hi * (1 + 1e-12), 0.0, _gap(lo, hi))
        worse = gap > worst
        worst = np.where(worse, gap, worst)
        worst_ratio = np.where(worse, r, worst_ratio)
        lo_at, hi_at = np.where(worse, lo, lo_at), np.where(worse, hi, hi_at)
        lo_rule = np.where(worse, np.nanargmax(lo_all, 0), lo_rule)
        hi_rule = np.where(worse, np.nanargmin(hi_all, 0), hi_rule)
    mech = np.zeros(len(g1), bool)
    if "mechanical_point" in sp.spec.constraints:
        mech = ~one.no_mechanical_point(planetary, gears)
    best = int(np.argmin(np.where(worst > 0, worst, np.where(mech, 0.0, np.inf))))
    if not worst[best] and not mech[best]:
        return ""
    at = ", ".join(
        [
            f"gear_ratio_1 = {g1[best]:.4g}",
            f"gear_ratio_2 = {g2[best]:.4g}",
            *(f"{name} = {v[best]:.4g}" for name, v in planetary.items()),
        ]
    )
    if worst[best]:
        ratio, lows_by, highs_by = named[worst_ratio[best]]
        return (
            f"nearest at {at}: {ratio} needs >= {lo_at[best]:.4g} ({lows_by[lo_rule[best]]}) "
            f"but <= {hi_at[best]:.4g} ({highs_by[hi_rule[best]]})"
        )
    return (
        f"nearest at {at}, every split ratio has an interval but a unit on a planetary "
        "stops within its gear (Eq. (7) generalised)"
    )


def _general_planetaries(
    space: DecodingSpace,
    ctx: _General,
    coords: dict,
    topologies,
    topology,
    planetaries,
    groups: _Groups,
    gears,
    n: int,
):
    """i_o of each planetary of the general decoder, in turn: a buildable tooth set of the
    design's topology within the study's bounds, among those that leave every split ratio an
    interval (with two planetaries, the first where some sampled second one does,
    :data:`LOOKAHEAD_TEETH_2`). ``gears``: the overall ratios i_g i_axle [-]. Returns the
    steps, i_o per planetary (1 where none) and the tooth columns."""
    use_norms = "norms" in space.spec.constraints
    valid = lambda a: np.where(np.isfinite(a), a, 1.0)  # noqa: E731
    first_of = groups.first_of
    steps, planetary, columns = [], {}, {}
    for p in planetaries:
        values, inside = _teeth_of(space, topologies, topology, p)
        c2 = (
            valid(_candidates(space, topologies, topology, LOOKAHEAD_TEETH_2))
            if p == "planetary_ratio" and len(planetaries) == 2
            else None
        )

        def good_rows(_, rows, t, p=p, values=values, inside=inside, c2=c2, chosen=dict(planetary)):  # noqa: B006 (bound per loop, read only)
            row = values[first_of[t]][0]
            cols = np.flatnonzero(inside[first_of[t]][0] & np.isfinite(row))  # the rest: False
            out = np.zeros((len(rows), len(row)), bool)
            g = tuple(x[rows] for x in gears)
            if c2 is not None:  # some second i_o must fit
                out[:, cols] = ctx.fit_pairs(rows, g, p, row[cols], c2[first_of[t]][0])
            else:
                out[:, cols] = ctx.fit_each(rows, g, chosen, p, row[cols])
            return out

        good = (
            _by_topology(groups.rows, good_rows, values, shape=values.shape)
            if use_norms
            else np.zeros(values.shape, bool)
        )
        good &= inside & np.isfinite(values)
        k, ok = _pick(_position(coords, p, n), good if use_norms else inside)
        k_any, _ = _pick(_position(coords, p, n), inside)
        k = np.where(ok, k, k_any)
        chosen = values[np.arange(n), k] if values.shape[1] else np.full(n, np.nan)
        var = space.variable(p)
        bounds = (
            np.full(n, var.low),
            np.full(n, STUDY_BOUND, dtype=object),
            np.full(n, var.high),
            np.full(n, STUDY_BOUND, dtype=object),
        )
        steps.append(
            _placed(
                p,
                var,
                bounds,
                chosen,
                ok,
                label=f"{p} (buildable tooth set of the topology leaving every "
                "split ratio inside its norms)",
            )
        )
        planetary[p] = np.where(np.isfinite(chosen), chosen, 1.0)
        columns.update(teeth_at(space.teeth, topologies, topology, k, p))  # k: into the table
    return steps, planetary, columns


def _general_split_ratios(
    space: DecodingSpace, ctx: _General, arch, coords: dict, planetary, gears, n: int
) -> list:
    """Each split ratio of the general decoder inside its speed and torque norms
    (:func:`pstopt.sizing.general.split_ratio_bounds`, Eqs. 8-11 generalised) and the
    study's bounds, at the placed i_o ``planetary`` and overall ratios ``gears``."""
    bounds = ctx.split_bounds(planetary, gears) if "norms" in space.spec.constraints else {}
    steps = []
    for ratio in ("split_ratio_1", "split_ratio_2"):
        if ratio not in arch.ratio_variables:
            continue
        iv = _Interval.of(space, ratio, n)
        for value, text in bounds.get(ratio, ((), ()))[0]:
            iv = iv.low(value, text)
        for value, text in bounds.get(ratio, ((), ()))[1]:
            iv = iv.high(value, text)
        steps.append(_settle(space, ratio, iv, coords))
    return steps


def _decode_general(
    space: DecodingSpace, arch, units: _Units, coords: dict, topologies, backend: str = "numba"
) -> _Decoded:
    """Any architecture by the general norms (:mod:`pstopt.sizing.general`), norms first:
    the axle and engine speed (capped by a unit on the engine shaft), the gears (with the
    bounds of units linked without ratio, Eqs. 3-4, low gear first, and looking ahead: kept
    where a buildable i_o leaves every split ratio an interval), i_o of a buildable tooth set
    of the design's topology (each planetary) among those that leave every split ratio an
    interval, then each split ratio inside its speed and torque norms."""
    n = len(units.index1)
    disp, nmax = (units.displacement1, units.displacement2), (units.max_speed1, units.max_speed2)
    direct, axle, speed, unit_norms = _general_drive(space, arch, units, coords)
    w_e = speed.value * RPM_TO_RADPS
    ctx = _General(
        space,
        arch,
        disp,
        nmax,
        w_e,
        backend,
        general.split_norms(arch, space.vehicle, space.torques) if backend == "numba" else None,
    )
    topology = np.asarray(coords.get("topology", np.zeros(n)), int)
    planetaries = [p for p in ("planetary_ratio", "planetary_ratio_2") if p in arch.ratio_variables]
    groups = _general_groups(space, planetaries, topologies, topology)
    gear1, gear2 = _general_gears(space, ctx, coords, direct, axle, groups, n)
    gears = (gear1.value * axle.value, gear2.value * axle.value)
    names = np.array(topologies, dtype=object)
    columns = {
        "topology": names[topology] if len(names) else np.full(n, "", dtype=object),
        **{col: np.full(n, np.nan) for col in RATIO_VARIABLES if col not in arch.ratio_variables},
    }
    planetary_steps, planetary, teeth = _general_planetaries(
        space, ctx, coords, topologies, topology, planetaries, groups, gears, n
    )
    columns.update(teeth)
    steps = [
        axle,
        speed,
        gear1,
        gear2,
        *planetary_steps,
        *_general_split_ratios(space, ctx, arch, coords, planetary, gears, n),
    ]
    return _Decoded(tuple(steps), columns, unit_norms)


def _verdict(decoded: _Decoded, use_norms: bool):
    """``norm_violation`` and ``norm_reason``: the unit-level norms, then the first variable
    whose interval is empty (its relative emptiness, at least 1e-6)."""
    n = len(decoded.steps[0].value)
    violation, reason = np.zeros(n), np.full(n, "", dtype=object)
    for norm in decoded.unit_norms if use_norms else ():
        gap = norm.gap
        rows = np.flatnonzero(gap > 0)
        reason[rows] = _joined([reason[rows], norm.reasons(rows).astype(object)])
        violation = np.maximum(violation, gap)
    for step in decoded.steps:
        fresh = ~step.ok & (violation <= 0)
        violation = np.where(fresh, np.maximum(_gap(step.lo, step.hi), 1e-6), violation)
        for k in np.flatnonzero(fresh):  # text for the (rare) rejected designs only
            reason[k] = step.reason(k)
    return violation, reason


def _joined(parts) -> np.ndarray:
    """Per design, the non-empty strings of ``parts`` (arrays of str) joined by "; "."""
    out = np.full(len(parts[0]), "", dtype=object)
    for part in parts:
        out = np.where(out == "", part, np.where(part == "", out, out + "; " + part))
    return out


def decode(
    space: DecodingSpace,
    arch: str,
    coords: dict,
    *,
    choices: dict | None = None,
    backend: str = "numba",
) -> pd.DataFrame:
    """Designs of one architecture from coordinates, as a table (one row per design).

    Parameters
    ----------
    space : DecodingSpace
        A study's design space (:class:`pstopt.studies.space.Space`).
    arch : str
        A catalogue architecture of the study (``hst``, ``pst-oc-paper``, ...).
    coords : dict of numpy.ndarray, shape (n,)
        ``unit1``, ``unit2`` (and ``topology``): indices into the choices; ``x_<variable>``:
        positions in [0, 1] for the free continuous variables (see
        :meth:`pstopt.studies.space.Space.params`).
    choices : dict, optional
        Choice lists ``unit1``, ``unit2``, ``topology`` (default: ``space.choices[arch]``).
    backend : {"numba", "numpy"}
        How the general decoder judges its look-ahead candidates: the compiled norms
        (:func:`pstopt.sizing.general.fits` on :class:`ShaftTables`) or the numpy reference
        (:func:`pstopt.sizing.general.split_ratio_bounds`); the same designs, bit for bit
        (the paper's decoders have one path).

    Returns
    -------
    pandas.DataFrame
        :data:`DESIGN_COLUMNS` (ratios [-], engine speed [rpm]; ratio variables the
        architecture does not use NaN),
        ``norm_violation`` (0 when every norm holds, else the relative emptiness of the first
        empty interval), ``norm_reason`` and ``binds`` (the rules holding each ratio at a bound).
    """
    if backend not in ("numba", "numpy"):
        raise ValueError(f"decode: backend {backend!r}: 'numba' or 'numpy'")
    choices = choices or space.choices[arch]
    n_all = len(np.asarray(coords["unit1"]))
    chunk = GENERAL_CHUNK[backend]
    if arch not in (PAPER_HST, PAPER_PST) and n_all > chunk:  # bounded memory
        return pd.concat(
            [
                decode(
                    space,
                    arch,
                    {k: np.asarray(c)[i : i + chunk] for k, c in coords.items()},
                    choices=choices,
                    backend=backend,
                )
                for i in range(0, n_all, chunk)
            ],
            ignore_index=True,
        )
    units = _chosen_units(space, choices, coords)
    if arch == PAPER_PST:
        decoded = _decode_pst(space, units, coords, choices["topology"])
    elif arch == PAPER_HST:
        decoded = _decode_hst(space, units, coords)
    else:
        decoded = _decode_general(
            space, space.architecture(arch), units, coords, choices["topology"], backend
        )
    violation, reason = _verdict(decoded, "norms" in space.spec.constraints)
    n = len(units.index1)
    ids = np.array(space.unit_ids)
    out = {
        "architecture": np.full(n, arch, dtype=object),
        "family": np.full(n, space.architecture(arch).family, dtype=object),
        "planetary_ratio_2": np.full(n, np.nan),  # a planetary's teeth: NaN without
        **{col: np.full(n, np.nan) for col in ALL_TEETH},  # it (decoders set their own)
        "unit1": ids[units.index1],
        "unit2": ids[units.index2],
        **{s.name: s.value for s in decoded.steps},
        **decoded.columns,
    }
    frame = pd.DataFrame({col: out[col] for col in DESIGN_COLUMNS})
    frame["norm_violation"] = violation
    frame["norm_reason"] = reason
    frame["binds"] = list(_joined([s.binds for s in decoded.steps]))
    return frame
