"""A results folder: ``trials.csv``, ``pareto.csv``, ``study.toml`` (a copy) and ``run.json``.

``trials.csv`` has one row per evaluated design: every design variable, ``architecture``,
``engine_energy_kj``, ``efficiency``, ``fuel_kg``, ``cost``, ``displacement_cc``, ``mass_kg``,
``feasible``, ``reason`` (why not, with the time in the cycle), ``binds`` (the norms holding a
ratio at a bound) and the constraint values. ``pareto.csv`` holds its feasible non-dominated
rows (all objectives minimised), same columns. ``run.json`` says how the rows were produced.

Also here: the Pareto mask and the hypervolume used to compare a search with the grid.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd

from pstopt.studies.study import StudySpec

TRIALS_CSV, PARETO_CSV, STUDY_COPY, RUN_JSON = "trials.csv", "pareto.csv", "study.toml", "run.json"


def pareto_mask(values: np.ndarray) -> np.ndarray:
    """Rows not dominated by any other row (minimisation); of equal rows the first is kept.

    ``values`` has shape (n, objectives); rows with NaN are never on the front.
    """
    values = np.asarray(values, float)
    n = len(values)
    ok = np.all(np.isfinite(values), axis=1)
    mask = np.zeros(n, bool)
    idx = np.flatnonzero(ok)
    if not len(idx):
        return mask
    v = values[idx]
    order = np.lexsort(v.T[::-1])   # by the first objective, then the next ...
    v, idx = v[order], idx[order]
    keep: list[int] = []
    for k in range(len(v)):         # front sizes are small; each check is vectorised
        if keep:
            front = v[keep]
            if np.any(np.all(front <= v[k], axis=1)):
                continue
        keep.append(k)
    mask[idx[keep]] = True
    return mask


def hypervolume(points: np.ndarray, reference: np.ndarray) -> float:
    """Hypervolume dominated by ``points`` up to ``reference`` (minimisation).

    Exact: a sweep in two objectives, slicing along the last objective beyond that.
    """
    p = np.asarray(points, float)
    ref = np.asarray(reference, float)
    p = p[np.all(p < ref, axis=1)]
    if not len(p):
        return 0.0
    p = p[pareto_mask(p)]
    if p.shape[1] == 1:
        return float(ref[0] - p[:, 0].min())
    if p.shape[1] == 2:
        p = p[np.argsort(p[:, 0])]
        widths = np.diff(np.r_[p[:, 0], ref[0]])
        return float(np.sum(widths * (ref[1] - p[:, 1])))
    p = p[np.argsort(p[:, -1])]
    total = 0.0
    for k in range(len(p)):
        upper = p[k + 1, -1] if k + 1 < len(p) else ref[-1]
        total += hypervolume(p[: k + 1, :-1], ref[:-1]) * (upper - p[k, -1])
    return total


def front_reference(front: np.ndarray, margin: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Ideal and reference points of a front: the reference lies ``margin`` of the range
    beyond the nadir (a zero range counts as 1 % of the value)."""
    ideal, nadir = front.min(0), front.max(0)
    span = np.where(nadir > ideal, nadir - ideal, 0.01 * np.abs(nadir) + 1e-12)
    return ideal, nadir + margin * span


def hypervolume_ratio(front: np.ndarray, truth: np.ndarray, margin: float = 0.1) -> float:
    """Hypervolume of ``front`` over that of ``truth``, both normalised by the truth's ideal
    point and a reference ``margin`` beyond the truth's nadir. [-]"""
    ideal, ref = front_reference(truth, margin)
    scale = ref - ideal
    return hypervolume((front - ideal) / scale, np.ones(len(ref))) / hypervolume(
        (truth - ideal) / scale, np.ones(len(ref)))


def pareto_front(trials: pd.DataFrame, objective_columns) -> pd.DataFrame:
    """The feasible non-dominated rows, sorted by the first objective."""
    feasible = trials[trials["feasible"].astype(bool)]
    mask = pareto_mask(feasible[list(objective_columns)].to_numpy(float))
    return feasible[mask].sort_values(list(objective_columns)).reset_index(drop=True)


def write_results(out: Path, spec: StudySpec, trials: pd.DataFrame, meta: dict) -> dict:
    """Write the results folder; returns the paths written."""
    out.mkdir(parents=True, exist_ok=True)
    pareto = pareto_front(trials, spec.objective_columns)
    paths = {"trials": out / TRIALS_CSV, "pareto": out / PARETO_CSV, "study": out / STUDY_COPY,
             "run": out / RUN_JSON}
    trials.to_csv(paths["trials"], index=False, float_format="%.10g")
    pareto.to_csv(paths["pareto"], index=False, float_format="%.10g")
    if spec.path.exists() and spec.path.resolve() != paths["study"].resolve():
        shutil.copyfile(spec.path, paths["study"])
    elif not paths["study"].exists():
        paths["study"].write_text(spec.text, encoding="utf-8")
    meta = {"study": spec.name, "objectives": list(spec.objectives),
            "study_dir": str(spec.path.resolve().parent), "rows": len(trials),
            "pareto_rows": len(pareto), **meta}
    paths["run"].write_text(json.dumps(meta, indent=2, default=str) + "\n", encoding="utf-8")
    return paths


def read_results(folder: Path):
    """``(spec, trials, pareto, meta)`` of a results folder; the spec from its study copy."""
    from pstopt.errors import InputError, Problem
    from pstopt.studies.study import parse_study

    folder = Path(folder)
    missing = [name for name in (TRIALS_CSV, STUDY_COPY) if not (folder / name).exists()]
    if missing:
        raise InputError(Problem(str(folder), None, None,
                                 f"not a results folder: no {' or '.join(missing)} "
                                 "(run `pstopt study run` or `pstopt study grid` first)"))
    meta_path = folder / RUN_JSON
    meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    copy = folder / STUDY_COPY
    base = Path(meta.get("study_dir", folder))   # relative paths as in the original's folder
    spec = parse_study(copy.read_text(encoding="utf-8"), str(copy), base=base, path=copy)
    trials = pd.read_csv(folder / TRIALS_CSV, keep_default_na=True)
    for col in ("reason", "binds", "topology", "norm_reason"):
        if col in trials:
            trials[col] = trials[col].astype(object).where(trials[col].notna(), "")
    pareto = pareto_front(trials, spec.objective_columns)
    return spec, trials, pareto, meta


def compare_to_grid(search: pd.DataFrame, grid: pd.DataFrame, objective_columns,
                    margin: float = 0.1) -> dict:
    """How close a search came to the grid: best first objective, share of evaluations,
    hypervolume ratio (normalised by the grid front, reference ``margin`` beyond its nadir)."""
    cols = list(objective_columns)
    s_front = pareto_front(search, cols)[cols].to_numpy(float)
    g_front = pareto_front(grid, cols)[cols].to_numpy(float)
    s_best = float(s_front[:, 0].min()) if len(s_front) else float("nan")
    g_best = float(g_front[:, 0].min()) if len(g_front) else float("nan")
    out = {"objective": cols[0], "search_best": s_best, "grid_best": g_best,
           "best_gap": s_best / g_best - 1.0,
           "search_evaluations": int(len(search)), "grid_evaluations": int(len(grid)),
           "evaluation_share": len(search) / max(len(grid), 1)}
    if len(cols) > 1 and len(s_front) and len(g_front):
        out["hypervolume_ratio"] = hypervolume_ratio(s_front, g_front, margin)
    return out
