"""Efficiency map of a catalogue unit from its loss model (``pstopt catalog plot-unit``)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pstopt.domain import WILSON_KEYS  # noqa: E402
from pstopt.errors import InputError, Problem  # noqa: E402
from pstopt.simulate.losses import unit_efficiency  # noqa: E402
from pstopt.units import BAR_TO_PA, RPM_TO_RADPS, cc_per_rev_to_m3_per_rad  # noqa: E402

#: Displacement fractions drawn, one panel each. [-]
FRACTIONS = (1.0, 0.6, 0.3)


def plot_unit_map(catalog, unit_id: str, path, *, pump: bool = True, max_dp_bar: float = 400.0):
    """Total efficiency over speed x dp at several displacements, from the unit's loss model."""
    if unit_id not in catalog.units.index:
        known = ", ".join(catalog.units.index)
        raise InputError(Problem("units.csv", None, "id", f"no unit of that id; known ids: {known}", unit_id))
    row = catalog.units.loc[unit_id]
    spec = catalog.loss_model(row["loss_model"])
    coefficients = np.array([spec.params[k] for k in WILSON_KEYS])
    d = cc_per_rev_to_m3_per_rad(float(row["displacement_cc"]))
    speed_rpm = np.linspace(0.1 * row["max_speed_rpm"], row["max_speed_rpm"], 80)
    dp_bar = np.linspace(20.0, max_dp_bar, 80)
    n, p = np.meshgrid(speed_rpm, dp_bar)
    fig, axes = plt.subplots(1, len(FRACTIONS), figsize=(4.2 * len(FRACTIONS), 4), sharey=True,
                             constrained_layout=True)
    levels = np.arange(0.40, 0.96, 0.02)
    for ax, x in zip(axes, FRACTIONS):
        eff = unit_efficiency(d, coefficients, n * RPM_TO_RADPS, p * BAR_TO_PA, x, pump=pump)
        cs = ax.contourf(n, p, np.clip(eff, levels[0], levels[-1]), levels=levels, cmap="viridis")
        lines = ax.contour(n, p, eff, levels=levels[::5], colors="white", linewidths=0.6)
        ax.clabel(lines, fmt="%.2f", fontsize=7)
        ax.set_title(f"displacement {100 * x:.0f} %")
        ax.set_xlabel("speed [rpm]")
    axes[0].set_ylabel("dp [bar]")
    fig.colorbar(cs, ax=axes, label="total efficiency [-]")
    fig.suptitle(f"{unit_id} ({row['displacement_cc']:.0f} cc/rev) as a {'pump' if pump else 'motor'}: "
                 f"loss model {spec.name}")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
