"""The two-level search's inner level: the continuous ratios of discrete cells by a batched,
vectorised differential evolution.

A *cell* is one combination of an architecture's choices (Unit 1, Unit 2, topology). The cost,
displacement and mass of a design depend on its cell only; for a fixed cell the energy (or fuel)
front needs only its least value. The outer level (optuna, :mod:`pstopt.studies.search`) picks
cells; this module minimises the first energy-like objective over the positions ``x_*`` of the
cell's free ratios (positions in [0, 1] inside the norm intervals, :mod:`pstopt.sizing.decode`).

Every cell of a batch evolves its own population with its own random stream (so a cell's result
depends only on its cell and seed, not on the batch it ran in), but each generation of all cells
is decoded and simulated as one vectorised batch (:func:`pstopt.studies.scoring.evaluate`):
thousands of designs per call. The strategy is DE/current-to-best/1/bin (Storn & Price 1997,
J. Global Optim. 11:341) with positions clipped to [0, 1] (the norm-bound optima lie on the
bounds; trial vectors beyond them land exactly there), initialised by a scrambled Sobol
sample on [-m, 1 + m] clipped (as the outer sampler's :data:`POSITION_MARGIN`). Selection by
Deb's feasibility rules (Comput. Methods Appl. Mech. Eng. 186:311, 2000): feasible before
infeasible, the feasible by objective, the infeasible by constraint violation.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd

from pstopt.sizing.decode import decode
from pstopt.studies.scoring import evaluate
from pstopt.studies.space import Space
from pstopt.studies.study import OBJECTIVES

#: Population per free ratio (population = this x dimensions, at least :data:`MIN_POPULATION`);
#: DE's usual 5-10 x d (Storn & Price 1997), the low end: many cells share the budget. *assumed*
POPULATION_PER_DIMENSION = 5
MIN_POPULATION = 8
#: Differential weight F and crossover rate CR of DE/current-to-best/1/bin. *assumed* (Storn &
#: Price's recommended ranges F 0.5-1, CR 0.9 for non-separable problems)
DE_WEIGHT = 0.6
DE_CROSSOVER = 0.9
#: Initial positions drawn on [-m, 1 + m] and clipped: a share lands on each bound. *assumed*
POSITION_MARGIN = 0.1
#: A cell whose population's fitness spread is below this (relative) has converged and is not
#: evaluated further. [-] *assumed*
CONVERGED_RTOL = 1e-7
#: Weights of Deb's violation: a norm's emptiness over a simulation limit's relative excess,
#: and the excess counted for a design without one (not simulated). [-] *assumed*
NORM_WEIGHT = 1e6
MISSING_EXCESS = 1e3
#: Infeasible designs rank after every feasible one: their fitness is this plus the violation.
_INFEASIBLE = 1e30
#: Sobol points probed per cell to find the cells in which some design meets the norms.
PROBE_POINTS = 32
#: Blocks the probes are tried in (each on the cells not yet filled).
PROBE_BLOCKS = 4


@dataclass(frozen=True)
class Cell:
    """One combination of an architecture's choices, as indices into ``space.choices[arch]``."""

    arch: str
    index: tuple[int, ...]  # per choice parameter, in :meth:`Space.params` order
    label: str  # "S90-075/S90-100/ring-on-s"


def choice_params(space: Space, arch: str):
    return [p for p in space.params(arch) if p.kind == "choice"]


def position_params(space: Space, arch: str):
    return [p for p in space.params(arch) if p.kind != "choice"]


def all_cells(space: Space, arch: str) -> list[Cell]:
    """Every combination of the architecture's choices, in the choices' order."""
    params = choice_params(space, arch)
    grids = np.meshgrid(*[np.arange(len(p.choices)) for p in params], indexing="ij")
    flat = np.column_stack([g.ravel() for g in grids])
    return [
        Cell(
            arch,
            tuple(int(v) for v in row),
            "/".join(str(p.choices[v]) for p, v in zip(params, row)),
        )
        for row in flat
    ]


def cells(space: Space, arch: str) -> list[Cell]:
    """The cells in which some design meets the norms (probed at :data:`PROBE_POINTS` Sobol
    positions and the corners of the unit cube), so that no trial lands on an empty cell."""
    from scipy.stats import qmc

    every = all_cells(space, arch)
    pos = position_params(space, arch)
    d = len(pos)
    if d:
        probe = qmc.Sobol(d, scramble=False).random(PROBE_POINTS)
        probe = np.vstack([probe, np.zeros(d), np.ones(d)])
    else:
        probe = np.zeros((1, 0))
    # the probes in blocks, each on the cells no earlier probe filled (same cells as probing
    # them all: a cell is kept if any probe fills it; most are filled by the first block)
    ok = np.zeros(len(every), bool)
    for block in np.array_split(np.arange(len(probe)), PROBE_BLOCKS):
        todo = np.flatnonzero(~ok)
        if not len(todo) or not len(block):
            continue
        coords = _coords(
            space, arch, np.repeat(todo, len(block)), every, np.tile(probe[block], (len(todo), 1))
        )
        filled = decode(space, arch, coords)["norm_violation"].to_numpy() <= 0
        ok[todo] = filled.reshape(len(todo), len(block)).any(1)
    return [c for c, keep in zip(every, ok) if keep]


def _coords(
    space: Space, arch: str, which: np.ndarray, cell_list: list[Cell], positions: np.ndarray
) -> dict:
    """Coordinates of designs: cell ``cell_list[which[k]]`` at ``positions[k]``."""
    index = np.array([c.index for c in cell_list], int).reshape(len(cell_list), -1)
    coords = {p.name: index[which, j] for j, p in enumerate(choice_params(space, arch))}
    for j, p in enumerate(position_params(space, arch)):
        coords[p.name] = positions[:, j]
    return coords


def inner_objective(space: Space) -> str:
    """The column the inner search minimises: the study's first objective that depends on the
    ratios (energy or fuel), else its first objective."""
    for o in space.spec.objectives:
        if o in ("engine_energy", "fuel"):
            return OBJECTIVES[o][0]
    return OBJECTIVES[space.spec.objectives[0]][0]


def fitness(space: Space, results: pd.DataFrame) -> np.ndarray:
    """Deb's rules as one number: the objective of a feasible design, else a constant above
    every objective plus the constraint violation (norms first)."""
    f = results[inner_objective(space)].to_numpy(float)
    feasible = results["feasible"].to_numpy(bool)
    # a broken norm (relative emptiness, ~1e-6 and up) ranks after any simulation excess
    # (relative, ~1e-3 to ~10); a missing excess counts as large. Ordering weights, not physics.
    violation = NORM_WEIGHT * results["c_norms"].to_numpy(float) + np.nan_to_num(
        results["c_simulation"].to_numpy(float), nan=MISSING_EXCESS
    )
    return np.where(feasible & np.isfinite(f), f, _INFEASIBLE * (1.0 + violation))


def population_size(d: int) -> int:
    return max(MIN_POPULATION, POPULATION_PER_DIMENSION * d)


def backend_for(space: Space) -> str:
    """The compiled kernel for Wilson units, the numpy path for polynomial ones."""
    return "numba" if space.poly is None else "numpy"


#: Result columns kept of every design a cell visit evaluates (with the positions,
#: ``generation`` and ``fitness``); the design columns follow from the positions by decoding.
POPULATION_RESULTS = (
    "engine_energy_kj",
    "fuel_kg",
    "fuel_l",
    "c_norms",
    "c_simulation",
    "feasible",
    "simulated",
)


#: The numeric design columns kept of every design (prefixed :data:`DESIGN_PREFIX`), as
#: decoded when it was scored: the designs table needs no second decoding (the general
#: decoder costs more than the simulation).
POPULATION_DESIGN = (
    "gear_ratio_1",
    "gear_ratio_2",
    "axle_ratio",
    "engine_speed_rpm",
    "sun_teeth",
    "planet_teeth",
    "ring_teeth",
    "sun_teeth_2",
    "planet_teeth_2",
    "ring_teeth_2",
    "planetary_ratio",
    "planetary_ratio_2",
    "split_ratio_1",
    "split_ratio_2",
)
DESIGN_PREFIX = "d_"


@dataclass
class CellResult:
    """One cell visit: its best design (a row with every evaluated column) and, per column of
    :data:`POPULATION_RESULTS`, the positions ``x_*``, ``generation`` and ``fitness``, one
    value per design evaluated."""

    best: pd.Series
    population: dict

    def __len__(self) -> int:
        return len(self.population["fitness"])


def run_cells(
    space: Space,
    arch: str,
    cell_list: list[Cell],
    seeds: list[int],
    generations: int,
    *,
    backend: str | None = None,
) -> list[CellResult]:
    """Minimise each cell's inner objective over its free ratios (see the module's text);
    returns per cell its :class:`CellResult`.

    Each cell draws from ``numpy.random.default_rng(seed)`` alone; all cells' designs of a
    generation are simulated in one batch. A cell whose population has converged
    (:data:`CONVERGED_RTOL`) stops early.
    """
    from scipy.stats import qmc

    backend = backend or backend_for(space)
    pos = position_params(space, arch)
    d, n_cells = len(pos), len(cell_list)
    if not n_cells:
        return []
    rngs = [np.random.default_rng(s) for s in seeds]
    p = population_size(d) if d else 1
    gens = generations if d else 0
    x = np.empty((n_cells, p, d))
    for c, rng in enumerate(rngs):
        if d:
            with warnings.catch_warnings():  # balance needs 2^k points; not needed here
                warnings.simplefilter("ignore", UserWarning)
                raw = qmc.Sobol(d, scramble=True, seed=rng).random(p)
            x[c] = np.clip(raw * (1 + 2 * POSITION_MARGIN) - POSITION_MARGIN, 0.0, 1.0)
    names = [q.name for q in pos]
    parts: list[list[dict]] = [[] for _ in range(n_cells)]
    best_fit = np.full(n_cells, np.inf)
    best: list = [None] * n_cells

    def score(xs: np.ndarray, active: np.ndarray, generation: int) -> np.ndarray:
        """Fitness of the candidates of the active cells, shape (active, p)."""
        which = np.repeat(active, p)
        flat = xs.reshape(-1, d).copy()  # x itself changes as the cells evolve
        res = evaluate(
            space,
            decode(space, arch, _coords(space, arch, which, cell_list, flat)),
            backend=backend,
        )
        fit = fitness(space, res)
        cols = {name: flat[:, j] for j, name in enumerate(names)}
        cols.update({c: res[c].to_numpy() for c in POPULATION_RESULTS})
        cols.update({DESIGN_PREFIX + c: res[c].to_numpy(float) for c in POPULATION_DESIGN})
        cols["generation"] = np.full(len(fit), generation, np.int32)
        cols["fitness"] = fit
        per = fit.reshape(len(active), p)
        arg = per.argmin(1)
        for k, c in enumerate(active):
            parts[c].append({n: v[k * p : (k + 1) * p] for n, v in cols.items()})
            if per[k, arg[k]] < best_fit[c]:
                best_fit[c] = per[k, arg[k]]
                best[c] = (res, k * p + arg[k])  # the row, taken at the end
        return per

    active = np.arange(n_cells)
    fit = score(x, active, 0)
    for g in range(1, gens + 1):
        spread = fit.max(1) - fit.min(1)
        live = ~(spread <= CONVERGED_RTOL * np.abs(fit.min(1)))
        active, fit_a = active[live], fit[live]
        if not len(active):
            break
        trial = np.empty((len(active), p, d))
        idx = np.arange(p)
        for k, c in enumerate(active):
            rng, xc = rngs[c], x[c]
            lead = xc[np.argmin(fit_a[k])]
            a = rng.integers(p - 1, size=p)  # two others, distinct from i and each other
            a = a + (a >= idx)
            b = rng.integers(p - 2, size=p)
            lo, hi = np.minimum(idx, a), np.maximum(idx, a)
            b = b + (b >= lo)
            b = b + (b >= hi)
            mutant = xc + DE_WEIGHT * (lead - xc) + DE_WEIGHT * (xc[a] - xc[b])
            cross = rng.random((p, d)) < DE_CROSSOVER
            cross[idx, rng.integers(d, size=p)] = True
            trial[k] = np.clip(np.where(cross, mutant, xc), 0.0, 1.0)
        new = score(trial, active, g)
        better = new <= fit_a
        for k, c in enumerate(active):
            x[c][better[k]] = trial[k][better[k]]
        fit_a = np.where(better, new, fit_a)
        fit = fit_a
    return [
        CellResult(
            best[c][0].iloc[best[c][1]],
            {n: np.concatenate([q[n] for q in parts[c]]) for n in parts[c][0]},
        )
        for c in range(n_cells)
    ]
