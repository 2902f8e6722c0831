"""The optuna search: populations of trials asked, scored in one vectorised batch, told.

Each architecture is its own optuna study (fixed search space: categorical units and topology,
positions in [0, 1] inside the norm intervals, see :mod:`pstopt.studies.space`). A worker loops:
ask ``batch`` trials, decode their coordinates into designs, simulate them all in one
:func:`pstopt.simulate.quasistatic.simulate_batch` call per cycle, set the constraints
(``trial.set_constraint``: ``norms`` and ``simulation``, <= 0 met) and tell the objective
values. Designs the norms rule out are told PRUNED without simulation.

Seeds: before each batch the worker builds its sampler afresh, seeded from the study seed, the
architecture, the worker number and the number of trials already in the storage. The sampler's
random state is thus a function of what the storage holds, so a killed and resumed study goes on
exactly where a sequential run would (optuna does not store a sampler's state; this makes that
unnecessary). Samplers whose other state lives in the storage (NSGA-II generations, QMC sample
ids) are rebuilt the same way.

Two-level studies (``[search] inner = "de"``): a trial is one visit of a discrete *cell* (Unit 1,
Unit 2, topology: its one parameter ``cell``, only cells in which some design meets the norms),
whose continuous ratios a vectorised differential evolution searches
(:mod:`pstopt.studies.inner`; every cell of a batch evolves its own population, all of them
simulated together per generation). Cost, displacement and mass depend on the cell only, so the
energy-cost front needs per cell only its least energy: the trial is told its cell's best design
(``user_attrs["design"]``, the trials table), and every design its search evaluated is kept on
the trial (``user_attrs["population"]``, :func:`designs_frame`, ``designs.parquet``). The
:class:`CellSampler` visits every cell once first (in an order drawn from the seed), then the
cells the study's sampler proposes. Each visit's inner seed is stored when it is asked, so a
killed visit is searched again to the same result.

The journal's fsync is deferred to the end of each batch (:func:`storage.sync`): every record
is still written to the file before optuna goes on, so a SIGKILL loses nothing written.

Workers are processes (joblib's ``loky``) or tasks on a Dask cluster (joblib's ``dask``
backend); the parent creates the studies, finishes trials a killed run left open, and watches
the storage for progress. Library code never prints: progress goes to a callback.
"""

from __future__ import annotations

import hashlib
import threading
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pstopt.sizing.decode import decode
from pstopt.studies import inner
from pstopt.studies import storage as st
from pstopt.studies.scoring import evaluate
from pstopt.studies.space import SEED_LABEL, Space
from pstopt.studies.study import StudySpec, input_digests, input_files, parse_study

#: Results stored on each trial (``user_attrs["design"]``) and written to ``trials.csv``.
STORED_COLUMNS = (
    "architecture",
    "family",
    "unit1",
    "unit2",
    "gear_ratio_1",
    "gear_ratio_2",
    "axle_ratio",
    "engine_speed_rpm",
    "topology",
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
    "engine_energy_kj",
    "efficiency",
    "fuel_kg",
    "fuel_l",
    "cost",
    "displacement_cc",
    "mass_kg",
    "wheel_energy_kj",
    "brake_energy_kj",
    "ring_reversed_s",
    "max_dp_bar",
    "max_speed1_rpm",
    "max_speed2_rpm",
    "max_engine_load",
    "c_norms",
    "c_simulation",
    "simulated",
    "feasible",
    "reason",
    "binds",
)
#: Stored columns that tables and stores written before them lack (the second planetary's
#: teeth, added 2026-12-20): readers take them as NaN (:func:`results.with_optional`).
OPTIONAL_COLUMNS = ("sun_teeth_2", "planet_teeth_2", "ring_teeth_2")


def _quiet():
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    warnings.filterwarnings("ignore", category=FutureWarning, module="optuna")
    # a stale trial finished again keeps the constraints its killed run had set (same values)
    warnings.filterwarnings("ignore", message="The constraint value is ignored")


def derived_seed(seed: int, *parts) -> int:
    """A 32-bit seed from the study seed and any labels (architecture, worker, count)."""
    text = ":".join(str(p) for p in (seed, *parts))
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:4], "little")


def make_sampler(name: str, seed: int | None, *, batch: int, n_objectives: int):
    """An optuna sampler by name: ``tpe`` (multivariate, constant liar), ``nsga2`` (population
    = batch), ``random``, ``qmc`` (scrambled Sobol) or ``gp``."""
    import optuna

    s = optuna.samplers
    if name == "tpe":
        return s.TPESampler(
            seed=seed, multivariate=True, constant_liar=True, n_startup_trials=max(10, batch)
        )
    if name == "nsga2":
        return s.NSGAIISampler(seed=seed, population_size=max(batch, 2))
    if name == "random":
        return s.RandomSampler(seed=seed)
    if name == "qmc":
        return s.QMCSampler(
            seed=seed, qmc_type="sobol", scramble=True, warn_independent_sampling=False
        )
    if name == "gp":
        return s.GPSampler(seed=seed, n_startup_trials=max(10, batch))
    raise ValueError(f"unknown sampler {name!r}")


def two_level(spec: StudySpec) -> bool:
    """Whether a study searches by cells (``[search] inner = "de"``): one trial per visit of a
    discrete cell, its ratios by the vectorised inner search (:mod:`pstopt.studies.inner`)."""
    return spec.search.inner != "none"


_CELLS: dict = {}


def space_cells(space: Space, arch: str) -> list:
    """The non-empty cells of an architecture (:func:`inner.cells`), computed once per space."""
    key = (id(space), arch)
    if key not in _CELLS or _CELLS[key][0] is not space:
        _CELLS[key] = (space, inner.cells(space, arch))
    return _CELLS[key][1]


def cell_labels(space: Space, arch: str) -> list[str]:
    return [c.label for c in space_cells(space, arch)]


class CellSampler:
    """An optuna sampler over a two-level study's cells: every cell once first, in an order
    drawn from the study seed (so that a study stopped at any moment has explored the cells it
    could), then the cells ``base`` (the study's sampler) proposes, revisited with a new seed.
    A cell counts as visited by a finished or running trial (not a failed one)."""

    def __new__(cls, base, labels: list[str], seed: int):
        from optuna.samplers import BaseSampler

        class _Cells(BaseSampler):
            def __init__(self):
                rng = np.random.default_rng(seed)
                self.base, self.order = base, [labels[k] for k in rng.permutation(len(labels))]

            def infer_relative_search_space(self, study, trial):
                return {}

            def sample_relative(self, study, trial, search_space):
                return {}

            seen = None  # the cells visited: read once per batch, then kept here

            def sample_independent(self, study, trial, name, distribution):
                from optuna.trial import TrialState

                if self.seen is None:
                    self.seen = {
                        t.params.get(name)
                        for t in study.get_trials(
                            deepcopy=False,
                            states=(TrialState.COMPLETE, TrialState.PRUNED, TrialState.RUNNING),
                        )
                    }
                label = next((c for c in self.order if c not in self.seen), None)
                if label is None:
                    label = self.base.sample_independent(study, trial, name, distribution)
                self.seen.add(label)
                return label

            def before_trial(self, study, trial):
                self.base.before_trial(study, trial)

            def after_trial(self, study, trial, state, values):
                self.base.after_trial(study, trial, state, values)

        return _Cells()


def distributions(space: Space, arch: str) -> dict:
    """optuna distributions of an architecture's coordinates (of a two-level study: its cell)."""
    from optuna.distributions import CategoricalDistribution, FloatDistribution

    if two_level(space.spec):
        return {CELL_PARAM: CategoricalDistribution(cell_labels(space, arch))}
    return {
        p.name: (
            CategoricalDistribution(list(p.choices))
            if p.kind == "choice"
            else FloatDistribution(-POSITION_MARGIN, 1.0 + POSITION_MARGIN)
        )
        for p in space.params(arch)
    }


#: Positions are sampled on [-m, 1 + m] and clipped to [0, 1]: a share of the sampler's range
#: lands exactly on each end of the interval, where the norm-bound optima lie.
POSITION_MARGIN = 0.1


#: The one parameter of a two-level study's trials: the cell's label.
CELL_PARAM = "cell"


def suggest(trial, space: Space, arch: str) -> None:
    """Suggest every coordinate of an architecture on an optuna trial (or its cell)."""
    if two_level(space.spec):
        trial.suggest_categorical(CELL_PARAM, cell_labels(space, arch))
        return
    for p in space.params(arch):
        if p.kind == "choice":
            trial.suggest_categorical(p.name, list(p.choices))
        else:
            trial.suggest_float(p.name, -POSITION_MARGIN, 1.0 + POSITION_MARGIN)


def coords_from_params(space: Space, arch: str, params: list[dict]) -> dict:
    """Coordinate arrays (choice indices, positions) from the trials' parameter dicts."""
    coords = {}
    for p in space.params(arch):
        if p.kind == "choice":
            index = {c: k for k, c in enumerate(p.choices)}
            coords[p.name] = np.array([index[q[p.name]] for q in params], int)
        else:
            coords[p.name] = np.clip(np.array([q[p.name] for q in params], float), 0.0, 1.0)
    return coords


def score(space: Space, arch: str, params: list[dict]) -> pd.DataFrame:
    """Decode and evaluate designs from parameter dicts (one vectorised batch)."""
    return evaluate(space, decode(space, arch, coords_from_params(space, arch, params)))


def score_cells(space: Space, arch: str, params: list[dict], seeds: list[int]) -> list:
    """Run the inner search of each trial's cell with its seed (all cells in one batch per
    generation); returns per trial every design it evaluated."""
    by_label = {c.label: c for c in space_cells(space, arch)}
    return inner.run_cells(
        space,
        arch,
        [by_label[q[CELL_PARAM]] for q in params],
        seeds,
        space.spec.search.inner_generations,
    )


def score_trials(space: Space, arch: str, trials: list) -> list:
    """What each trial is told: a one-row table (its design) per trial, or of a two-level
    study every design of its cell visit (the best is the trial's)."""
    params = [t.params for t in trials]
    if two_level(space.spec):
        return score_cells(space, arch, params, [t.user_attrs[SEED_ATTR] for t in trials])
    return [row for _, row in score(space, arch, params).iterrows()]


#: User attribute of a two-level trial: the seed of its inner search (set when asked).
SEED_ATTR = "inner_seed"
#: User attribute of a two-level trial: every design its inner search evaluated, as a
#: base64 Parquet table (:func:`encode_population`).
POPULATION_ATTR = "population"


def encode_population(population: dict) -> str:
    """A cell visit's designs (:class:`inner.CellResult` ``population``: positions, results,
    generation, fitness per design) as base64 text of a compressed numpy archive."""
    import base64
    import io

    buf = io.BytesIO()
    np.savez_compressed(buf, **population)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def decode_population(text: str) -> dict:
    import base64
    import io

    with np.load(io.BytesIO(base64.b64decode(text))) as data:
        return {k: data[k] for k in data.files}


def _stored(row: pd.Series) -> dict:
    out = {}
    for col in STORED_COLUMNS:
        v = row[col]
        if isinstance(v, (np.bool_, bool)):
            out[col] = bool(v)
        elif isinstance(v, (np.integer, np.floating, float, int)):
            out[col] = None if not np.isfinite(v) else float(v)
        else:
            out[col] = "" if v is None else str(v)
    return out


def tell_results(study, space: Space, trials: list, results) -> None:
    """Store each design's results on its trial, set its constraints and tell it.

    ``results``: a table, one row per trial, or per trial an :class:`inner.CellResult` (a
    two-level study's cell visit: the trial is told its best design, and its population is
    kept beside it, user attribute :data:`POPULATION_ATTR`)."""
    from optuna.trial import TrialState

    if isinstance(results, pd.DataFrame):
        results = [row for _, row in results.iterrows()]
    for trial, result in zip(trials, results):
        attrs, constraints, simulated, values = _outcome(space, result)
        for key, value in attrs.items():  # in the order they were always set
            st.retry_transient(trial.set_user_attr, key, value)
        for key, value in constraints.items():
            st.retry_transient(trial.set_constraint, key, value)
        if simulated:
            st.retry_transient(study.tell, trial, values)
        else:
            st.retry_transient(study.tell, trial, state=TrialState.PRUNED)


def _outcome(space: Space, result) -> tuple[dict, dict, bool, list | None]:
    """What a trial is told for one result (:func:`tell_results`): its user attributes, its
    constraints, whether it was simulated, its objective values."""
    row, attrs = result, {}
    if not isinstance(result, pd.Series):  # a cell visit
        row = result.best
        attrs = {POPULATION_ATTR: encode_population(result.population), "designs": len(result)}
    attrs["design"] = _stored(row)
    constraints = {
        name: float(row[col])
        for name, col in (("norms", "c_norms"), ("simulation", "c_simulation"))
        if name in space.spec.constraints
    }
    values = [float(row[c]) for c in space.spec.objective_columns] if row["simulated"] else None
    return attrs, constraints, bool(row["simulated"]), values


def rescore(spec: StudySpec, storage, studies: dict, inputs: dict) -> dict:
    """Re-score every finished trial of a store on the present inputs, in place: each
    architecture's optuna study is rebuilt under its name with the same trials (parameters,
    seeds, attributes, times), told what their designs (of a cell visit: its inner search with
    its stored seed) score now; trials that failed or were left open are dropped (they count
    towards nothing). The inputs' digests are recorded. Returns the studies (rebuilt) and
    the count of trials re-scored (``"rescored"``)."""
    import optuna
    from optuna.trial import TrialState, create_trial

    _quiet()
    space = build_space(spec)
    out, count = {}, 0
    for arch, study in studies.items():
        trials = sorted(
            study.get_trials(deepcopy=True, states=(TrialState.COMPLETE, TrialState.PRUNED)),
            key=lambda t: t.number,
        )
        results = score_trials(space, arch, trials) if trials else []
        attrs = dict(study.user_attrs)
        name = study.study_name
        optuna.delete_study(study_name=name, storage=storage)
        new = optuna.create_study(
            study_name=name, storage=storage, directions=["minimize"] * len(spec.objectives)
        )
        for key, value in {**attrs, st.INPUTS_ATTR: inputs}.items():
            new.set_user_attr(key, value)
        rebuilt = []
        for t, result in zip(trials, results):
            user, constraints, simulated, values = _outcome(space, result)
            system = {k: v for k, v in t.system_attrs.items() if not k.startswith("constraints:")}
            system.update({f"constraints:{k}": v for k, v in constraints.items()})
            frozen = create_trial(
                state=TrialState.COMPLETE if simulated else TrialState.PRUNED,
                values=values,
                params=t.params,
                distributions=t.distributions,
                user_attrs={**t.user_attrs, **user},
                system_attrs=system,
            )
            frozen.datetime_start, frozen.datetime_complete = t.datetime_start, t.datetime_complete
            rebuilt.append(frozen)
        new.add_trials(rebuilt)
        st.sync(storage)
        out[arch], count = new, count + len(rebuilt)
    return {"studies": out, "rescored": count}


@dataclass(frozen=True)
class WorkerTask:
    """What one worker does: per architecture (name, target, quota), tell at most ``quota``
    trials and stop once the study holds ``target`` (finished or being evaluated, by any worker
    of any host). The parent splits what is missing into the quotas, so local workers never
    overshoot; the target keeps several hosts from overshooting by more than a batch each.

    ``salt`` goes into the seeds: empty for a journal file (one host), ``host:pid`` of the
    parent for a shared storage, so that workers of different hosts never draw the same numbers;
    it also tells the worker to drop trials asked beyond the target (:func:`drop_surplus`).
    """

    study_text: str
    study_path: str
    storage: str
    targets: tuple[tuple[str, int, int], ...]
    worker: int
    salt: str = ""
    #: the study's catalogue folder or workspace as the parent resolved it (``--catalog``, the
    #: current workspace); None: the file's own
    catalog: str | None = None


#: The last space built in this process: its key, the files it was built from and their stamps.
_SPACES: dict = {}


def _stamps(files: list) -> tuple:
    """(modification time [ns], size [B]) of each file, None where it is gone."""
    out = []
    for f in files:
        try:
            stat = Path(f).stat()
            out.append((stat.st_mtime_ns, stat.st_size))
        except OSError:
            out.append(None)
    return tuple(out)


def _space_files(spec: StudySpec, catalog) -> list:
    """The files a space is built from: the study's inputs and the catalogue's units tables."""
    files = list(input_files(spec, catalog).values())
    files += [
        folder / "units.csv"
        for folder in (Path(catalog.root), catalog.overlay)
        if folder is not None
    ]
    return files


def build_space(spec: StudySpec) -> Space:
    """``Space.build(spec)``, once per study text, path, search and catalogue folder in a
    process (the parent and a worker run in the same process share it), and again where one of
    the files it was built from has changed since (a units row edited between two runs)."""
    key = (spec.text, str(spec.path), spec.search, str(spec.catalog))
    held = _SPACES.get(key)
    if held is None or _stamps(held[1]) != held[2]:
        _SPACES.clear()
        space = Space.build(spec)
        files = _space_files(spec, space.catalog)
        _SPACES[key] = (space, files, _stamps(files))
    return _SPACES[key][0]


def _load(task: WorkerTask) -> tuple[StudySpec, Space]:
    path = Path(task.study_path)
    spec = parse_study(
        task.study_text,
        task.study_path,
        base=path.parent,
        path=path,
        catalog=None if task.catalog is None else Path(task.catalog),
    )
    return spec, build_space(spec)


def _taken(study) -> int:
    """Trials of a study that are finished, or being evaluated by a worker (marked). A trial
    asked but not yet marked is left out: one whose run was killed in that instant stays
    RUNNING until it is stale and must not count towards the target."""
    from optuna.trial import TrialState

    return sum(
        t.state in (TrialState.COMPLETE, TrialState.PRUNED)
        or (t.state == TrialState.RUNNING and "worker" in t.user_attrs)
        for t in study.get_trials(deepcopy=False)
    )


def run_worker(task: WorkerTask) -> int:
    """Ask-evaluate-tell batches until each study holds its target of trials (finished or
    being evaluated, by any worker of any host); returns the trials this worker told.

    The architectures take turns: the next turn goes to the one furthest behind its target
    (the smallest share of its target held, ties in the study's order) and is its share of a
    batch (:func:`turn_sizes`), so that a study stopped after its first ``batch`` visits has
    visited every architecture. The choice depends only on what the storage holds, so a
    seeded one-worker study resumed after a kill makes the same choices as an uninterrupted
    one."""
    import optuna

    _quiet()
    spec, space = _load(task)
    storage = st.open_storage(task.storage, full_repair=False)
    mark = st.worker_mark()
    studies = {
        arch: optuna.load_study(study_name=st.study_name(spec, arch), storage=storage)
        for arch, _, _ in task.targets
    }
    done = {arch: 0 for arch, _, _ in task.targets}
    open_ = [arch for arch, _, quota in task.targets if quota > 0]
    plan = {arch: (target, quota) for arch, target, quota in task.targets}
    while open_:
        taken = {arch: _taken(studies[arch]) for arch in open_}
        for arch in list(open_):
            target, quota = plan[arch]
            if min(target - taken[arch], quota - done[arch]) <= 0:
                open_.remove(arch)
        if not open_:
            break
        arch = min(open_, key=lambda a: (taken[a] / max(plan[a][0], 1), open_.index(a)))
        target, quota = plan[arch]
        study = studies[arch]
        room = {a: min(plan[a][0] - taken[a], plan[a][1] - done[a]) for a in open_}
        n = turn_sizes(
            spec.search.batch,
            {a: plan[a][0] for a in open_},
            room,
            {a: first_pass_left(space, a, taken[a]) for a in open_},
        )[arch]
        # Seeded by what the study holds (finished or being evaluated), not by every
        # trial: a batch a kill interrupted while it was being asked is told FAIL by the
        # next run (finish_stale) and asked again with the same seed and history.
        seed = (
            spec.search.seed
            if spec.search.sampler == "qmc"
            else derived_seed(
                spec.search.seed,
                SEED_LABEL.get(arch, arch),
                task.worker,
                taken[arch],
                *([task.salt] if task.salt else []),
            )
        )
        study.sampler = make_sampler(
            spec.search.sampler, seed, batch=spec.search.batch, n_objectives=len(spec.objectives)
        )
        cells = two_level(spec)
        if cells:
            study.sampler = CellSampler(
                study.sampler,
                cell_labels(space, arch),
                derived_seed(spec.search.seed, SEED_LABEL.get(arch, arch), "cells"),
            )
        trials = []
        for k in range(n):
            trial = study.ask()
            st.retry_transient(trial.set_user_attr, "worker", mark)
            if k == 0:  # how many trials follow, see finish_stale
                st.retry_transient(trial.set_user_attr, BATCH_ATTR, n)
            if cells:  # the inner search's seed, for a re-run
                st.retry_transient(trial.set_user_attr, SEED_ATTR, derived_seed(seed, "inner", k))
            trials.append(trial)
        asked = len(trials)
        if task.salt:  # a shared storage: other hosts may have asked at the same time
            trials = drop_surplus(study, trials, target)
        for trial in trials:
            suggest(trial, space, arch)
        if trials:
            tell_results(study, space, trials, score_trials(space, arch, trials))
            st.sync(storage)  # one fsync per batch (see storage.sync)
        done[arch] += len(trials)
        if len(trials) < asked:
            open_.remove(arch)  # the study is full
    return sum(done.values())


def first_pass_left(space: Space, arch: str, taken: int) -> float:
    """Cells of a two-level study's architecture not yet visited once, while its first pass
    (every cell once, :class:`CellSampler`) lasts; unbounded otherwise [-]."""
    if not two_level(space.spec):
        return float("inf")
    left = len(space_cells(space, arch)) - taken
    return left if left > 0 else float("inf")


def turn_sizes(batch: int, targets: dict, room: dict, first_pass: dict) -> dict[str, int]:
    """Each open architecture's turn: its share of a ``batch`` in proportion to its target,
    at most what it may still ask (``room``) and, during a two-level first pass, its cells not
    yet visited (``first_pass``), the rest of the batch going to the others; at least one."""
    high = {a: min(room[a], first_pass[a]) for a in targets}
    n = int(min(batch, sum(high.values())))
    shares = _proportional(n, dict(targets), {a: 0 for a in targets}, high)
    return {a: max(1, min(shares[a], int(room[a]))) for a in targets}


def drop_surplus(study, trials: list, target: int) -> list:
    """The trials of ``trials`` within the study's ``target``; the others are told FAIL
    (user attribute ``surplus``) before anything is suggested or evaluated.

    Hosts sharing a storage each ask what they see missing, so together they may ask more than
    the target. optuna numbers trials in the order they are created (under a row lock on the
    study), so every host ranks its new trials by number among the trials that are finished
    (COMPLETE, PRUNED) or running, and keeps those ranked below the target: the store ends
    with exactly ``target`` finished trials, whichever host asks first.
    """
    import bisect

    from optuna.trial import TrialState

    counted = sorted(
        t.number
        for t in study.get_trials(
            deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED, TrialState.RUNNING)
        )
        if t.state != TrialState.RUNNING or "worker" in t.user_attrs
    )
    keep = []
    for trial in trials:
        if bisect.bisect_left(counted, trial.number) < target:
            keep.append(trial)
        else:
            st.retry_transient(trial.set_user_attr, "surplus", True)
            st.retry_transient(study.tell, trial, state=TrialState.FAIL)
    return keep


#: User attribute on the first trial of each batch a worker asks: the batch's size.
BATCH_ATTR = "batch"


def _whole(trial, dists: dict) -> bool:
    """Whether a trial was asked in full: every parameter suggested (and, of a cell visit,
    the inner search's seed set, which precedes them)."""
    return set(dists) <= set(trial.params) and (
        CELL_PARAM not in dists or SEED_ATTR in trial.user_attrs
    )


def _whole_batches(study, stale: list, dists: dict) -> set[int]:
    """Numbers of the stale trials that belong to a batch that was asked in full.

    A worker asks a whole batch (marking each trial, the first with the batch's size) before
    it tells any; a batch some of whose trials are missing or lack parameters was killed while
    being asked, and none of its trials was told.
    """
    by_worker: dict[str, list] = {}
    for t in study.get_trials(deepcopy=False):
        mark = t.user_attrs.get("worker")
        if mark is not None:
            by_worker.setdefault(mark, []).append(t)
    stale_numbers = {t.number for t in stale}
    whole = set()
    for trials in by_worker.values():
        trials.sort(key=lambda t: t.number)
        for k, t in enumerate(trials):
            size = t.user_attrs.get(BATCH_ATTR)
            if not isinstance(size, int):
                continue
            batch = trials[k : k + size]
            if len(batch) == size and all(_whole(b, dists) for b in batch):
                whole |= {b.number for b in batch} & stale_numbers
    return whole


def finish_stale(spec: StudySpec, space: Space, studies: dict, room: dict | None = None) -> int:
    """Evaluate and tell the trials a killed run left RUNNING in a batch that was asked in
    full (killed while the batch was evaluated or told); the trials of a batch killed while
    being asked are told FAIL, never evaluated, so that the next batch is asked again exactly
    as it would have been. ``room``: per architecture, how many may still finish (the first
    by number are finished, the others told FAIL: a resume with a smaller ``--trials`` ends
    at its total). Returns how many were finished."""
    from optuna.trial import TrialState

    count = 0
    for arch, study in studies.items():
        stale = st.stale_trials(study)
        dists = distributions(space, arch)
        whole = _whole_batches(study, stale, dists)
        complete = sorted(
            (
                t
                for t in stale
                if t.number in whole
                or (st.REPAIRED_MARK == t.user_attrs.get("worker") and _whole(t, dists))
            ),
            key=lambda t: t.number,
        )
        if room is not None:
            complete = complete[: max(room.get(arch, 0), 0)]
        for t in stale:
            if t not in complete:
                st.retry_transient(
                    study.tell, t.number, state=TrialState.FAIL, skip_if_finished=True
                )
        if complete:
            import optuna

            results = score_trials(space, arch, complete)
            for t, frame in zip(complete, results):
                try:
                    tell_results(study, space, [optuna.Trial(study, t._trial_id)], [frame])
                    count += 1
                except optuna.exceptions.UpdateFinishedTrialError:
                    pass  # another process of this host finished it first (same results)
        st.sync(study._storage)
    return count


def _proportional(n: int, weights: dict, low: dict, high: dict) -> dict[str, int]:
    """``n`` split in proportion to ``weights``, each share within [low, high] where the
    total allows (water-filling), as integers summing to ``n`` (largest remainders, ties in
    order)."""
    names = list(weights)
    if n <= sum(low.values()):  # not even the floors: split them in proportion
        weights, low, high = low, {a: 0 for a in names}, dict(low)
    if n > sum(high.values()):  # more than every space holds: the largest
        largest = max(names, key=lambda a: (weights[a], -names.index(a)))  # takes the rest
        high = {**high, largest: float("inf")}
    share, clamped = {}, {}
    while True:
        free = [a for a in names if a not in clamped]
        rest = n - sum(clamped.values())
        whole = sum(weights[a] for a in free) or 1
        share = {a: rest * weights[a] / whole for a in free}
        out = {
            a: (low[a] if share[a] < low[a] else high[a])
            for a in free
            if not low[a] <= share[a] <= high[a]
        }
        if not out:
            break
        clamped.update(out)
    real = {**clamped, **share}
    ints = {a: int(np.floor(real[a] + 1e-9)) for a in names}
    by_remainder = sorted(names, key=lambda a: (-(real[a] - ints[a]), names.index(a)))
    for a in by_remainder[: n - sum(ints.values())]:
        ints[a] += 1
    return ints


def space_sizes(space: Space) -> dict[str, int]:
    """The size of each architecture's space: its grid points (every choice times the grid
    positions of each free ratio, what ``pstopt study grid`` enumerates)."""
    from pstopt.studies.space import grid_size

    if two_level(space.spec):
        return {a: len(space_cells(space, a)) for a in space.spec.architectures}
    return grid_size(space)


def split_trials(space: Space, total: int, done: dict | None = None) -> dict[str, int]:
    """Trials per architecture, summing to ``total`` (or to what ``done`` already holds, if
    more): in proportion to the size of each architecture's space (:func:`space_sizes`), at
    most its grid points (beyond every grid, the largest space takes the rest), at least one batch
    (or its grid points, if fewer) each, and never below what an architecture already holds
    (``done``, finished trials per architecture), so that a resumed study tops each
    architecture up to its share of the new total and ends at exactly that total."""
    sizes = space_sizes(space)
    done = done or {}
    archs = list(space.spec.architectures)
    total = max(int(total), sum(done.get(a, 0) for a in archs))
    batch = space.spec.search.batch
    cells = two_level(space.spec)  # cells may be visited again: no cap at the space's size
    fixed: dict[str, int] = {}
    while True:
        free = [a for a in archs if a not in fixed]
        shares = (
            _proportional(
                total - sum(fixed.values()),
                {a: sizes[a] for a in free},
                {a: min(batch, sizes[a]) for a in free},
                {a: float("inf") if cells else sizes[a] for a in free},
            )
            if free
            else {}
        )
        over = {a: done[a] for a in free if done.get(a, 0) > shares[a]}
        if not over:
            return {a: {**fixed, **shares}[a] for a in archs}
        fixed.update(over)


def finished_counts(studies: dict) -> dict[str, int]:
    from optuna.trial import TrialState

    return {
        a: len(s.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED)))
        for a, s in studies.items()
    }


@dataclass(frozen=True)
class Progress:
    """A snapshot of a running search, for a progress display."""

    done: int  # finished trials (all architectures)
    total: int
    feasible: int  # of them, feasible
    best: float | None  # best first objective among the feasible
    evaluations_per_s: float  # trials finished by this run per second of wall time
    designs: int = 0  # designs evaluated by the finished trials (a cell visit: many)


def snapshot(studies: dict, total: int, start_done: int, elapsed: float) -> Progress:
    """Progress from the storage: counts, feasible share and best first objective."""
    from optuna.trial import TrialState

    done = feasible = designs = 0
    best = None
    for study in studies.values():
        for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED)):
            done += 1
            designs += t.user_attrs.get("designs", 1)
            if t.state == TrialState.COMPLETE and all(v <= 0 for v in t.constraints.values()):
                feasible += 1
                if best is None or t.values[0] < best:
                    best = t.values[0]
    rate = (done - start_done) / elapsed if elapsed > 0 else 0.0
    return Progress(done, total, feasible, best, rate, designs)


#: On a shared storage a host whose workers are done waits for the trials other hosts are
#: still evaluating, so that its ``trials.csv`` holds the whole study; it stops waiting once
#: nothing has finished for this long (a host died). [s]
PEER_STALL_S = 30.0


def _wait_for_peers(
    studies: dict, total: int, start: int, t0: float, poll_s: float, progress
) -> None:
    from optuna.trial import TrialState

    last, since = -1, time.perf_counter()
    while time.perf_counter() - since < PEER_STALL_S:
        snap = snapshot(studies, total, start, time.perf_counter() - t0)
        running = sum(
            st.may_be_running(t)
            for s in studies.values()
            for t in s.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
        )
        if snap.done >= total or not running:
            return
        if snap.done > last:
            last, since = snap.done, time.perf_counter()
        if progress is not None:
            progress(snap)
        time.sleep(poll_s)


def run_search(
    spec: StudySpec,
    storage_url: str,
    *,
    trials: int | None = None,
    workers: int | None = None,
    backend: str | None = None,
    scheduler: str | None = None,
    progress=None,
    poll_s: float = 0.5,
    rescore_changed: bool = False,
) -> dict:
    """Run (or resume) a study until it holds ``trials`` finished trials.

    A store scored on inputs whose contents have changed since is refused
    (:func:`storage.create_studies`), unless ``rescore_changed``: its finished trials are
    re-scored on the present inputs first (:func:`rescore`).

    Parameters
    ----------
    spec : StudySpec
    storage_url : str
        A journal file path (``*.journal``) or an optuna RDB URL.
    trials, workers, backend, scheduler
        Override the study file's ``[search]`` values; ``trials`` counts trials finished by
        earlier runs of the same study.
    progress : callable, optional
        Called with a :class:`Progress` about every ``poll_s`` seconds and once at the end.

    Returns
    -------
    dict
        ``trials`` finished in total, ``finished_now`` by this run (stale ones included),
        ``stale_finished``, ``seconds`` of wall time, ``workers``, ``backend``, ``repaired``
        (one line per repair of the journal, see :func:`storage.repair_journal`).
    """
    _quiet()
    total = spec.search.trials if trials is None else trials
    workers = spec.search.workers if workers is None else workers
    backend = backend or spec.search.backend
    scheduler = scheduler or spec.search.scheduler
    st.check_workers(storage_url, workers)
    space = build_space(spec)
    studies, repairs, notices, rescored = _open_studies(spec, storage_url, space, rescore_changed)
    t0 = time.perf_counter()
    start = sum(finished_counts(studies).values())
    start_designs = snapshot(studies, total, start, 0.0).designs
    # the shares first: trials a killed run left open count only within them (a resume with
    # a smaller total does not finish a whole batch beyond it)
    targets = split_trials(space, total, finished_counts(studies))
    stale = finish_stale(
        spec, space, studies, room={a: targets[a] - n for a, n in finished_counts(studies).items()}
    )
    # A journal (or SQLite) file serves one host, whose parent splits the work: no salt, so a
    # seeded study repeats. A shared storage may be filled by several hosts (or several runs on
    # one host): host and process join the seeds so that they never draw the same numbers.
    salt = "" if st.is_journal(storage_url) or st.is_sqlite(storage_url) else st.worker_mark()
    errors: list[BaseException] = []
    n_tasks = _run_rounds(
        spec,
        storage_url,
        studies,
        targets,
        workers,
        salt,
        backend,
        scheduler,
        errors,
        progress,
        poll_s,
        (total, start, t0),
    )
    seconds = time.perf_counter() - t0
    final = snapshot(studies, total, start, seconds)
    if progress is not None:
        progress(final)
    if errors:
        raise errors[0]
    return {
        "trials": final.done,
        "finished_now": final.done - start,
        "stale_finished": stale,
        "seconds": seconds,
        "workers": n_tasks,
        "backend": backend,
        "evaluations_per_s": final.evaluations_per_s,
        "repaired": repairs,
        "notices": notices,
        "rescored": rescored,
        "designs": final.designs,
        "designs_now": final.designs - start_designs,
        "designs_per_s": (final.designs - start_designs) / seconds if seconds > 0 else 0.0,
    }


def _open_studies(spec: StudySpec, storage_url: str, space, rescore_changed: bool):
    """The study's storage opened (repaired where a journal needs it) and its optuna studies,
    refused if scored on inputs that have changed unless ``rescore_changed`` (then re-scored
    first): ``(studies, repairs, notices, rescored)``."""
    repairs: list[str] = []
    storage = st.open_storage(storage_url, repairs=repairs)
    notices: list[str] = []
    inputs = input_digests(spec, space.catalog)
    studies = st.create_studies(
        spec, storage, inputs=inputs, notices=notices, rescore=rescore_changed
    )
    rescored = 0
    if rescore_changed:
        done = rescore(spec, storage, studies, inputs)
        studies, rescored = done["studies"], done["rescored"]
    return studies, repairs, notices, rescored


def _run_rounds(
    spec: StudySpec,
    storage_url: str,
    studies,
    targets: dict,
    workers: int,
    salt: str,
    backend,
    scheduler,
    errors: list,
    progress,
    poll_s: float,
    clock: tuple,
) -> int:
    """The workers run on what is missing of ``targets`` (:func:`_plan`); on a shared storage
    (a ``salt``) again while other hosts' trials leave some missing and this host makes
    progress. ``clock``: the total asked, the trials finished at the start and the start
    time (:func:`snapshot`'s progress). Returns the most workers run at once."""
    total, start, t0 = clock
    n_tasks = 0
    # On a shared storage a round can end short: another host dropped trials as surplus that a
    # host killed mid-batch made it count. Nothing runs then, so this host asks what is missing.
    for _round in range(3 if salt else 1):
        done = finished_counts(studies)
        tasks = _plan(spec, storage_url, targets, done, workers, salt)
        n_tasks = max(n_tasks, len(tasks))
        if not tasks:
            break
        before = sum(done.values())
        _run_workers(
            tasks,
            backend,
            scheduler,
            errors,
            progress,
            lambda: snapshot(studies, total, start, time.perf_counter() - t0),
            poll_s,
        )
        if not salt or errors:
            break
        _wait_for_peers(studies, total, start, t0, poll_s, progress)
        if sum(finished_counts(studies).values()) <= before:
            break  # no progress: trials of a dead host
    return n_tasks


def _plan(
    spec: StudySpec, storage_url: str, targets: dict, done: dict, workers: int, salt: str
) -> list[WorkerTask]:
    """The workers' tasks: what is missing of each architecture's target, split into quotas."""
    remaining = sum(max(q - done.get(a, 0), 0) for a, q in targets.items())
    n_workers = max(min(workers, -(-remaining // spec.search.batch)), 0)
    tasks = []
    for w in range(n_workers):
        plan = []
        for a, target in targets.items():
            missing = max(target - done.get(a, 0), 0)
            plan.append((a, target, missing // n_workers + (1 if w < missing % n_workers else 0)))
        tasks.append(
            WorkerTask(
                spec.text,
                str(spec.path),
                storage_url,
                tuple(plan),
                w,
                salt,
                None if spec.catalog is None else str(spec.catalog),
            )
        )
    return tasks


def _run_workers(
    tasks: list, backend: str, scheduler, errors: list, progress, snap, poll_s: float
) -> None:
    """Run the tasks (in this process for one, else loky processes or Dask tasks) while
    reporting progress; an exception of a worker is appended to ``errors``."""
    import joblib

    def work():
        try:
            if backend == "dask":
                from distributed import Client

                with (
                    Client(scheduler) if scheduler else Client(processes=False),
                    joblib.parallel_config(backend="dask"),
                ):
                    joblib.Parallel(n_jobs=len(tasks))(joblib.delayed(run_worker)(t) for t in tasks)
            elif len(tasks) <= 1:
                for t in tasks:
                    run_worker(t)
            else:
                joblib.Parallel(n_jobs=len(tasks), backend="loky")(
                    joblib.delayed(run_worker)(t) for t in tasks
                )
        except BaseException as exc:  # reported in the calling thread
            errors.append(exc)

    thread = threading.Thread(target=work, daemon=True)
    thread.start()
    while thread.is_alive():
        thread.join(poll_s)
        if progress is not None:
            progress(snap())


def trials_frame(spec: StudySpec, storage_url: str, *, repairs: list | None = None) -> pd.DataFrame:
    """Every finished trial of a study (all architectures) as a table, by trial number.

    A journal is repaired first; what was repaired is appended to ``repairs``, one line each
    (:func:`pstopt.studies.storage.open_storage`)."""
    import optuna
    from optuna.trial import TrialState

    _quiet()
    storage = st.open_storage(storage_url, repairs=repairs)
    rows = []
    for arch in spec.architectures:
        study = optuna.load_study(study_name=st.study_name(spec, arch), storage=storage)
        for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED)):
            design = t.user_attrs.get("design")
            if design is None:
                continue
            rows.append(
                {
                    "trial": t.number,
                    "study": study.study_name,
                    "finished_s": t.datetime_complete.timestamp()
                    if t.datetime_complete
                    else np.nan,
                    **design,
                }
            )
    frame = pd.DataFrame(rows)
    if len(frame):
        # in the stored order; a store written before the optional columns lacks them (NaN)
        order = ["trial", "study", "finished_s"] + [
            c for c in STORED_COLUMNS if c in frame or c in OPTIONAL_COLUMNS
        ]
        frame = frame.reindex(columns=order + [c for c in frame if c not in order])
        frame = frame.sort_values(["finished_s", "study", "trial"]).reset_index(drop=True)
    return frame


def designs_frame(spec: StudySpec, storage_url: str) -> pd.DataFrame:
    """Every design the inner searches of a two-level study evaluated (each finished trial's
    population, :data:`POPULATION_ATTR`), by study and trial: ``study``, ``trial``, the design
    columns (as decoded when scored; a store from before 2026-12-20: decoded again from the
    positions, the same designs), the positions ``x_*``,
    ``generation``, ``fitness`` and :data:`inner.POPULATION_RESULTS`. Empty for a one-level
    study (its trials are its designs)."""
    import optuna
    from optuna.trial import TrialState

    from pstopt.sizing.teeth import teeth_of_ratio
    from pstopt.sizing.decode import DESIGN_COLUMNS

    _quiet()
    if not two_level(spec):
        return pd.DataFrame()
    space = build_space(spec)
    storage = st.open_storage(storage_url)
    parts = []
    for arch in spec.architectures:
        study = optuna.load_study(study_name=st.study_name(spec, arch), storage=storage)
        by_label = {c.label: c for c in space_cells(space, arch)}
        names = [p.name for p in inner.position_params(space, arch)]
        for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED)):
            text = t.user_attrs.get(POPULATION_ATTR)
            if not text or t.params.get(CELL_PARAM) not in by_label:
                continue
            pop = decode_population(text)
            n = len(pop["fitness"])
            positions = np.column_stack([pop[k] for k in names]) if names else np.zeros((n, 0))
            stored = [inner.DESIGN_PREFIX + c for c in inner.POPULATION_DESIGN]
            # the design columns as decoded when scored (kept since 2026-12-20; without the
            # second planetary's teeth in a store written before they were: those of its
            # stored i_o); the cell's labels from one design decoded again; an older store:
            # every design decoded again
            m = (
                1
                if all(
                    inner.DESIGN_PREFIX + c in pop
                    for c in inner.POPULATION_DESIGN
                    if c not in OPTIONAL_COLUMNS
                )
                and n
                else n
            )
            coords = inner._coords(
                space, arch, np.zeros(m, int), [by_label[t.params[CELL_PARAM]]], positions[:m]
            )
            frame = decode(space, arch, coords)[list(DESIGN_COLUMNS)]
            if m < n:
                frame = frame.iloc[np.zeros(n, int)].reset_index(drop=True)
                for c in inner.POPULATION_DESIGN:
                    if inner.DESIGN_PREFIX + c in pop:
                        frame[c] = pop[inner.DESIGN_PREFIX + c]
                if any(inner.DESIGN_PREFIX + c not in pop for c in OPTIONAL_COLUMNS):
                    for c, v in teeth_of_ratio(
                        space.teeth,
                        frame["topology"],
                        frame["planetary_ratio_2"],
                        "planetary_ratio_2",
                    ).items():
                        frame[c] = v
            frame.insert(0, "trial", t.number)
            frame.insert(0, "study", study.study_name)
            for k, v in pop.items():
                if k not in stored:
                    frame[k] = v
            parts.append(frame)
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()
