"""The designs table: many designs as one columnar table, and the one converter each way.

A :class:`~pstopt.domain.Design` is one design as a file gives it; studies, reports and the
simulation entry point (:func:`pstopt.simulate.designs.simulate_designs`) work on a table of
them, one row per design, indexed by the design's name (``name``; a decoded table may keep a
plain row index, whose string is then the name). :func:`designs_table` turns a list of designs
into the table, :func:`table_designs` rows back into designs (exact: ``table_designs(
designs_table(ds, catalog)) == ds``); the simulator's arrays are built from the table by
:func:`pstopt.simulate.batch.batch_from_table` (hydraulic designs) and
:func:`pstopt.simulate.torque_converter.tc_batch_from_table` (torque-converter machines).

Columns (:data:`COLUMNS`; :data:`DESIGN_COLUMNS` are the ones every table has, what the
decoder of :mod:`pstopt.sizing.decode` writes and ``trials.csv`` keeps; the others are
optional and mean their default where absent):

==================== ======== =====================================================================
column               unit     meaning
==================== ======== =====================================================================
architecture         --       name of a catalogue architecture (``catalog/architectures``)
family               --       its family, from the catalogue (``hst``, ``output-coupled``, ...)
unit1, unit2         --       unit ids of ``units.csv`` ("" for a torque-converter machine)
gear_ratio_k         [-]      gearbox ratio of range k = 1, 2, ... (low first); NaN beyond the
                              design's ranges (its last ratio then holds); two always, more
                              columns where a design has more ranges
axle_ratio           [-]      axle (final drive) ratio
engine_speed_rpm     [rpm]    constant engine operating speed (NaN: a torque-converter machine)
topology             --       planetary arrangement (``sun-on-s``, ``ring-on-s``; "" none given)
sun_teeth ...        [teeth]  z_S, z_P, z_R of the first planetary (``sun_teeth``,
                              ``planet_teeth``, ``ring_teeth``) and the second (``*_2``); NaN
                              where not given or no such planetary
planetary_ratio      [-]      i_o of the Willis form, Eq. (6) (NaN: the architecture has none)
planetary_ratio_2    [-]      i_o of the second planetary (compound architectures)
split_ratio_1        [-]      i1 = abs(n_R / n_1), Eq. (10)
split_ratio_2        [-]      i2 = abs(n_2 / n_S), Eq. (8)
vehicle              --       catalogue vehicle (None: the scenario's, else ``paper-10t``)
engine               --       catalogue engine (None: the scenario's)
control              --       engine-speed control strategy (None: the paper's constant speed)
torque_converter     --       the converter of a torque-converter machine (None: hydraulic)
shift_speed_k_kmh    [km/h]   upshift speed from range k to k + 1 (torque converter; NaN none)
description, source  --       the design's provenance text
extra                --       the file's free-form ``[extra]`` table (a dict)
==================== ======== =====================================================================
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd

from pstopt.domain import Design
from pstopt.sizing.teeth import ALL_TEETH

#: The ratio variables an architecture may use (NaN in a design that does not).
RATIO_VARIABLES = ("planetary_ratio", "planetary_ratio_2", "split_ratio_1", "split_ratio_2")

#: Columns every designs table has (a decoded one and ``trials.csv`` in this order).
DESIGN_COLUMNS = (
    "architecture",
    "family",
    "unit1",
    "unit2",
    "gear_ratio_1",
    "gear_ratio_2",
    "axle_ratio",
    "engine_speed_rpm",
    "topology",
    *ALL_TEETH,
    "planetary_ratio",
    "planetary_ratio_2",
    "split_ratio_1",
    "split_ratio_2",
)

#: Optional columns (absent: every design has the default of :class:`~pstopt.domain.Design`).
OPTIONAL_COLUMNS = (
    "vehicle",
    "engine",
    "control",
    "torque_converter",
    "description",
    "source",
    "extra",
)

#: All columns but the numbered ones beyond two ranges (``gear_ratio_3``, ...) and the shift
#: speeds (``shift_speed_1_kmh``, ...), whose count follows the designs.
COLUMNS = DESIGN_COLUMNS + OPTIONAL_COLUMNS

_GEAR = re.compile(r"gear_ratio_(\d+)$")
_SHIFT = re.compile(r"shift_speed_(\d+)_kmh$")


def _numbered(table: pd.DataFrame, pattern: re.Pattern) -> list[str]:
    """The table's columns matching ``pattern``, by their number."""
    found = [(int(m.group(1)), c) for c in table.columns if (m := pattern.match(str(c)))]
    return [c for _, c in sorted(found)]


def gear_columns(table: pd.DataFrame) -> list[str]:
    """The gearbox-ratio columns ``gear_ratio_1``, ``gear_ratio_2``, ... of a table, in order."""
    return _numbered(table, _GEAR)


def shift_columns(table: pd.DataFrame) -> list[str]:
    """The shift-speed columns ``shift_speed_1_kmh``, ... of a table, in order."""
    return _numbered(table, _SHIFT)


def gear_ratios(table: pd.DataFrame) -> np.ndarray:
    """The gearbox ratios as an array (n, G): G the most ranges any row has; a row with fewer
    repeats its last ratio (the kernels' convention). [-]"""
    ratios = table[gear_columns(table)].to_numpy(float)
    used = ~np.isnan(ratios)
    width = max(int(used.any(axis=0).nonzero()[0].max(initial=0)) + 1, 1)
    ratios = ratios[:, :width]
    last = np.maximum.accumulate(np.where(used[:, :width], np.arange(width), 0), axis=1)
    return np.take_along_axis(ratios, last, axis=1)


def _none_to_nan(value) -> float:
    return np.nan if value is None else float(value)


def designs_table(designs: list[Design], catalog) -> pd.DataFrame:
    """Designs as a designs table (:data:`COLUMNS`, indexed by ``name``): the one converter
    from :class:`~pstopt.domain.Design`. ``family`` comes from ``catalog``'s architectures."""
    family = {a: catalog.architecture(a).family for a in {d.architecture for d in designs}}
    n_gears = max([2, *(len(d.gearbox_ratios) for d in designs)])
    n_shifts = max([0, *(len(d.shift_speeds_kmh) for d in designs)])
    columns: dict[str, list] = {c: [] for c in COLUMNS}
    columns.update({f"gear_ratio_{k + 1}": [] for k in range(n_gears)})
    columns.update({f"shift_speed_{k + 1}_kmh": [] for k in range(n_shifts)})
    for d in designs:
        row = {
            "family": family[d.architecture],
            **{c: _none_to_nan(getattr(d, c)) for c in (*ALL_TEETH, *RATIO_VARIABLES)},
            **{
                c: getattr(d, c)
                for c in (
                    "architecture",
                    "unit1",
                    "unit2",
                    "axle_ratio",
                    "engine_speed_rpm",
                    "topology",
                    *OPTIONAL_COLUMNS,
                )
            },
        }
        row.update({f"gear_ratio_{k + 1}": float(r) for k, r in enumerate(d.gearbox_ratios)})
        row.update({f"shift_speed_{k + 1}_kmh": float(s) for k, s in enumerate(d.shift_speeds_kmh)})
        for column, values in columns.items():
            values.append(row.get(column, np.nan))
    table = pd.DataFrame(columns, index=pd.Index([d.name for d in designs], name="name"))
    order = [
        *DESIGN_COLUMNS[:6],
        *(f"gear_ratio_{k + 1}" for k in range(2, n_gears)),
        *DESIGN_COLUMNS[6:],
        *OPTIONAL_COLUMNS[:4],
        *(f"shift_speed_{k + 1}_kmh" for k in range(n_shifts)),
        *OPTIONAL_COLUMNS[4:],
    ]
    return table[order]


def _present(value) -> bool:
    return not (value is None or (isinstance(value, float) and np.isnan(value)))


def table_designs(table: pd.DataFrame) -> list[Design]:
    """Rows of a designs table as designs: the one converter to :class:`~pstopt.domain.Design`
    (a decoded table's rows too; absent optional columns give the defaults)."""
    gears, shifts = gear_columns(table), shift_columns(table)
    teeth = [c for c in ALL_TEETH if c in table]
    ratios = [c for c in RATIO_VARIABLES if c in table]
    optional = [c for c in OPTIONAL_COLUMNS if c in table]
    out = []
    for name, row in zip(table.index, table.to_dict("records")):
        extras = {c: row[c] for c in optional}
        for c in ("description", "source"):
            if c in extras and not isinstance(extras[c], str):
                extras[c] = ""
        if "extra" in extras and not isinstance(extras["extra"], dict):
            extras["extra"] = {}
        out.append(
            Design(
                name=str(name),
                architecture=row["architecture"],
                unit1=row["unit1"],
                unit2=row["unit2"],
                axle_ratio=float(row["axle_ratio"]),
                engine_speed_rpm=float(row["engine_speed_rpm"]),
                gearbox_ratios=tuple(float(row[c]) for c in gears if _present(row[c])),
                shift_speeds_kmh=tuple(float(row[c]) for c in shifts if _present(row[c])),
                topology=row.get("topology") if isinstance(row.get("topology"), str) else "",
                **{c: float(row[c]) if _present(row[c]) else None for c in ratios},
                **{c: int(row[c]) if _present(row[c]) else None for c in teeth},
                **{"engine": None, **{c: v if _present(v) else None for c, v in extras.items()}},
            )
        )
    return out
