"""Figures in the style of the paper's Figs. 10-14, for one or more designs.

Built on :class:`matplotlib.figure.Figure` and saved directly: no pyplot, and the user's
matplotlib backend is left as it is.
"""

from __future__ import annotations

from matplotlib.figure import Figure


def plot_traces(traces: dict, path, title: str = ""):
    """Commanded vs actual speed, displacements, Unit 2 torque, engine power, efficiency.

    ``traces`` maps a design name to its trace table (see ``quasistatic.trace``); ``path`` is a
    file name or a binary file object (PNG).
    """
    fig = Figure(figsize=(9, 13), layout="constrained")
    axes = fig.subplots(5, 1, sharex=True)
    for name, tr in traces.items():
        t = tr["time_s"]
        (line,) = axes[0].plot(t, tr["speed_kmh"], label=f"{name}")
        axes[0].plot(t, tr["speed_cmd_kmh"], ls=":", color="k", lw=0.8)
        axes[1].plot(t, 100 * tr["beta1"], color=line.get_color(), label=f"{name} Unit 1")
        axes[1].plot(t, 100 * tr["beta2"], color=line.get_color(), ls="--", label=f"{name} Unit 2")
        axes[2].plot(t, tr["unit2_torque_nm"], color=line.get_color(), label=name)
        axes[3].plot(t, tr["engine_power_kw"], color=line.get_color(), label=name)
        axes[4].plot(t, 100 * tr["efficiency"], color=line.get_color(), label=name)
    labels = (
        "vehicle speed [km/h]\n(dotted: command)",
        "displacement [%]\n(+ pump, - motor)",
        "Unit 2 torque [N m]",
        "engine power [kW]",
        "powertrain efficiency [%]",
    )
    for ax, label in zip(axes, labels):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    axes[4].set_ylim(0, 105)
    axes[-1].set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=110)
    return path
