"""A bound on a cycle before any design: the power it needs against the engine's best.

Through a lossless transmission of any ratio, the engine must deliver at each interval of the
cycle at least the wheel power T_W w_W of the road load (Eq. 24, :func:`.cycles.road_load`)
plus the work hydraulics' power ``work_power_kw``; a braking interval's wheel power (negative)
may feed the work hydraulics. The engine gives at most the peak of T_E,100%(n) w over its
full-load curve (Eq. 13 at full throttle) within the engine speeds a design may use. Where the
need exceeds that peak, no design with that engine can meet the cycle: a real one also loses
power in its units and gears and spins up its rotating parts, so it fails there or earlier.
(Left out: kinetic energy a design's rotating parts may give back while they slow down.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pstopt.domain import Engine
from pstopt.units import RPM_TO_RADPS

from .cycles import RoadLoad


def peak_engine_power_w(
    engine: Engine, speed_range_rpm: tuple[float, float] | None = None
) -> tuple[float, float]:
    """Peak of T_E,100%(n) w over the full-load curve within ``speed_range_rpm`` (Eq. 13).

    The curve is linear between its points, so the power is quadratic there: each segment's
    peak is at an end or at its vertex. Returns (power [W], speed [rpm]).
    """
    speeds = np.asarray(engine.curve_speed_rpm, float)
    torques = np.asarray(engine.curve_torque_nm, float)
    lo, hi = speed_range_rpm if speed_range_rpm is not None else (speeds[0], speeds[-1])
    n0, n1, t0, t1 = speeds[:-1], speeds[1:], torques[:-1], torques[1:]
    slope = (t1 - t0) / (n1 - n0)  # T = t0 + slope (n - n0)
    vertex = np.where(slope < 0, (slope * n0 - t0) / np.where(slope < 0, 2 * slope, 1.0), n0)
    candidates = np.concatenate([speeds, vertex, [lo, hi]])
    candidates = candidates[(candidates >= lo) & (candidates <= hi)]
    power = np.interp(candidates, speeds, torques) * candidates * RPM_TO_RADPS
    k = int(np.argmax(power))
    return float(power[k]), float(candidates[k])


@dataclass(frozen=True)
class CycleBound:
    """What a cycle needs at each interval through a lossless transmission, shape ``(T,)``."""

    time_s: np.ndarray  # interval midpoints [s]
    wheel_torque_nm: np.ndarray  # T_W [N m]
    wheel_power_w: np.ndarray  # T_W w_W [W]
    work_power_w: np.ndarray  # work hydraulics [W]
    need_w: np.ndarray  # wheel + work power the engine must give [W]
    available_w: float  # peak engine power within the speed range [W]
    available_speed_rpm: float  # the speed of that peak [rpm]

    @property
    def shortfall_w(self) -> np.ndarray:
        """Need beyond the engine's peak (0 where it suffices). [W]"""
        return np.maximum(self.need_w - self.available_w, 0.0)

    @property
    def first_infeasible(self) -> int | None:
        """Index of the first interval no design can meet, or None."""
        over = np.flatnonzero(self.need_w > self.available_w)
        return int(over[0]) if over.size else None


def cycle_power_bound(
    load: RoadLoad, engine: Engine, speed_range_rpm: tuple[float, float] | None = None
) -> CycleBound:
    """The cycle's need at each interval against the engine's peak power (lossless).

    Parameters
    ----------
    load : RoadLoad
        The cycle's road load for the vehicle (Eq. 24).
    engine : Engine
        Full-load curve T_E,100%(n) [N m over rpm].
    speed_range_rpm : tuple of float, optional
        Engine speeds a design may run at (a study's bounds); default the whole curve. [rpm]
    """
    wheel_power = load.wheel_torque_nm * load.wheel_speed_radps
    need = wheel_power + load.work_power_w
    available, at_speed = peak_engine_power_w(engine, speed_range_rpm)
    return CycleBound(
        load.time_s, load.wheel_torque_nm, wheel_power, load.work_power_w, need, available, at_speed
    )
