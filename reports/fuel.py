"""What each design burns: fuel per cycle under each engine-speed control strategy.

For a study's baseline designs (its file's ``baselines``; by default, for the paper's vehicle,
the paper's designs and the torque-converter machine ``paper-tc``, the baseline of today's
loaders) and its front: fuel [kg, L] and mean rate [L/h] on each of the study's
cycles under ``paper`` control (constant engine speed, Section 4.4) and ``best-speed`` (the
fuel-optimal engine speed at every interval: the bound without energy storage), and ``dp``
(dynamic programming with the engine's inertia and a speed-rate limit) for the study's designs.
The converter machine has one strategy: its engine speed follows the converter.
"""

from __future__ import annotations

import pandas as pd

COLUMNS = ("design", "cycle", "control", "fuel_kg", "fuel_l", "fuel_l_per_h", "feasible")


def _rows(name: str, cycle: str, results: pd.DataFrame, control: str) -> list[dict]:
    return [
        {
            "design": name,
            "cycle": cycle,
            "control": control,
            "fuel_kg": float(r["fuel_kg"]),
            "fuel_l": float(r["fuel_l"]),
            "fuel_l_per_h": float(r["fuel_l_per_h"]),
            "feasible": bool(r["feasible"]),
        }
        for _, r in results.iterrows()
    ]


def fuel_control_table(
    space, designs: pd.DataFrame | None = None, labels: list[str] | None = None
) -> pd.DataFrame:
    """Fuel of the study's baseline designs and of ``designs`` (decoded design rows of the study, e.g.
    its front, named by ``labels``) on every cycle of the study, under each strategy that
    applies (see the module docstring); every run is one call of the entry point
    :func:`pstopt.simulate.designs.simulate_designs`."""
    from pstopt.simulate.designs import simulate_designs
    from pstopt.studies.study import baseline_names

    catalog = space.catalog
    references = [
        catalog.design(n) for n in baseline_names(space.spec, space.vehicle.name, catalog)
    ]
    rows: list[dict] = []
    for cycle, _, scenario in space.scenarios:
        for d in references:
            if d.has_converter:  # its engine speed follows the converter: one strategy
                res, _ = simulate_designs(
                    [d],
                    catalog,
                    space.spec.locate(cycle, ".csv"),
                    vehicle=space.spec.locate(space.spec.vehicle, ".toml"),
                )
                rows += _rows(d.name, cycle, res, "converter")
                continue
            for control in ("paper", "best-speed"):
                res, _ = simulate_designs([d], catalog, scenario=scenario, control=control)
                rows += _rows(d.name, cycle, res, control)
        if designs is not None and len(designs):
            front = designs.reset_index(drop=True)
            for control in ("paper", "best-speed", "dp"):
                res, _ = simulate_designs(
                    front, catalog, scenario=scenario, units=space, control=control
                )
                for k, label in enumerate(labels or [f"design {j + 1}" for j in range(len(res))]):
                    rows += _rows(label, cycle, res.iloc[[k]], control)
    return pd.DataFrame(rows, columns=list(COLUMNS))


def fuel_summary(table: pd.DataFrame) -> pd.DataFrame:
    """One row per design and cycle, a column per strategy: ``fuel [L]`` and ``[L/h]``."""
    if table.empty:
        return table
    wide = table.pivot_table(
        index=["design", "cycle"],
        columns="control",
        values=["fuel_l", "fuel_l_per_h"],
        aggfunc="first",
        sort=False,
    )
    order = [c for c in ("paper", "best-speed", "dp", "converter") if c in set(table["control"])]
    wide = wide[[(v, c) for c in order for v in ("fuel_l", "fuel_l_per_h")]]
    wide.columns = [
        f"{control} {'[L]' if value == 'fuel_l' else '[L/h]'}" for value, control in wide.columns
    ]
    feasible = table.groupby(["design", "cycle"], sort=False)["feasible"].all()
    wide["feasible"] = feasible
    return wide.reset_index()
