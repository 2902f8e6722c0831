"""The exhaustive grid of a study's design space: the ground truth a search is checked against.

Every choice (Unit 1, Unit 2, topology) times ``points`` positions in [0, 1] per free continuous
variable (``grid`` of the variable, else ``[grid] points`` of the study), decoded inside the norm
intervals exactly as the search decodes its trials (:mod:`pstopt.studies.space`), so the grid
and the search cover the same space. Enumerated in chunks of flat indices, each chunk decoded and
simulated as one vectorised batch; only designs that meet the norms are simulated and kept.
"""

from __future__ import annotations

import time

import numpy as np
import pandas as pd

from pstopt.studies.space import Space, decode, evaluate


def grid_axes(space: Space, arch: str) -> dict[str, np.ndarray]:
    """The values of each coordinate on the grid: choice indices or positions."""
    axes = {}
    for p in space.params(arch):
        if p.kind == "choice":
            axes[p.name] = np.arange(len(p.choices))
        else:
            var = space.variable(p.name[2:])
            m = var.grid or space.spec.grid_points
            axes[p.name] = np.linspace(0.0, 1.0, m) if m > 1 else np.array([0.5])
    return axes


def grid_size(space: Space) -> dict[str, int]:
    """Grid points per architecture (before the norms' rejections)."""
    return {a: int(np.prod([len(v) for v in grid_axes(space, a).values()]))
            for a in space.spec.architectures}


def run_grid(space: Space, *, chunk: int = 20_000, backend: str = "auto",
             progress=None) -> tuple[pd.DataFrame, dict]:
    """Evaluate the whole grid; returns the simulated designs and counts.

    ``progress(done, total)`` is called after each chunk. The counts are ``points`` (grid
    points), ``evaluations`` (simulated designs), ``rejected`` (ruled out by the norms or not
    buildable) and ``seconds``.
    """
    t0 = time.perf_counter()
    sizes = grid_size(space)
    total = sum(sizes.values())
    frames, done, rejected, index0 = [], 0, 0, 0
    for arch in space.spec.architectures:
        axes = grid_axes(space, arch)
        names, values = list(axes), list(axes.values())
        shape = tuple(len(v) for v in values)
        for start in range(0, sizes[arch], chunk):
            flat = np.arange(start, min(start + chunk, sizes[arch]))
            idx = np.unravel_index(flat, shape)
            coords = {name: vals[i] for name, vals, i in zip(names, values, idx)}
            designs = decode(space, arch, coords)
            designs.index = index0 + flat
            ok = designs["norm_violation"].to_numpy() <= 0
            rejected += int((~ok).sum())
            if ok.any():
                frames.append(evaluate(space, designs[ok], backend=backend))
            done += len(flat)
            if progress is not None:
                progress(done, total)
        index0 += sizes[arch]
    frame = pd.concat(frames) if frames else pd.DataFrame()
    frame.index.name = "grid_point"
    frame = frame.reset_index()
    return frame, {"points": total, "evaluations": len(frame), "rejected": rejected,
                   "seconds": time.perf_counter() - t0, "points_per_architecture": sizes}
