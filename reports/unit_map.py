"""Efficiency map of a catalogue unit from its loss model (``pstopt catalog plot-unit``).

Built on :class:`matplotlib.figure.Figure` (no pyplot state, the user's backend untouched).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from pstopt.errors import InputError, Problem
from pstopt.simulate.batch import unit_table
from pstopt.simulate.losses import unit_efficiency
from pstopt.units import BAR_TO_PA, RPM_TO_RADPS

#: Displacement fractions drawn, one panel each. [-]
FRACTIONS = (1.0, 0.6, 0.3)
#: Efficiency levels of the filled contours. [-]
LEVELS = np.arange(0.40, 0.96, 0.02)


def efficiency_grid(
    catalog, unit_id: str, *, pump: bool = True, max_dp_bar: float = 400.0
) -> tuple[np.ndarray, np.ndarray, dict[float, np.ndarray]]:
    """Total efficiency [-] of a catalogue unit on a speed [rpm] x dp [bar] grid at each of the
    :data:`FRACTIONS` of displacement, from the unit's loss model: the Wilson form (Eqs. 15-16)
    or the Eq. (19) polynomial. Returns ``(speed_rpm, dp_bar, {fraction: efficiency})``, the
    grids of shape (dp, speed)."""
    if unit_id not in catalog.units.index:
        known = ", ".join(catalog.units.index)
        raise InputError(
            Problem("units.csv", None, "id", f"no unit of that id; known ids: {known}", unit_id)
        )
    row = catalog.units.loc[unit_id]
    d, _, wilson, poly, degree = unit_table(catalog)[unit_id]
    n, p = np.meshgrid(
        np.linspace(0.1 * row["max_speed_rpm"], row["max_speed_rpm"], 80),
        np.linspace(20.0, max_dp_bar, 80),
    )
    return (
        n,
        p,
        {
            x: unit_efficiency(
                d, wilson, n * RPM_TO_RADPS, p * BAR_TO_PA, x, pump=pump, poly=poly, degree=degree
            )
            for x in FRACTIONS
        },
    )


def unit_map(catalog, unit_id: str, *, pump: bool = True, max_dp_bar: float = 400.0) -> Figure:
    """The efficiency map of :func:`efficiency_grid`, one panel per displacement fraction."""
    n, p, grids = efficiency_grid(catalog, unit_id, pump=pump, max_dp_bar=max_dp_bar)
    row = catalog.units.loc[unit_id]
    fig = Figure(figsize=(4.2 * len(grids), 4), layout="constrained")
    axes = fig.subplots(1, len(grids), sharey=True)
    for ax, (x, eff) in zip(axes, grids.items()):
        cs = ax.contourf(n, p, np.clip(eff, LEVELS[0], LEVELS[-1]), levels=LEVELS, cmap="viridis")
        lines = ax.contour(n, p, eff, levels=LEVELS[::5], colors="white", linewidths=0.6)
        ax.clabel(lines, fmt="%.2f", fontsize=7)
        ax.set_title(f"displacement {100 * x:.0f} %")
        ax.set_xlabel("speed [rpm]")
    axes[0].set_ylabel("dp [bar]")
    fig.colorbar(cs, ax=axes, label="total efficiency [-]")
    fig.suptitle(
        f"{unit_id} ({row['displacement_cc']:.0f} cc/rev) as a {'pump' if pump else 'motor'}: "
        f"loss model {row['loss_model']}"
    )
    return fig


def plot_unit_map(catalog, unit_id: str, path, *, pump: bool = True, max_dp_bar: float = 400.0):
    """Write :func:`unit_map` to ``path`` (format from its suffix); returns ``path``."""
    unit_map(catalog, unit_id, pump=pump, max_dp_bar=max_dp_bar).savefig(path, dpi=110)
    return path
