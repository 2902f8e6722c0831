"""Fuel map of a catalogue engine with its full-load curve and, optionally, the operating points
of simulated designs (``pstopt catalog plot-engine``).

Built on :class:`matplotlib.figure.Figure` (no pyplot state, the user's backend untouched).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from pstopt.domain import Engine
from pstopt.simulate.engine import engine_fuel_rate, full_load_torque
from pstopt.units import RPM_TO_RADPS

#: BSFC levels of the filled contours. [g/kWh]
LEVELS = np.arange(200.0, 340.0, 5.0)
#: Lowest torque drawn, where BSFC is still finite. [N m]
MIN_TORQUE_NM = 10.0


def bsfc_grid(engine: Engine, points: int = 120) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """BSFC [g/kWh] of an engine on a speed [rpm] x torque [N m] grid (shape (torque, speed))
    from its fuel map (or Willans line), NaN above the full-load curve; speeds over the map's
    range where it has one, else over the full-load curve's."""
    fuel_map = engine.fuel_map
    speeds = fuel_map.speed_rpm if fuel_map is not None else engine.curve_speed_rpm
    top = max(engine.curve_torque_nm)
    n, t = np.meshgrid(
        np.linspace(min(speeds), max(speeds), points), np.linspace(MIN_TORQUE_NM, top, points)
    )
    w = n * RPM_TO_RADPS
    bsfc = engine_fuel_rate(engine, w, t) / (w * t) * 3.6e9
    full = full_load_torque(engine, w)
    return n, t, np.where(t <= full, bsfc, np.nan)


def engine_map(engine: Engine, traces: dict | None = None, title: str = "") -> Figure:
    """BSFC contours, the full-load curve, the map's grid (and its lowest torque, below which
    the Willans line extends it) and each trace's operating points (engine speed and brake
    torque per interval, ``quasistatic.trace`` columns)."""
    n, t, bsfc = bsfc_grid(engine)
    fig = Figure(figsize=(10, 6.5) if traces else (8.5, 6), layout="constrained")
    if traces:  # the map, and beside it the time each design spends at each torque
        ax, side = fig.subplots(1, 2, sharey=True, width_ratios=(4, 1))
    else:
        ax, side = fig.subplots(), None
    filled = ax.contourf(
        n, t, np.clip(bsfc, LEVELS[0], LEVELS[-1]), levels=LEVELS, cmap="viridis_r"
    )
    lines = ax.contour(n, t, bsfc, levels=LEVELS[::2], colors="white", linewidths=0.5)
    ax.clabel(lines, fmt="%.0f", fontsize=7)
    fig.colorbar(filled, ax=ax, label="BSFC [g/kWh]")
    speed, torque = np.asarray(engine.curve_speed_rpm), np.asarray(engine.curve_torque_nm)
    ax.plot(speed, torque, color="black", lw=2, label="full-load curve")
    fuel_map = engine.fuel_map
    if fuel_map is not None:
        grid_n, grid_t = np.meshgrid(fuel_map.speed_rpm, fuel_map.torque_nm)
        ax.plot(grid_n.ravel(), grid_t.ravel(), "+", color="0.3", ms=5, label="map grid points")
        ax.axhline(
            fuel_map.torque_nm[0],
            color="0.3",
            ls=":",
            lw=1,
            label="lowest mapped torque (Willans line below)",
        )
    lowest = 0.0
    low = min([0.0] + [float(tr["engine_torque_nm"].min()) for tr in (traces or {}).values()])
    bins = np.linspace(low, torque.max(), 40)
    for (name, tr), marker in zip((traces or {}).items(), "o^sDv"):
        dt = np.diff(tr["time_s"].to_numpy(), append=tr["time_s"].iloc[-1])
        dt[-1] = dt[-2] if len(dt) > 1 else 0.0  # the last interval as the one before it
        points = ax.scatter(
            tr["engine_speed_rpm"],
            tr["engine_torque_nm"],
            s=16,
            marker=marker,
            alpha=0.45,
            edgecolors="none",
            label=f"{name}: operating points",
        )
        side.hist(
            tr["engine_torque_nm"],
            bins=bins,
            weights=dt,
            orientation="horizontal",
            histtype="step",
            lw=1.5,
            color=points.get_facecolor()[0][:3],
            label=name,
        )
        lowest = min(lowest, float(np.nanmin(tr["engine_torque_nm"])))
    if side is not None:
        side.set_xlabel("time at torque [s]")
        side.grid(alpha=0.3)
    ax.set_xlim(n.min() * 0.97, max(n.max(), speed.max()) * 1.01)
    ax.set_ylim(min(0.0, lowest * 1.1), 1.05 * torque.max())
    if lowest < 0:
        ax.axhline(0.0, color="black", lw=0.6)
    ax.set_xlabel("engine speed [rpm]")
    ax.set_ylabel("brake torque [N m]")
    source = (
        f"fuel map {fuel_map.file}"
        if fuel_map is not None
        else f"no fuel map: Willans line, efficiency {engine.willans_efficiency:g}"
    )
    ax.set_title(title or f"{engine.name}: {source}", fontsize=10)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncols=3, fontsize=8)
    return fig


def plot_engine_map(engine: Engine, path, traces: dict | None = None, title: str = ""):
    """Write :func:`engine_map` to ``path`` (format from its suffix); returns ``path``."""
    engine_map(engine, traces, title).savefig(path, dpi=110)
    return path
