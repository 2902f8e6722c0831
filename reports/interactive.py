"""The interactive report: one self-contained ``explore.html`` of a results folder.

The page (``reports/explore_page/``: ``page.html``, ``page.css``, ``page.js``) draws with
Plotly (its ``plotly.min.js`` inlined: no CDN, no server) every feasible design of the study
(WebGL ``scattergl``, fluid at 10^5 points), the Pareto front, the knee point
(:func:`knee_index`), the study's baselines, and for each of the front's designs a detail
panel: units, ratios, teeth, every sizing norm with its margin (:func:`norm_margins`), the
losses by component and the score on each cycle, the fuel under each engine-speed control
(:func:`control_fuels`), the dynamic model's verdict where the study's report holds one
(:func:`report_verdicts`), the traces over each cycle (the units' speeds against their
``max_speed_rpm`` among them) and the tractive-force diagram (:func:`tractive_diagram`). All
of it is one JSON payload (:func:`build_payload`) embedded in the page; ``pstopt explore``
serves the same page with ``live`` set and answers the what-if panel through :func:`whatif`
and the dynamic re-run through :func:`dynamic_verdict`.

Every design is scored by :func:`pstopt.simulate.designs.simulate_designs`, the entry point
``pstopt simulate`` uses, once per cycle of the study; the weighted sum over the cycles with
the study's weights is the study's objective (``engine_energy_kj`` of the trials table).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from pstopt.catalog.schemas import TEETH_KEYS
from pstopt.domain import Design
from pstopt.sizing.decode import RATIO_VARIABLES
from pstopt.studies.study import OBJECTIVES
from pstopt.units import KMH_TO_MPS, RPM_TO_RADPS

PAGE_DIR = Path(__file__).with_name("explore_page")
#: Points drawn at most; a larger table is drawn as its front plus a uniform random sample
#: of this many feasible designs (*assumed*: what a WebGL scatter draws fluidly, measured in
#: docs/explore.md).
MAX_POINTS = 100_000
#: Seed of that sample (the page states it).
SAMPLE_SEED = 0
#: The front's designs given full details (scored, traced, scored under every control) when
#: the page is built, at most: set from the measured cost of one design's details (payload and
#: one-thread CPU per design and cycle, nearly all of it the best-speed and dp controls:
#: docs/explore.md, ``tests/measure_explore.py``). The page names the rest, which
#: ``pstopt explore`` scores on demand.
DETAILED_FRONT = 50
#: Samples kept of each trace, at most (*assumed*: enough to draw a 120 s cycle).
TRACE_SAMPLES = 600
#: Vehicle speeds per gear on the tractive-force diagram (*assumed*: a smooth curve).
TRACTIVE_SPEEDS = 60
#: Values of one variable tried to find its interval of the norms (*assumed*).
INTERVAL_SAMPLES = 241
#: Significant digits of the points' coordinates in the payload (*assumed*: 1e-7 relative,
#: below any difference the front shows).
DIGITS = 8
#: Trace columns the page draws.
TRACE_COLUMNS = (
    "time_s",
    "speed_kmh",
    "speed_cmd_kmh",
    "gear",
    "dp_bar",
    "beta1",
    "beta2",
    "engine_speed_rpm",
    "engine_torque_nm",
    "engine_power_kw",
    "wheel_power_kw",
    "efficiency",
    "unit1_speed_rpm",
    "unit2_speed_rpm",
)
#: Engine-speed controls the detail panel scores and the what-if panel offers (``pstopt
#: simulate --control``, :mod:`pstopt.simulate.control`).
CONTROLS = ("paper", "best-speed", "dp")
#: Design variables a point carries (the categorical ones as codes).
POINT_RATIOS = ("gear_ratio_1", "gear_ratio_2", "axle_ratio", "engine_speed_rpm", *RATIO_VARIABLES)
CATEGORIES = ("architecture", "family", "unit1", "unit2")
#: The rule the knee point is found by (the page names it).
KNEE_RULE = (
    "nearest the utopia point: the least Euclidean distance to the ideal point on "
    "objectives normalised to [0, 1] over the front"
)


# --- the study's context -------------------------------------------------------------------------


@dataclass(frozen=True)
class StudyContext:
    """A results folder read once: spec, space (with the baselines' units), tables, baselines."""

    spec: object
    space: object
    trials: pd.DataFrame
    pareto: pd.DataFrame
    meta: dict
    refs: pd.DataFrame
    folder: Path

    @property
    def catalog(self):
        return self.space.catalog


def load_context(results_dir) -> StudyContext:
    """Read a results folder (:func:`pstopt.studies.results.read_results`) and score its
    baselines as the study does (:func:`pstopt.reports.report.score_paper_designs`)."""
    from pstopt.reports.report import score_paper_designs
    from pstopt.studies.results import read_results
    from pstopt.studies.space import Space

    spec, trials, pareto, meta = read_results(Path(results_dir))
    space = Space.build(spec)
    refs = score_paper_designs(space)
    units = [u for col in ("unit1", "unit2") for u in refs.get(col, [])]
    units += list(trials["unit1"]) + list(trials["unit2"])
    space = space.with_units(sorted(set(u for u in units if isinstance(u, str) and u)))
    return StudyContext(spec, space, trials, pareto, meta, refs, Path(results_dir))


def objective_columns(ctx: StudyContext) -> list[tuple[str, str, str]]:
    """``(objective, results column, label)`` of each of the study's objectives."""
    return [(o, OBJECTIVES[o][0], OBJECTIVES[o][1]) for o in ctx.spec.objectives]


def with_unit_columns(ctx: StudyContext, rows: pd.DataFrame) -> pd.DataFrame:
    """``rows`` with ``cost``, ``displacement_cc``, ``mass_kg`` of their two units where a
    table (``designs.parquet``) lacks them."""
    units = ctx.space.unit_data
    rows = rows.copy()
    for col in ("cost", "displacement_cc", "mass_kg"):
        if col not in rows:
            rows[col] = rows["unit1"].map(units[col]).to_numpy(float) + rows["unit2"].map(
                units[col]
            ).to_numpy(float)
    if "family" not in rows:
        rows["family"] = rows["architecture"].map(lambda a: ctx.space.architecture(a).family)
    return rows


def feasible_designs(ctx: StudyContext) -> tuple[pd.DataFrame, str]:
    """Every feasible design of the study (``designs.parquet`` of a two-level search, else
    the trials table) and a sentence saying which table they come from."""
    table = ctx.folder / str(ctx.meta.get("designs_table") or "designs.parquet")
    if ctx.meta.get("designs_table") and table.exists():
        rows = pd.read_parquet(table)
        where = f"every design of every cell visit ({table.name}, {len(rows)} designs)"
    else:
        rows = ctx.trials
        where = f"the trials table ({len(rows)} designs)"
    rows = rows[rows["feasible"].astype(bool)].reset_index(drop=True)
    return with_unit_columns(ctx, rows), where


def drawn_points(feasible: pd.DataFrame, pareto: pd.DataFrame) -> tuple[pd.DataFrame, str]:
    """The designs drawn: all feasible ones up to :data:`MAX_POINTS`, else a uniform random
    sample of that many (seed :data:`SAMPLE_SEED`), and a sentence saying which."""
    if len(feasible) <= MAX_POINTS:
        return feasible, f"all {len(feasible)} feasible designs"
    pick = np.random.default_rng(SAMPLE_SEED).choice(len(feasible), MAX_POINTS, replace=False)
    sample = feasible.iloc[np.sort(pick)].reset_index(drop=True)
    return sample, (
        f"a uniform random sample of {MAX_POINTS} of the {len(feasible)} feasible "
        f"designs (seed {SAMPLE_SEED}); the front's {len(pareto)} designs drawn "
        "on top"
    )


# --- one design ----------------------------------------------------------------------------------


def _value(row, col):
    v = row.get(col) if hasattr(row, "get") else None
    return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else v


def row_design(ctx: StudyContext, row, name: str, control: str | None = None) -> Design:
    """A design table's row as the :class:`Design` ``pstopt simulate --design`` reads: the
    study's vehicle, engine and control (``control``: another engine-speed control)."""
    ratio = lambda c: None if _value(row, c) is None else float(row[c])  # noqa: E731
    control = control or ctx.spec.control
    control = None if control == "paper" else control
    return Design(
        name=name,
        architecture=str(row["architecture"]),
        unit1=str(row["unit1"]),
        unit2=str(row["unit2"]),
        gearbox_ratios=(float(row["gear_ratio_1"]), float(row["gear_ratio_2"])),
        axle_ratio=float(row["axle_ratio"]),
        engine=ctx.spec.engine,
        engine_speed_rpm=float(row["engine_speed_rpm"]),
        **{c: ratio(c) for c in RATIO_VARIABLES},
        vehicle=ctx.spec.locate(ctx.spec.vehicle, ".toml"),
        control=control,
    )


def _rounded(values, digits: int = DIGITS) -> list:
    """Floats to ``digits`` significant digits (None for NaN) for the JSON payload."""
    out = []
    for v in np.asarray(values, float):
        out.append(None if not math.isfinite(v) else float(f"{v:.{digits}g}"))
    return out


def _trace_table(trace: pd.DataFrame) -> dict:
    step = max(1, math.ceil(len(trace) / TRACE_SAMPLES))
    part = trace.iloc[::step]
    return {c: _rounded(part[c], 6) for c in TRACE_COLUMNS if c in part}


def score_designs(ctx: StudyContext, designs: list[Design], traces: bool = True) -> list[dict]:
    """Designs on each of the study's cycles through :func:`simulate_designs` (one call per
    cycle for all of them, as ``pstopt simulate --cycle``), and the weighted sums over the
    cycles with the study's weights (the study's objective).

    Returns per design ``{"cycles": [{"cycle", "weight", <result columns>, "reasons"}],
    "weighted": {column: value}, "traces": {cycle: {column: list}}}``; energies [kJ], fuel
    [kg].
    """
    from pstopt.simulate.designs import simulate_designs

    out = [{"cycles": [], "weighted": {}, "traces": {}} for _ in designs]
    if not designs:
        return out
    for name, weight in ctx.spec.cycles:
        results, tr = simulate_designs(
            designs, ctx.catalog, ctx.spec.locate(name, ".csv"), traces=traces
        )
        numbers = [c for c in results.columns if results[c].dtype.kind in "fiu"]
        for k, (design, (_, row)) in enumerate(zip(designs, results.iterrows())):
            values = {c: float(row[c]) for c in numbers}
            out[k]["cycles"].append(
                {
                    "cycle": name,
                    "weight": float(weight),
                    **values,
                    "reasons": list(row.get("reasons", [])),
                }
            )
            weighted = out[k]["weighted"]
            for c, v in values.items():
                if c.endswith("_kj") or c in ("fuel_kg", "fuel_l"):
                    weighted[c] = weighted.get(c, 0.0) + float(weight) * v
            if traces and design.name in tr:
                out[k]["traces"][name] = _trace_table(tr[design.name])
    return out


def score_cycles(ctx: StudyContext, design: Design, traces: bool = True) -> dict:
    """One design's :func:`score_designs`."""
    return score_designs(ctx, [design], traces)[0]


def _number(value) -> float | None:
    """A result as a float, None where it is NaN or missing (JSON has no NaN)."""
    if value is None:
        return None
    v = float(value)
    return v if math.isfinite(v) else None


def control_fuels(ctx: StudyContext, designs: list[Design]) -> list[dict]:
    """Fuel of designs under each engine-speed control of :data:`CONTROLS` on each of the
    study's cycles, as ``pstopt simulate --control X --cycle C`` scores it: one
    :func:`simulate_designs` call per control and cycle for all of them (``control`` there
    overrides each design's own).

    Returns per design ``{"rows": [{"control", "cycle", "weight", "fuel_kg", "fuel_l",
    "fuel_l_per_h", "mean_engine_speed_rpm", "feasible", "reasons"}], "weighted": {control:
    weighted fuel [kg]}}``; fuel [kg], [L], [L/h], speed [rpm].
    """
    from pstopt.simulate.designs import simulate_designs

    out: list[dict] = [{"rows": [], "weighted": {}} for _ in designs]
    if not designs:
        return out
    for control in CONTROLS:
        for name, weight in ctx.spec.cycles:
            results, _ = simulate_designs(
                designs, ctx.catalog, ctx.spec.locate(name, ".csv"), control=control
            )
            for k, (_, row) in enumerate(results.iterrows()):
                fuel = _number(row["fuel_kg"])
                out[k]["rows"].append(
                    {
                        "control": control,
                        "cycle": name,
                        "weight": float(weight),
                        "fuel_kg": fuel,
                        "fuel_l": _number(row.get("fuel_l")),
                        "fuel_l_per_h": _number(row.get("fuel_l_per_h")),
                        "mean_engine_speed_rpm": _number(row.get("mean_engine_speed_rpm")),
                        "feasible": bool(row["feasible"]),
                        "reasons": list(row.get("reasons", [])),
                    }
                )
                weighted = out[k]["weighted"]
                weighted[control] = (
                    None
                    if fuel is None or weighted.get(control, 0.0) is None
                    else weighted.get(control, 0.0) + float(weight) * fuel
                )
    return out


def dynamic_verdict(ctx: StudyContext, change: dict) -> dict:
    """A design re-run through the dynamic model (the paper's Section 4, ``pstopt simulate
    --model dynamic``) on each of the study's cycles through :func:`simulate_designs`, beside
    its quasi-static score under the same control: per cycle the verdict (``feasible``, the
    limits broken: ``reasons``; ``completed``: False where the run ended early), the engine
    energy E_CE of both [kJ] and their difference (dynamic over quasi-static minus 1, None
    where the run ended early) and both fuels [kg].

    ``change`` holds the design as :func:`whatif` takes it; its ``control`` (default the
    study's) sets the dynamic model's engine speed (paper: the constant ``engine_speed_rpm``,
    else that control's quasi-static schedule, as ``--model dynamic --control``).
    """
    from pstopt.simulate.designs import simulate_designs

    row = checked_change(ctx, change)
    design = row_design(
        ctx, pd.Series(row), str(change.get("name") or "what-if"), row.get("control")
    )
    control = design.control  # None: the paper's constant engine speed
    cycles = []
    for name, weight in ctx.spec.cycles:
        cycle = ctx.spec.locate(name, ".csv")
        dyn, _ = simulate_designs([design], ctx.catalog, cycle, model="dynamic", control=control)
        qs, _ = simulate_designs([design], ctx.catalog, cycle)
        d, q = dyn.iloc[0], qs.iloc[0]
        completed = bool(d.get("completed", True))
        e_dyn, e_qs = float(d["engine_energy_kj"]), float(q["engine_energy_kj"])
        cycles.append(
            {
                "cycle": name,
                "weight": float(weight),
                "feasible": bool(d["feasible"]),
                "completed": completed,
                "reasons": list(d.get("reasons", [])),
                "engine_energy_kj": _number(e_dyn),
                "quasistatic_energy_kj": _number(e_qs),
                "difference": _number(e_dyn / e_qs - 1.0) if completed else None,
                "fuel_kg": _number(d["fuel_kg"]),
                "quasistatic_fuel_kg": _number(q["fuel_kg"]),
            }
        )
    return {
        "name": design.name,
        "control": control or "paper",
        "cycles": cycles,
        "feasible": all(c["feasible"] for c in cycles),
        "source": "re-run now, as pstopt simulate --model dynamic",
    }


def report_verdicts(ctx: StudyContext, numbers: dict | None) -> dict[int, dict]:
    """The dynamic model's verdicts the study's report already holds (``numbers.json``'s
    ``dynamic`` rows, :func:`pstopt.reports.report.dynamic_table`: the report's first
    ``TRACED`` front designs by the first objective, on the study's first cycle at their
    constant ``engine_speed_rpm``), by the design's row position in the front; {} where there
    are none."""
    import re

    from pstopt.reports.report import TRACED

    rows = (numbers or {}).get("dynamic") or []
    if not rows or not len(ctx.pareto):
        return {}
    first = ctx.spec.objective_columns[0]
    chosen = ctx.pareto.reset_index(drop=True).sort_values(first).head(TRACED)
    cycle = ctx.spec.cycles[0][0]
    out = {}
    for r in rows:
        m = re.match(r"front #(\d+) \((\S+) (\S+)/(\S+)\)$", str(r.get("design", "")))
        if not m or int(m.group(1)) > len(chosen):
            continue
        at = int(chosen.index[int(m.group(1)) - 1])
        front = ctx.pareto.iloc[at]
        if (str(front["architecture"]).upper(), str(front["unit1"]), str(front["unit2"])) != (
            m.group(2),
            m.group(3),
            m.group(4),
        ):
            continue  # a report of other results: not this design's verdict
        verdict = str(r.get("dynamic verdict", ""))
        out[at] = {
            "source": "the study's report (report/numbers.json), run when it was built",
            "control": "paper",
            "feasible": verdict == "feasible",
            "cycles": [
                {
                    "cycle": cycle,
                    "verdict": verdict,
                    "engine_energy_text": str(r.get("dynamic E_CE [kJ]", "")),
                    "quasistatic_text": str(r.get("quasi-static E_CE [kJ]", "")),
                    "difference_text": str(r.get("difference", "")),
                }
            ],
        }
    return out


def read_report_numbers(*folders) -> dict | None:
    """The first ``numbers.json`` (written by ``pstopt report``) found in ``folders``."""
    for folder in folders:
        if folder is not None and (Path(folder) / "numbers.json").is_file():
            return json.loads((Path(folder) / "numbers.json").read_text(encoding="utf-8"))
    return None


def _sizing_inputs(ctx: StudyContext, row):
    """(architecture, ratios, overall gear ratios [-], engine speed [rad/s], displacement
    [m^3/rad], max speed [rad/s]) of a design row, as :func:`pstopt.sizing.general.check`
    takes them (i_g = i_gear i_axle, Eq. 2)."""
    space = ctx.space
    arch = space.architecture(str(row["architecture"]))
    index = {u: k for k, u in enumerate(space.unit_ids)}
    k = [index[str(row["unit1"])], index[str(row["unit2"])]]
    ratios = {c: np.asarray(float(row[c])) for c in arch.ratio_variables}
    gears = [
        np.asarray(float(row[c]) * float(row["axle_ratio"]))
        for c in ("gear_ratio_1", "gear_ratio_2")
    ]
    return (
        arch,
        ratios,
        gears,
        float(row["engine_speed_rpm"]) * RPM_TO_RADPS,
        space.displacement[k],
        space.max_speed[k],
    )


def norm_excess(ctx: StudyContext, row) -> dict[str, np.ndarray]:
    """Every sizing norm of a design (:func:`pstopt.sizing.general.check`, the paper's
    Eqs. 3-5 and 8-11 for its layouts) as a relative excess, <= 0 where it holds. [-]"""
    from pstopt.sizing.general import check

    arch, ratios, gears, w_e, disp, nmax = _sizing_inputs(ctx, row)
    return check(arch, ctx.space.vehicle, ctx.space.torques, ratios, gears, w_e, disp, nmax)


def norm_margins(ctx: StudyContext, row) -> list[dict]:
    """Each norm's margin (minus its excess: > 0 holds, the share left) and whether it holds."""
    excess = norm_excess(ctx, row)
    return [
        {"norm": k, "margin": float(-np.max(v)), "holds": bool(np.max(v) <= 1e-9)}
        for k, v in excess.items()
        if np.all(np.isfinite(v))
    ]


def ratio_intervals(ctx: StudyContext, row) -> dict[str, dict]:
    """For each free continuous variable, its interval within the study's bounds where every
    norm holds with the other variables as they are: ``{var: {"low", "high", "study_low",
    "study_high", "step"}}`` (the contiguous stretch of :data:`INTERVAL_SAMPLES` values
    around the design's value; low = high = None where none holds)."""
    from pstopt.sizing.general import check

    arch, ratios, gears, w_e, disp, nmax = _sizing_inputs(ctx, row)
    names = ["gear_ratio_1", "gear_ratio_2", "engine_speed_rpm", *arch.ratio_variables]
    out = {}
    for var in names:
        bounds = ctx.space.variable(var)
        if bounds.fixed:
            continue
        values = np.linspace(bounds.low, bounds.high, INTERVAL_SAMPLES)
        r = {k: np.broadcast_to(v, values.shape) for k, v in ratios.items()}
        g, w = list(gears), np.full(values.shape, w_e)
        if var.startswith("gear_ratio_"):
            g[int(var[-1]) - 1] = values * float(row["axle_ratio"])
        elif var == "engine_speed_rpm":
            w = values * RPM_TO_RADPS
        else:
            r[var] = values
        excess = check(arch, ctx.space.vehicle, ctx.space.torques, r, g, w, disp, nmax)
        ok = np.all(
            np.stack([np.broadcast_to(v, values.shape) for v in excess.values()]) <= 1e-9, axis=0
        )
        out[var] = {
            "study_low": bounds.low,
            "study_high": bounds.high,
            "step": bounds.step,
            **_stretch(values, ok, float(row[var])),
        }
    return out


def _stretch(values: np.ndarray, ok: np.ndarray, at: float) -> dict:
    """The contiguous run of ``ok`` around ``at`` (the nearest run where ``at`` fails)."""
    if not ok.any():
        return {"low": None, "high": None}
    k = int(np.argmin(np.abs(values - at)))
    if not ok[k]:
        good = np.flatnonzero(ok)
        k = int(good[np.argmin(np.abs(values[good] - at))])
    lo = hi = k
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    while hi < len(ok) - 1 and ok[hi + 1]:
        hi += 1
    return {"low": float(values[lo]), "high": float(values[hi])}


def tractive_diagram(ctx: StudyContext, row, traces: dict) -> dict:
    """The tractive-force diagram of a design: wheel force [kN] against speed [km/h] per gear.

    In gear g up to its top speed (v_shift, v_max) the force is the least of the pressure
    limit (the Table 2 torque norms: the load M_g over the norm's excess + 1, the force at
    which the busier unit reaches ``max_dp``, Eqs. 4, 9, 11) and the engine's power hyperbola
    F = P_rated eta_gearbox eta_axle / v (Table 1's mesh efficiencies); with the Table 2
    scenarios (Eq. 1) and the demand of each cycle (wheel power over speed) as points.
    """
    from pstopt.sizing.general import gear_top_speeds, gear_wheel_torques
    from pstopt.sizing.loads import load_scenarios

    vehicle, r = ctx.space.vehicle, ctx.space.vehicle.rolling_radius_m
    excess = norm_excess(ctx, row)
    power = vehicle.rated_power_w * vehicle.efficiency.gearbox * vehicle.efficiency.axle
    tops, loads = gear_top_speeds(vehicle), gear_wheel_torques(ctx.space.torques)
    gears = []
    for g, (top, load) in enumerate(zip(tops, loads)):
        worst = max(
            float(np.max(v))
            for k, v in excess.items()
            if k.endswith(f"torque (Table 2), gear {g + 1}")
        )
        speed = np.linspace(top / TRACTIVE_SPEEDS, top, TRACTIVE_SPEEDS)
        force = np.minimum(load / r / (1.0 + worst), power / speed)
        gears.append(
            {
                "gear": g + 1,
                "speed_kmh": _rounded(speed / KMH_TO_MPS, 5),
                "force_kn": _rounded(force / 1e3, 5),
            }
        )
    hyper_v = np.linspace(tops[-1] / TRACTIVE_SPEEDS, tops[-1], TRACTIVE_SPEEDS)
    scen_speed = {
        "I": vehicle.max_speed_mps,
        "II": vehicle.scenarios.low_speed_kmh * KMH_TO_MPS,
        "III": vehicle.scenarios.low_speed_kmh * KMH_TO_MPS,
    }
    scenarios = [
        {
            "name": s.name,
            "speed_kmh": scen_speed[s.name] / KMH_TO_MPS,
            "force_kn": s.wheel_torque / r / 1e3,
        }
        for s in load_scenarios(vehicle)
    ]
    demand = {}
    for cycle, tr in traces.items():
        v = np.asarray(tr.get("speed_kmh", []), float) * KMH_TO_MPS
        p = np.asarray(tr.get("wheel_power_kw", []), float) * 1e3
        moving = v > 0.5 * KMH_TO_MPS
        demand[cycle] = {
            "speed_kmh": _rounded(v[moving] / KMH_TO_MPS, 5),
            "force_kn": _rounded(p[moving] / v[moving] / 1e3, 5),
        }
    return {
        "gears": gears,
        "hyperbola": {
            "speed_kmh": _rounded(hyper_v / KMH_TO_MPS, 5),
            "force_kn": _rounded(power / hyper_v / 1e3, 5),
        },
        "scenarios": scenarios,
        "demand": demand,
        "rated_power_kw": vehicle.rated_power_kw,
    }


def teeth_text(row) -> dict:
    """Tooth counts sun/planet/ring of each planetary the row has (none in an older table)."""
    out = {}
    for suffix, label in (("", "planetary"), ("_2", "planetary 2")):
        z = [_value(row, f"{m}_teeth{suffix}") for m in ("sun", "planet", "ring")]
        if all(v is not None for v in z):
            out[label] = "/".join(str(int(v)) for v in z)
    return out


#: Nearest buildable tooth sets offered per arrangement (*assumed*: a short list to pick from).
TOOTH_CHOICES = 4


def tooth_choices(ctx: StudyContext, planetary_ratio) -> list[dict]:
    """The buildable tooth sets nearest a planetary ratio i_o (Eq. 6) in either arrangement
    (:func:`pstopt.sizing.planetary.check_planetary_ratio`), each with the i_o it gives."""
    from pstopt.sizing.planetary import check_planetary_ratio

    if planetary_ratio is None or not math.isfinite(float(planetary_ratio)):
        return []
    check = check_planetary_ratio(
        float(planetary_ratio), ctx.catalog.planetary_rules, count=TOOTH_CHOICES
    )
    return [
        {
            "arrangement": a.name,
            "sun_teeth": t.sun,
            "planet_teeth": t.planet,
            "ring_teeth": t.ring,
            "planetary_ratio": t.planetary_ratio,
        }
        for a in check.arrangements
        for t in a.nearest
    ]


def design_detail(
    ctx: StudyContext,
    row,
    name: str,
    traces: bool = True,
    scored: dict | None = None,
    controls: dict | None = None,
    dynamic: dict | None = None,
    with_controls: bool = True,
) -> dict:
    """What the detail panel shows of one design: units, ratios, teeth, binding norms, every
    norm's margin, the intervals of the free variables, the score on each cycle with its
    losses (``scored``: :func:`score_designs` of it, when already run), the fuel under each
    control (``controls``: :func:`control_fuels` of it, when already run; None without
    ``with_controls``), the dynamic
    verdict (``dynamic``, None: not re-run), traces, the units' speed limits
    (``max_speed_rpm`` [rpm]) and the tractive-force diagram."""
    design = row_design(ctx, row, name, _value(row, "control"))
    scored = scored or score_cycles(ctx, design, traces)
    if controls is None and with_controls:
        controls = control_fuels(ctx, [design])[0]
    ratios = {c: _value(row, c) for c in POINT_RATIOS}
    units = ctx.space.unit_data
    return {
        "name": name,
        "architecture": design.architecture,
        "family": ctx.space.architecture(design.architecture).family,
        "unit1": design.unit1,
        "unit2": design.unit2,
        "cost": float(units.loc[design.unit1, "cost"] + units.loc[design.unit2, "cost"]),
        "displacement_cc": float(
            units.loc[design.unit1, "displacement_cc"] + units.loc[design.unit2, "displacement_cc"]
        ),
        "mass_kg": float(units.loc[design.unit1, "mass_kg"] + units.loc[design.unit2, "mass_kg"]),
        "ratios": {k: (float(v) if v is not None else None) for k, v in ratios.items()},
        "topology": str(_value(row, "topology") or ""),
        "teeth": teeth_text(row),
        "binds": str(_value(row, "binds") or ""),
        "norms": norm_margins(ctx, row),
        "intervals": ratio_intervals(ctx, row),
        "control": design.control or "paper",
        "tooth_choices": tooth_choices(ctx, ratios.get("planetary_ratio")),
        **scored,
        "controls": controls,
        "dynamic": dynamic,
        "unit_limits": {
            "unit1_max_speed_rpm": float(units.loc[design.unit1, "max_speed_rpm"]),
            "unit2_max_speed_rpm": float(units.loc[design.unit2, "max_speed_rpm"]),
        },
        "tractive": tractive_diagram(ctx, row, scored["traces"]),
    }


# --- the front -----------------------------------------------------------------------------------


def knee_index(values: np.ndarray) -> int | None:
    """The knee of a front (:data:`KNEE_RULE`): the row of ``values`` (n, objectives; all
    minimised) nearest the ideal point once each objective is scaled to [0, 1] over the
    front (an objective of one value counts 0). None for an empty front."""
    v = np.asarray(values, float)
    if not len(v):
        return None
    low, span = v.min(0), np.ptp(v, axis=0)
    scaled = np.where(span > 0, (v - low) / np.where(span > 0, span, 1.0), 0.0)
    return int(np.argmin(np.sqrt((scaled**2).sum(1))))


def _categorical(frame: pd.DataFrame, col: str) -> tuple[list, list]:
    values = frame[col].astype(str).to_numpy() if col in frame else np.full(len(frame), "")
    labels, codes = np.unique(values, return_inverse=True)
    return list(labels), codes.astype(int).tolist()


def points_payload(frame: pd.DataFrame, columns) -> dict:
    """Columnar points: categorical columns as labels and codes, numbers rounded."""
    out = {"n": len(frame), "categories": {}, "values": {}}
    for col in CATEGORIES:
        labels, codes = _categorical(frame, col)
        out["categories"][col] = {"labels": labels, "codes": codes}
    for col in (*columns, *POINT_RATIOS):
        if col in frame and col not in out["values"]:
            out["values"][col] = _rounded(frame[col])
    return out


def baselines_payload(ctx: StudyContext) -> list[dict]:
    """The study's baselines with their objective values where the objectives apply (a
    torque-converter machine has no unit cost: only its engine energy or fuel, scored by
    :func:`simulate_designs` on the study's cycles)."""
    from pstopt.reports.report import study_baselines

    out = []
    for _, r in ctx.refs.iterrows() if len(ctx.refs) else ():
        out.append(
            {
                "name": r["name"],
                "architecture": r["architecture"],
                "feasible": bool(r["feasible"]),
                "values": {c: float(r[c]) for _, c, _ in objective_columns(ctx) if c in r},
            }
        )
    scored = {b["name"] for b in out}
    for name in study_baselines(ctx.space):
        design = ctx.catalog.design(name)
        if name in scored or not design.has_converter:
            continue
        weighted = score_cycles(ctx, design, traces=False)["weighted"]
        values = {c: weighted[c] for _, c, _ in objective_columns(ctx) if c in weighted}
        out.append(
            {
                "name": name,
                "architecture": design.architecture,
                "feasible": True,
                "values": values,
                "note": "no hydraulic units: on the energy/fuel axis only",
            }
        )
    return out


def build_payload(
    results_dir=None, *, ctx: StudyContext | None = None, numbers: dict | None = None
) -> dict:
    """Everything the page shows of a results folder, as one JSON-ready dict.

    ``numbers``: the study report's ``numbers.json`` (its dynamic verdicts, :func:`report_verdicts`);
    default: ``RESULTS/report/numbers.json`` where it exists."""
    ctx = ctx or load_context(results_dir)
    if numbers is None:
        numbers = read_report_numbers(ctx.folder / "report")
    objectives = objective_columns(ctx)
    cols = [c for _, c, _ in objectives]
    feasible, source = feasible_designs(ctx)
    drawn, drawn_note = drawn_points(feasible, ctx.pareto)
    front = with_unit_columns(ctx, ctx.pareto)
    knee = (
        knee_index(front[cols].to_numpy(float))
        if len(cols) > 1
        else (int(np.argmin(front[cols[0]].to_numpy(float))) if len(front) else None)
    )
    detailed = list(front.head(DETAILED_FRONT).iterrows())
    names = [f"front-{k + 1}" for k in range(len(detailed))]
    designs = [row_design(ctx, r, n) for n, (_, r) in zip(names, detailed)]
    scored, controls = score_designs(ctx, designs), control_fuels(ctx, designs)
    verdicts = report_verdicts(ctx, numbers)
    details = [
        design_detail(ctx, r, n, scored=sc, controls=cf, dynamic=verdicts.get(k))
        for k, (n, (_, r), sc, cf) in enumerate(zip(names, detailed, scored, controls))
    ]
    missing = [c for c in ("family", "sun_teeth", "binds") if c not in ctx.trials]
    notes = list(ctx.meta.get("rebuilt", [])) + (
        [ctx.meta["format_note"]] if "format_note" in ctx.meta else []
    )
    if missing:
        notes.append(
            "this results folder predates the column(s) "
            + ", ".join(missing)
            + ": the page leaves them out"
        )
    if len(front) > DETAILED_FRONT:
        notes.append(
            f"full details (scores, fuel under each control, traces) of the first "
            f"{DETAILED_FRONT} of the front's {len(front)} designs (by the first "
            "objective) only: each costs a second or so of CPU per cycle (mostly the "
            "best-speed and dp controls); `pstopt explore` scores any other on demand"
        )
    return {
        "study": {
            "name": ctx.spec.name,
            "description": ctx.spec.description,
            "objectives": [{"key": o, "column": c, "label": lab} for o, c, lab in objectives],
            "cycles": [[n, float(w)] for n, w in ctx.spec.cycles],
            "control": ctx.spec.control,
            "vehicle": ctx.spec.vehicle,
            "engine": ctx.spec.engine,
            "units": list(ctx.space.unit_ids),
            "mode": ctx.meta.get("mode", "search"),
        },
        "source": source,
        "drawn": drawn_note,
        "feasible_count": len(feasible),
        "points": points_payload(
            drawn, cols + ["cost", "displacement_cc", "mass_kg", "engine_energy_kj", "fuel_kg"]
        ),
        "front": {
            **points_payload(front, cols + ["cost", "engine_energy_kj"]),
            "knee": knee,
            "knee_rule": KNEE_RULE,
        },
        "details": details,
        "detail_limit": DETAILED_FRONT,
        "baselines": baselines_payload(ctx),
        "notes": notes,
        "live": False,
    }


# --- the page ------------------------------------------------------------------------------------


def plotly_js() -> str:
    """The plotly.min.js the ``plotly`` package ships (inlined: the page works offline)."""
    import plotly

    return (Path(plotly.__file__).parent / "package_data" / "plotly.min.js").read_text(
        encoding="utf-8"
    )


def render_page(payload: dict, *, live: bool = False) -> str:
    """The self-contained page: the template with Plotly, the style, the script and the
    payload inlined (``</`` escaped inside the JSON so no string ends a script element)."""
    data = json.dumps({**payload, "live": live}, separators=(",", ":"), allow_nan=False)
    data = data.replace("</", "<\\/")
    template = (PAGE_DIR / "page.html").read_text(encoding="utf-8")
    parts = {
        "{{TITLE}}": f"pstopt explore: {payload['study']['name']}",
        "{{CSS}}": (PAGE_DIR / "page.css").read_text(encoding="utf-8"),
        "{{PLOTLY}}": plotly_js(),
        "{{DATA}}": data,
        "{{SCRIPT}}": (PAGE_DIR / "page.js").read_text(encoding="utf-8"),
    }
    out = template
    for key in ("{{TITLE}}", "{{CSS}}", "{{DATA}}", "{{SCRIPT}}", "{{PLOTLY}}"):
        head, sep, tail = out.partition(key)
        out = head + parts[key] + tail if sep else out
    return out


def write_interactive(
    results_dir, out_path=None, *, ctx: StudyContext | None = None, numbers: dict | None = None
) -> Path:
    """Write ``explore.html`` (default ``RESULTS/report/explore.html``); returns its path.

    ``numbers``: the report's ``numbers.json`` (default: the one beside ``out_path``, else
    ``RESULTS/report/``'s)."""
    out = Path(out_path) if out_path else Path(results_dir) / "report" / "explore.html"
    out.parent.mkdir(parents=True, exist_ok=True)
    if numbers is None:
        numbers = read_report_numbers(out.parent, Path(results_dir) / "report")
    out.write_text(
        render_page(build_payload(results_dir, ctx=ctx, numbers=numbers)), encoding="utf-8"
    )
    return out


# --- the what-if panel ---------------------------------------------------------------------------

CHANGE_KEYS = (
    "architecture",
    "unit1",
    "unit2",
    *POINT_RATIOS,
    "topology",
    "sun_teeth",
    "planet_teeth",
    "ring_teeth",
    "control",
)


def checked_change(ctx: StudyContext, change: dict) -> dict:
    """A changed design's variables (:data:`CHANGE_KEYS`) as a design row, the ratios as
    floats (NaN where absent); a unit, architecture or control the study does not have is an
    :class:`InputError`."""
    from pstopt.errors import InputError, Problem

    row = {k: change.get(k) for k in CHANGE_KEYS}
    for key in ("unit1", "unit2"):
        if row[key] not in ctx.space.unit_ids:
            raise InputError(Problem("what-if", None, key, "not a unit of the study", row[key]))
    if row["architecture"] not in {a for a in ctx.trials["architecture"].unique()}:
        raise InputError(
            Problem(
                "what-if",
                None,
                "architecture",
                "not an architecture of the study",
                row["architecture"],
            )
        )
    if row["control"] is not None and row["control"] not in CONTROLS:
        raise InputError(
            Problem("what-if", None, "control", "one of " + ", ".join(CONTROLS), row["control"])
        )
    for key in POINT_RATIOS:
        row[key] = np.nan if row[key] is None else float(row[key])
    return row


def whatif(ctx: StudyContext, change: dict) -> dict:
    """A changed design re-sized and re-scored: every norm with its margin, the intervals of
    the free variables, the score on each cycle through :func:`simulate_designs` and the
    weighted sums (the study's objectives: ``objectives``), the fuel under each control,
    traces and tractive forces.

    ``change`` holds the design's variables (:data:`CHANGE_KEYS`, :func:`checked_change`);
    ``"controls": false`` in it leaves out the fuel under each control (``controls`` None:
    its best-speed and dp runs are most of a re-score's time, so the what-if panel's sliders
    skip them; a design scored on demand for the detail panel has them).
    """
    row = checked_change(ctx, change)
    detail = design_detail(
        ctx,
        pd.Series(row),
        str(change.get("name") or "what-if"),
        with_controls=change.get("controls", True) is not False,
    )
    values = {
        "cost": detail["cost"],
        "displacement_cc": detail["displacement_cc"],
        "mass_kg": detail["mass_kg"],
        **detail["weighted"],
    }
    detail["objectives"] = {c: values.get(c) for _, c, _ in objective_columns(ctx)}
    detail["feasible"] = all(n["holds"] for n in detail["norms"]) and not any(
        c["reasons"] for c in detail["cycles"]
    )
    return detail


def design_toml(design: Design) -> str:
    """A design file (``catalog/data/designs/*.toml`` layout) of a :class:`Design`, with its
    planetaries' ``topology`` and tooth counts where it has them (the optional keys of
    :data:`pstopt.catalog.schemas.TEETH_KEYS`)."""

    def text(v):
        return json.dumps(v)

    lines = [f"name = {text(design.name)}", f"architecture = {text(design.architecture)}"]
    if design.description:
        lines.append(f"description = {text(design.description)}")
    if design.vehicle:
        lines.append(f"vehicle = {text(str(design.vehicle))}")
    lines += [
        f"unit1 = {text(design.unit1)}",
        f"unit2 = {text(design.unit2)}",
        "gearbox_ratios = ["
        + ", ".join(repr(float(g)) for g in design.gearbox_ratios)
        + "]   # low gear first",
        f"axle_ratio = {float(design.axle_ratio)!r}",
    ]
    for c in RATIO_VARIABLES:
        v = getattr(design, c)
        if v is not None:
            lines.append(f"{c} = {float(v)!r}")
    lines += [
        f"engine = {text(design.engine)}",
        f"engine_speed_rpm = {float(design.engine_speed_rpm)!r}",
    ]
    if design.control:
        lines.append(f"control = {text(design.control)}")
    teeth = [
        f"{k} = {int(getattr(design, k))}"
        for ratio, keys in TEETH_KEYS.items()
        if getattr(design, ratio) is not None
        for k in keys
        if getattr(design, k) is not None
    ]
    if design.topology and teeth:
        lines += [f"topology = {text(design.topology)}", *teeth]
    return "\n".join(lines) + "\n"


def _teeth_give(teeth: dict, topology, ratio: float) -> bool:
    """Whether the tooth set gives the planetary ratio i_o (z_R/z_S with the sun on the S
    shaft, z_S/z_R with the ring there, Eq. 6) to 1e-9: a set the ratio slider has since
    left is not written."""
    ring_over_sun = teeth["ring_teeth"] / teeth["sun_teeth"]
    i_o = {"sun-on-s": ring_over_sun, "ring-on-s": 1.0 / ring_over_sun}.get(topology)
    return i_o is not None and abs(i_o - ratio) <= 1e-9 * abs(ratio)


def save_design(ctx: StudyContext, change: dict, path) -> Path:
    """Write the what-if design as a design file at ``path`` (``NAME.toml``; the name is the
    file's stem) that ``pstopt simulate --design PATH`` reads; returns the path."""
    path = Path(path)
    row = {k: change.get(k) for k in CHANGE_KEYS}
    for key in POINT_RATIOS:
        row[key] = np.nan if row[key] is None else float(row[key])
    design = row_design(ctx, pd.Series(row), path.stem, row.get("control"))
    vehicle = design.vehicle  # a vehicle file (not a catalogue name): its absolute path
    design = replace(
        design,
        description=f"what-if from study {ctx.spec.name}",
        vehicle=str(Path(vehicle).resolve()) if vehicle and Path(vehicle).suffix else vehicle,
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    teeth = {
        k: int(row[k])
        for k in TEETH_KEYS["planetary_ratio"]
        if _value(row, k) is not None and math.isfinite(float(row[k]))
    }
    if (
        design.planetary_ratio is not None
        and len(teeth) == 3
        and _teeth_give(teeth, row.get("topology"), design.planetary_ratio)
    ):
        design = replace(design, topology=str(row["topology"]), **teeth)
    path.write_text(design_toml(design), encoding="utf-8")
    return path
