"""The exhaustive grid of a study's design space: the ground truth a search is checked against.

Every choice (Unit 1, Unit 2, topology) times ``points`` positions in [0, 1] per free continuous
variable (``grid`` of the variable, else ``[grid] points`` of the study), decoded inside the norm
intervals exactly as the search decodes its trials (:mod:`pstopt.sizing.decode`), so the grid
and the search cover the same space. Enumerated in chunks of flat indices, each chunk decoded and
simulated as one vectorised batch; only designs that meet the norms are simulated and kept.
"""

from __future__ import annotations

import time

import numpy as np
import pandas as pd

from pstopt.sizing.decode import decode
from pstopt.studies.scoring import evaluate
from pstopt.studies.space import Space, grid_axes, grid_size


def iter_grid(
    space: Space,
    *,
    chunk: int = 20_000,
    backend: str = "auto",
    progress=None,
    counts: dict | None = None,
):
    """The grid's simulated designs, one evaluated chunk (a table with ``grid_point``) at a
    time, so that no more than a chunk is held: the grid is enumerated in chunks of flat
    indices, each decoded and simulated as one vectorised batch.

    ``progress(done, total)`` is called after each chunk; ``counts`` (a dict, optional) is
    filled as :func:`run_grid` describes, complete when the iterator is exhausted.
    """
    t0 = time.perf_counter()
    sizes = grid_size(space)
    total = sum(sizes.values())
    counts = {} if counts is None else counts
    counts.update(
        points=total, evaluations=0, rejected=0, seconds=0.0, points_per_architecture=sizes
    )
    done, index0 = 0, 0
    for arch in space.spec.architectures:
        axes = grid_axes(space, arch)
        names, values = list(axes), list(axes.values())
        shape = tuple(len(v) for v in values)
        for start in range(0, sizes[arch], chunk):
            flat = np.arange(start, min(start + chunk, sizes[arch]))
            idx = np.unravel_index(flat, shape)
            coords = {name: vals[i] for name, vals, i in zip(names, values, idx)}
            designs = decode(space, arch, coords)
            designs.index = pd.Index(index0 + flat, name="grid_point")
            ok = designs["norm_violation"].to_numpy() <= 0
            counts["rejected"] += int((~ok).sum())
            done += len(flat)
            if ok.any():
                frame = evaluate(space, designs[ok], backend=backend).reset_index()
                counts["evaluations"] += len(frame)
                counts["seconds"] = time.perf_counter() - t0
                if progress is not None:
                    progress(done, total)
                yield frame
            elif progress is not None:
                progress(done, total)
        index0 += sizes[arch]
    counts["seconds"] = time.perf_counter() - t0


def run_grid(
    space: Space, *, chunk: int = 20_000, backend: str = "auto", progress=None
) -> tuple[pd.DataFrame, dict]:
    """Evaluate the whole grid; returns the simulated designs and counts.

    Holds every row: for a large grid write it with :func:`write_grid` instead. ``progress(done,
    total)`` is called after each chunk. The counts are ``points`` (grid points),
    ``evaluations`` (simulated designs), ``rejected`` (ruled out by the norms or not
    buildable), ``seconds`` and ``points_per_architecture``.
    """
    counts: dict = {}
    frames = list(iter_grid(space, chunk=chunk, backend=backend, progress=progress, counts=counts))
    frame = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
    counts["seconds"] = counts.get("seconds", 0.0)
    return frame, counts


def write_grid(
    space: Space,
    out,
    *,
    chunk: int = 20_000,
    backend: str = "auto",
    csv=None,
    progress=None,
    meta: dict | None = None,
) -> tuple[dict, dict, pd.DataFrame]:
    """Evaluate the grid chunk by chunk straight into a results folder (``trials.parquet``,
    ``trials.csv`` while small, see :class:`pstopt.studies.results.TrialsWriter`), keeping
    only the Pareto front and the best feasible row per architecture in memory. Returns
    ``(paths, counts, front)``: the counts of :func:`run_grid` with ``feasible`` and
    ``best`` (architecture -> best feasible row by the first objective), ``fronts``
    (architecture -> its own front) and ``rows_by_architecture``; ``meta`` joins
    ``run.json``."""
    from pstopt.studies.results import TrialsWriter
    from pstopt.studies.search import STORED_COLUMNS

    columns = ["grid_point", *STORED_COLUMNS]
    counts: dict = {}
    with TrialsWriter(out, space.spec, csv=csv, columns=columns) as writer:
        for frame in iter_grid(
            space, chunk=chunk, backend=backend, progress=progress, counts=counts
        ):
            writer.write(frame)
        counts["feasible"] = writer.feasible
        paths = writer.close({"mode": "grid", **counts, **(meta or {})}, columns=columns)
    return (
        paths,
        {
            **counts,
            "best": writer.best,
            "fronts": writer.fronts,
            "rows_by_architecture": writer.rows_by_architecture,
        },
        writer.front,
    )
