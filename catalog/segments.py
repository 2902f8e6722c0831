"""Drive cycles written as breakpoints (``cycles/NAME.segments.toml``), sampled into a cycle table.

Each column of the cycle table (``CycleTable``) is a list of ``[time_s, value]`` points, linear
between points; a repeated time is a step (the later value holds from that time on). The file's
keys are in :data:`pstopt.catalog.schemas.SEGMENTS` (``gear`` and ``work_power_kw`` optional, as
in the cycle table); the sampled values are checked against
``CycleTable``, each problem reported at the line of its column's key.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from pstopt.catalog.schemas import SEGMENT_COLUMNS


def sample_points(points, time_s: np.ndarray) -> np.ndarray:
    """Linear between ``[time, value]`` points; a repeated time is a step (right-continuous)."""
    pts = np.asarray(points, dtype=float)
    t, v = pts[:, 0], pts[:, 1]
    # Split at steps so each piece is strictly increasing in time, then interpolate piecewise.
    out = np.empty_like(time_s)
    piece_starts = np.flatnonzero(np.r_[True, np.diff(t) == 0.0])
    piece_ends = np.r_[piece_starts[1:], len(t)]
    for start, end in zip(piece_starts, piece_ends):  # a handful of pieces, not time steps
        lo = t[start]
        hi = t[end - 1] if end < len(t) else np.inf
        sel = (time_s >= lo) & (time_s < hi) if end < len(t) else time_s >= lo
        out[sel] = np.interp(time_s[sel], t[start:end], v[start:end])
    return out


def sample(data: dict) -> pd.DataFrame:
    """The validated keys of a segments file sampled at ``dt_s`` from 0 to ``end_s``; float
    columns (``gear`` not rounded, so that a gear between whole numbers shows as such)."""
    n = int(round(data["end_s"] / data["dt_s"])) + 1
    time_s = np.round(np.arange(n) * data["dt_s"], 10)
    table = {"time_s": time_s}
    for column in SEGMENT_COLUMNS:
        if column in data:  # gear and work_power_kw are optional
            table[column] = sample_points(data[column], time_s)
    return pd.DataFrame(table)


def cycle_table(data: dict) -> pd.DataFrame:
    """The cycle table of a validated segments file, ``gear`` int (as ``Catalog.cycle``);
    ``gear`` and ``work_power_kw`` only where the file gives them."""
    df = sample(data)
    if "gear" in df:
        df["gear"] = df["gear"].round().astype(int)
    return df
