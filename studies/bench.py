"""Speed of the quasi-static scoring engine and of the dynamic model, measured (never asserted in
tests); the search against the exhaustive grid on a study. The figures are plain dicts;
``pstopt bench`` (:mod:`pstopt.cli.bench`) prints them."""

from __future__ import annotations

import os
import platform

import numpy as np
import resource
import time
from dataclasses import replace


def feasible_pst_designs(catalog, n: int, seed: int, study: str = "paper-wheel-loader"):
    """``n`` random PST designs that meet the sizing norms: positions drawn uniformly in the
    default study's design space (catalogue units, tooth-count planetaries, ratios inside the
    norms' intervals) and decoded as the search decodes them."""
    import numpy as np
    import pandas as pd

    from pstopt.sizing.decode import PAPER_PST, decode
    from pstopt.studies.space import Space
    from pstopt.studies.study import load_study

    space = Space.build(load_study(study), catalog)
    rng = np.random.default_rng(seed)
    kept, count = [], 0
    while count < n:  # a share of the random positions meets every norm: a round or two
        designs = decode(
            space, PAPER_PST, random_positions(space, PAPER_PST, 2 * (n - count) + 16, rng)
        )
        designs = designs[designs["norm_violation"] <= 0]
        kept.append(designs)
        count += len(designs)
    rows = pd.concat(kept, ignore_index=True).iloc[:n]
    base = catalog.design("paper-pst")
    return [
        replace(
            base,
            name=f"bench-{k}",
            unit1=r.unit1,
            unit2=r.unit2,
            gearbox_ratios=(r.gear_ratio_1, r.gear_ratio_2),
            axle_ratio=r.axle_ratio,
            planetary_ratio=r.planetary_ratio,
            split_ratio_1=r.split_ratio_1,
            split_ratio_2=r.split_ratio_2,
            engine_speed_rpm=r.engine_speed_rpm,
        )
        for k, r in enumerate(rows.itertuples())
    ]  # building inputs, not simulating


def measure(n_designs: int = 10_000, seed: int = 0, profile_designs: int = 256) -> dict:
    """Every figure of ``pstopt bench``, each section with :func:`machine_record` beside it."""
    import numba

    from pstopt.catalog import load_catalog
    from pstopt.simulate.batch import batch_from_designs
    from pstopt.simulate.profile import one_thread_cpu_seconds
    from pstopt.simulate.quasistatic import Scenario, simulate_batch

    catalog = load_catalog()
    vehicle = catalog.vehicle("paper-10t")
    scenario = Scenario.build(
        catalog.cycle("paper-120s"),
        vehicle,
        catalog.engine("jd-4045-90kw"),
        cycle_name="paper-120s",
    )
    designs = feasible_pst_designs(catalog, max(n_designs, 64), seed)  # the dynamic batch too
    batch = batch_from_designs(designs[:n_designs], catalog)
    steps = scenario.load.steps

    t0 = time.perf_counter()
    simulate_batch(batch_from_designs(designs[:2], catalog), scenario, backend="numba")
    compile_s = time.perf_counter() - t0

    # best of 3 by the wall, as the entry point's: a first call also starts the thread pool
    # and faults the output pages in
    seconds = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        results = simulate_batch(batch, scenario, backend="numba")
        seconds = min(seconds, time.perf_counter() - t0)
    cpu_s = one_thread_cpu_seconds(lambda: simulate_batch(batch, scenario, backend="numba"))
    entry = measure_entry_point(designs[:n_designs], catalog, scenario)

    n_ref = max(1, n_designs // 10)
    ref_batch = batch_from_designs(designs[:n_ref], catalog)
    t0 = time.perf_counter()
    simulate_batch(ref_batch, scenario, backend="numpy")  # the reference, chunked
    ref_seconds = time.perf_counter() - t0

    control = measure_control(designs[: max(1, min(n_designs, 1000) // 5)], catalog, scenario)
    mode_batch = batch_from_designs(designs[: min(n_designs, 4000)], catalog)
    modes = measure_modes(mode_batch, catalog)
    loss_terms = measure_loss_terms(mode_batch, scenario)
    profile = measure_profile(
        batch_from_designs(designs[: min(n_designs, profile_designs)], catalog), catalog, scenario
    )
    dynamic = measure_dynamic(designs[:64])
    quasistatic = {
        "designs": n_designs,
        "steps": steps,
        "seconds": round(seconds, 4),
        "design_steps_per_s": n_designs * steps / seconds,
        "threads": numba.get_num_threads(),
        "one_thread_cpu_seconds": round(cpu_s, 4),
        "one_thread_design_steps_per_s": n_designs * steps / cpu_s,
        "compile_seconds": round(compile_s, 3),
        "feasible_share": float(results["feasible"].mean()),
        "entry_point": entry,
    }
    figures = {
        "quasistatic": quasistatic,
        "quasistatic_numpy_reference": {
            "designs": n_ref,
            "steps": steps,
            "seconds": round(ref_seconds, 4),
            "design_steps_per_s": n_ref * steps / ref_seconds,
        },
        "control": control,
        "modes": modes,
        "loss_terms_ns_per_point_per_core": loss_terms,
        "profile": profile,
        "target": target_budget(quasistatic, scenario, 1e8),
        "fastsim": measure_fastsim(quasistatic),
        "dynamic": dynamic,
        "peak_memory_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }
    return with_machine(figures)


def measure_entry_point(designs: list, catalog, scenario) -> dict:
    """The same designs through the one entry point, :func:`pstopt.simulate.designs.simulate_designs`,
    from their designs table (:func:`pstopt.sizing.design_table.designs_table`, built before the
    clock starts) on the prebuilt scenario, as the study scores them: the kernel plus building
    its batch from the table, best of 3 [s]."""
    from pstopt.simulate.designs import simulate_designs
    from pstopt.sizing.design_table import designs_table

    table = designs_table(designs, catalog)
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        simulate_designs(table, catalog, scenario=scenario, backend="numba")
        best = min(best, time.perf_counter() - t0)
    steps = scenario.load.steps
    return {
        "designs": len(designs),
        "seconds": round(best, 4),
        "design_steps_per_s": len(designs) * steps / best,
    }


def measure_profile_only(profile_designs: int = 256, seed: int = 0) -> dict:
    """:func:`measure_profile` alone (``pstopt bench --profile``), with :func:`machine_record`."""
    from pstopt.catalog import load_catalog
    from pstopt.simulate.batch import batch_from_designs
    from pstopt.simulate.quasistatic import Scenario

    catalog = load_catalog()
    scenario = Scenario.build(
        catalog.cycle("paper-120s"),
        catalog.vehicle("paper-10t"),
        catalog.engine("jd-4045-90kw"),
        cycle_name="paper-120s",
    )
    batch = batch_from_designs(feasible_pst_designs(catalog, profile_designs, seed), catalog)
    return dict(measure_profile(batch, catalog, scenario), machine=machine_record())


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``, else :func:`platform.processor`)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_record() -> dict:
    """What a figure was measured on and when: CPU model and count, numba's thread count,
    numba's, numpy's and Python's versions, the platform and the date (UTC)."""
    import datetime

    import numba

    return {
        "cpu_model": cpu_model(),
        "cpus": os.cpu_count(),
        "threads": numba.get_num_threads(),
        "numba": numba.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "date_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }


def with_machine(figures: dict) -> dict:
    """``figures`` with :func:`machine_record` under ``"machine"`` in each section (a dict)
    and at the top."""
    record = machine_record()
    out = {k: (dict(v, machine=record) if isinstance(v, dict) else v) for k, v in figures.items()}
    out["machine"] = record
    return out


def target_budget(quasistatic: dict, scenario, rate: float) -> dict:
    """What ``rate`` design-steps/s asks of each core, against the measured: ns per design-step
    and per distinct point of the cycle (the kernel solves those) on this machine's threads."""
    from pstopt.simulate.kernel import distinct_steps

    threads = quasistatic["threads"]
    steps, points = scenario.load.steps, len(distinct_steps(scenario.load)[0])
    per_step = 1e9 * threads / rate
    measured = 1e9 / quasistatic["one_thread_design_steps_per_s"]
    return {
        "design_steps_per_s": rate,
        "threads": threads,
        "ns_per_design_step_per_core": per_step,
        "ns_per_distinct_point_per_core": per_step * steps / points,
        "measured_ns_per_design_step_one_thread": measured,
        "speed_up_needed_per_core": measured / per_step,
    }


#: FASTSim's own example: a vehicle and a cycle of its bundled resources.
FASTSIM_EXAMPLE = ("2012_Ford_Fusion.yaml", "udds.csv")


def measure_fastsim(quasistatic: dict | None = None, repeats: int = 20) -> dict | None:
    """FASTSim's steps/s on its own example (:data:`FASTSIM_EXAMPLE`, one thread's CPU time,
    best of ``repeats``: one run takes some 10 ms) and pstopt's design-steps/s over it (1 thread, and on the
    kernel's threads by the wall), where FASTSim is installed (``pip install
    pstopt[fastsim]``); else None."""
    try:
        import fastsim
    except ImportError:
        return None
    from importlib.metadata import version

    vehicle = fastsim.Vehicle.from_resource(FASTSIM_EXAMPLE[0])
    cycle = fastsim.Cycle.from_resource(FASTSIM_EXAMPLE[1])
    best = np.inf
    for _ in range(repeats):
        drive = fastsim.SimDrive(vehicle, cycle)
        t0 = time.process_time()
        drive.run()
        best = min(best, time.process_time() - t0)
    steps = int(cycle.len())
    out = {
        "version": version("fastsim"),
        "vehicle": FASTSIM_EXAMPLE[0],
        "cycle": FASTSIM_EXAMPLE[1],
        "steps": steps,
        "seconds": best,
        "steps_per_s": steps / best,
    }
    if quasistatic is not None:
        out["ratio_one_thread"] = quasistatic["one_thread_design_steps_per_s"] / out["steps_per_s"]
        out["ratio_wall"] = quasistatic["design_steps_per_s"] / out["steps_per_s"]
    return out


#: One-mode cycles for :func:`measure_modes`: (name, gear, speed [km/h] as a function of time
#: [s], pull [N]); speeds jittered by a fraction of a mm/s so that no two intervals coincide.
MODE_CYCLES = (
    ("cruise in gear 2", 2, lambda t: 30.0 + 5.0 * np.sin(t), 0.0),
    ("pull in gear 1", 1, lambda t: 4.0 + np.sin(t), 30_000.0),
    ("braking in gear 2", 2, lambda t: np.maximum(40.0 - 0.2 * t, 1.0), 0.0),
)
MODE_INTERVALS = 2000


def mode_scenarios(catalog, seed: int = 1) -> list:
    """The one-mode cycles of :data:`MODE_CYCLES` as scenarios (every interval distinct), after
    a cycle of one standstill point (the per-design set-up): ``[(name, scenario), ...]``."""
    import pandas as pd

    from pstopt.simulate.quasistatic import Scenario

    vehicle, engine = catalog.vehicle("paper-10t"), catalog.engine("jd-4045-90kw")
    t = np.round(np.arange(MODE_INTERVALS + 1) * 0.1, 10)
    rng = np.random.default_rng(seed)
    cycles = [("set-up per design (one standstill point)", 1, lambda t: 0.0 * t, 0.0), *MODE_CYCLES]
    out = []
    for name, gear, speed, pull in cycles:
        v = speed(t) + (
            1e-3 * rng.random(len(t)) if name.startswith(("cruise", "pull", "brak")) else 0.0
        )
        cycle = pd.DataFrame(
            {
                "time_s": t,
                "speed_kmh": v,
                "gear": gear,
                "rolling_resistance": 0.015,
                "slope": 0.0,
                "pull_n": pull,
                "cargo_kg": 0.0,
            }
        )
        out.append((name, Scenario.build(cycle, vehicle, engine, cycle_name=name)))
    return out


def kernel_cpu_seconds(arrays: dict, scenario, repeats: int = 3) -> float:
    """CPU time of the scoring kernel (``run_kernel``) on one thread, best of ``repeats``
    (after a run that compiles or loads it). [s]"""
    from pstopt.simulate.kernel import run_kernel
    from pstopt.simulate.profile import one_thread_cpu_seconds
    from pstopt.simulate.quasistatic import PEAK_EFFICIENCY_MIN_POWER_W

    run_kernel(arrays, scenario, PEAK_EFFICIENCY_MIN_POWER_W)
    return one_thread_cpu_seconds(
        lambda: run_kernel(arrays, scenario, PEAK_EFFICIENCY_MIN_POWER_W), repeats
    )


def measure_modes(batch, catalog, seed: int = 1) -> dict:
    """Where the kernel's time goes: ns per solved operating point of one thread's CPU time on
    cycles of one mode each (:data:`MODE_CYCLES`, every interval distinct), and the per-design
    set-up (a cycle of one standstill point). The kernel is the one ``simulate_batch`` uses."""
    from pstopt.simulate.kernel import distinct_steps
    from pstopt.simulate.quasistatic import design_arrays

    out = {}
    for name, scenario in mode_scenarios(catalog, seed):
        seconds = kernel_cpu_seconds(design_arrays(batch, scenario), scenario)
        points = len(distinct_steps(scenario.load)[0])
        out[name] = {
            "designs": len(batch),
            "points": points,
            "ns_per_point_per_core": 1e9 * seconds / (len(batch) * points),
        }
    return out


def candidate_label(index: int) -> str:
    """Which unit is full and each unit's role in candidate ``index`` of
    :data:`pstopt.simulate.pointsolve.CANDIDATES`."""
    from pstopt.simulate.pointsolve import CANDIDATES

    full2, role, side = CANDIDATES[index]
    full, free = (2, 1) if full2 else (1, 2)
    act = lambda sign: "pumping" if sign > 0 else "motoring"  # noqa: E731
    return f"candidate {index}: unit {full} full {act(role)}, unit {free} {act(side)}"


def profile_table(arrays: dict, scenario, repeats: int = 5) -> dict:
    """The evaluator's cost per piece on ``scenario`` (:mod:`pstopt.simulate.profile`: one
    thread's CPU time per design and distinct point [ns], pruning held fixed): the set-up and
    the whole ``evaluate_point`` as they are, every other piece as its prefix less the
    set-up (the losses, fuel and limits as the next prefix less the previous)."""
    from pstopt.simulate.pointsolve import N_CANDIDATES
    from pstopt.simulate.profile import STAGES, profile_points

    def t(stage, index=0):
        return profile_points(arrays, scenario, stage, index, repeats)

    base = t(0)
    setting, whole, evaluated = t(6), t(7), t(8)
    out = {STAGES[0]: base, STAGES[1]: t(1) - base}
    out |= {
        f"{candidate_label(c)}, pass 1 (closed form alone)": t(2, c) - base
        for c in range(N_CANDIDATES)
    }
    out[STAGES[3] + " (no pruning)"] = t(3) - base
    out |= {f"screening {candidate_label(c)}": t(4, c) - base for c in range(N_CANDIDATES)}
    out |= {
        f"screening unit {u} at full, its three candidates at once": t(9, u - 1) - base
        for u in (1, 2)
    }
    out[STAGES[5]] = t(5) - base
    out[STAGES[6]] = setting - base
    out["losses at the point (solve_point less the setting)"] = whole - setting
    out["fuel and limits (evaluate_point less solve_point)"] = evaluated - whole
    out[STAGES[8]] = evaluated
    return out


def measure_profile(batch, catalog, scenario, seed: int = 1) -> dict:
    """:func:`profile_table` on each one-mode cycle (:func:`mode_scenarios`) and on the bench's
    cycle, the scoring kernel's own cost per point alongside (one thread, CPU time); and the
    six candidates' pass 1 without pruning on the bench's cycle with each Wilson loss term
    set to zero in turn (the same work whatever the data: what a term costs); and the same
    candidates with the designs innermost (:func:`vectorised_candidates`)."""
    from pstopt.simulate.kernel import distinct_steps
    from pstopt.simulate.pointsolve import N_CANDIDATES
    from pstopt.simulate.profile import profile_points
    from pstopt.simulate.quasistatic import design_arrays

    modes = {}
    named = [*mode_scenarios(catalog, seed)[1:], (scenario.cycle_name, scenario)]
    for name, sc in named:
        arrays = design_arrays(batch, sc)
        table = profile_table(arrays, sc)
        points = len(distinct_steps(sc.load)[0])
        table["scoring kernel (evaluate_point, sums, maxima, flags)"] = (
            1e9 * kernel_cpu_seconds(arrays, sc) / (len(batch) * points)
        )
        modes[name] = table
    base = design_arrays(batch, scenario)
    terms = {}
    for label, zero in loss_term_variants().items():
        arrays = dict(base, terms1=base["terms1"].copy(), terms2=base["terms2"].copy())
        for k in zero:
            arrays["terms1"][:, k] = 0.0
            arrays["terms2"][:, k] = 0.0
        terms[label] = profile_points(arrays, scenario, 3) - profile_points(arrays, scenario, 0)
    return {
        "designs": len(batch),
        "clock": "CPU time of one thread, best of 5",
        "unit": "ns per design and distinct point",
        "candidates": N_CANDIDATES,
        "modes": modes,
        "six_candidates_by_loss_term": terms,
        "vectorised_over_designs": vectorised_candidates(base, scenario),
    }


def vectorised_candidates(arrays: dict, scenario, block: int = 64, repeats: int = 5) -> dict:
    """The candidates' pass 1 with the designs innermost, in blocks of ``block``
    (:func:`pstopt.simulate.profile.lane_points`: numba's SIMD over contiguous designs), each
    less the set-up into the block's rows, beside the same arithmetic one design at a time
    (:func:`pstopt.simulate.profile.profile_points`: the predicted candidate, stage 10, and all
    six, stage 3, each less stage 0), on ``scenario`` (one thread's CPU time per design and
    distinct point; a smaller batch is one block; the speed-up NaN where a difference is not
    positive, as on a loaded machine). [ns]"""
    from pstopt.simulate.profile import LANE_STAGES, lane_points, profile_points

    block = min(block, len(arrays["d1"]))
    lanes = [lane_points(arrays, scenario, stage, block, repeats) for stage in range(3)]
    scalar = [profile_points(arrays, scenario, stage, 0, repeats) for stage in (0, 10, 3)]
    out: dict = {"block": block, "set_up_into_rows": lanes[0]}
    for stage, key in ((1, "predicted_candidate"), (2, "six_candidates")):
        vectorised, one = lanes[stage] - lanes[0], scalar[stage] - scalar[0]
        out[key] = {
            "label": LANE_STAGES[stage],
            "vectorised": vectorised,
            "one_design_at_a_time": one,
            "speed_up": one / vectorised if vectorised > 0 and one > 0 else float("nan"),
        }
    return out


def loss_term_variants() -> dict:
    """Which Wilson terms (:data:`LOSS_TERMS`' indices) each variant sets to zero."""
    variants = {"every term": ()} | {f"without {name}": (k,) for k, name in enumerate(LOSS_TERMS)}
    variants["no loss at all"] = tuple(range(len(LOSS_TERMS)))
    return variants


#: The Wilson loss terms as :func:`pstopt.simulate.losses.wilson_terms` orders them.
LOSS_TERMS = ("viscous", "Coulomb", "hydrodynamic", "laminar leakage", "compressibility")


def measure_loss_terms(batch, scenario) -> dict:
    """The kernel's time per solved point per core on the scenario with each Wilson loss term
    set to zero in turn, and with all of them: what each term costs (the closed form is the
    same code either way, so a term's cost is only what it changes in which candidates the
    pruning keeps; one thread's CPU time). [ns]"""
    from pstopt.simulate.kernel import distinct_steps
    from pstopt.simulate.quasistatic import design_arrays

    base = design_arrays(batch, scenario)
    points = len(distinct_steps(scenario.load)[0])
    out = {}
    for label, zero in loss_term_variants().items():
        arrays = dict(base, terms1=base["terms1"].copy(), terms2=base["terms2"].copy())
        for k in zero:
            arrays["terms1"][:, k] = 0.0
            arrays["terms2"][:, k] = 0.0
        out[label] = 1e9 * kernel_cpu_seconds(arrays, scenario) / (len(batch) * points)
    return out


def measure_control(designs: list, catalog, scenario) -> dict:
    """Cost of scoring under each engine-speed control strategy
    (:func:`pstopt.simulate.control.run_control`): seconds per design-step of the cycle, the
    compiled paper control alongside; compile times apart (each strategy run once first)."""
    from pstopt.simulate.batch import batch_from_designs
    from pstopt.simulate.control import ControlSettings, run_control, speed_grid

    batch = batch_from_designs(designs, catalog)
    steps = scenario.load.steps
    out = {
        "designs": len(designs),
        "steps": steps,
        "candidate_speeds": int(
            len(speed_grid(scenario.engine, ControlSettings.of(catalog).speed_step_rpm)) + 1
        ),
    }
    for control in ("paper", "best-speed", "dp"):
        backend = "numba"
        run_control(batch_from_designs(designs[:2], catalog), scenario, control, backend=backend)
        t0 = time.perf_counter()
        run = run_control(batch, scenario, control, backend=backend)
        seconds = time.perf_counter() - t0
        out[control] = {
            "seconds": round(seconds, 4),
            "ns_per_design_step": 1e9 * seconds / (len(designs) * steps),
            "fuel_kg_mean": float(run.results["fuel_kg"].mean()),
        }
    return out


def measure_dynamic(many: list, reference_seconds: float = 2.0) -> dict:
    """Wall time of the dynamic model: one design (paper-pst) and a batch of random PST designs
    over paper-120s at the default step, as real-time factors; the numpy reference on the first
    ``reference_seconds`` of the cycle. Compile (or cache load) time apart."""
    import numba

    from pstopt.catalog import load_catalog
    from pstopt.simulate.batch import batch_from_designs
    from pstopt.simulate.dynamic import DynamicScenario, run_dynamic

    catalog = load_catalog()
    vehicle, engine = catalog.vehicle("paper-10t"), catalog.engine("jd-4045-90kw")
    cycle = catalog.cycle("paper-120s")
    scenario = DynamicScenario.build(cycle, vehicle, engine, name="paper-120s")
    params = catalog.dynamic("default")
    one = [catalog.design("paper-pst")]
    batch_designs = len(many)

    def timed(designs, sc, backend="numba"):
        batch = batch_from_designs(designs, catalog)
        t0 = time.perf_counter()
        run = run_dynamic(batch, sc, params, backend=backend)
        return time.perf_counter() - t0, run.results

    compile_s, _ = timed(one, DynamicScenario.build(cycle.iloc[:3], vehicle, engine))
    one_s, one_r = timed(one, scenario)
    batch_s, batch_r = timed(many, scenario)
    short = cycle[cycle["time_s"] <= reference_seconds + 1e-9].reset_index(drop=True)
    ref_s, _ = timed(many, DynamicScenario.build(short, vehicle, engine), backend="numpy")
    duration = scenario.duration_s
    return {
        "cycle": "paper-120s",
        "cycle_seconds": duration,
        "dt_s": params.time_step_s,
        "steps": int(round(duration / params.time_step_s)),
        "compile_or_load_seconds": round(compile_s, 3),
        "one_design": {
            "design": "paper-pst",
            "seconds": round(one_s, 4),
            "tracking_rms_kmh": float(one_r["tracking_rms_kmh"].iloc[0]),
        },
        "realtime_factor": duration / one_s,
        "batch": {
            "designs": batch_designs,
            "seconds": round(batch_s, 4),
            "realtime_factor": duration / batch_s,
            "design_realtime_factor": batch_designs * duration / batch_s,
            "completed_share": float(batch_r["completed"].mean()),
        },
        "numpy_reference": {
            "designs": batch_designs,
            "simulated_seconds": reference_seconds,
            "seconds": round(ref_s, 4),
            "realtime_factor": reference_seconds / ref_s,
        },
        "threads": numba.get_num_threads(),
    }


def measure_study(study: str) -> dict:
    """The study's search (its own sampler, seed, trials, workers) into a fresh journal, and its
    exhaustive grid written by chunk (as ``pstopt study grid`` writes it), compared as
    ``studies.results.compare_to_grid`` does (per architecture and over all designs), with
    the search's PRUNED share and trials per architecture and the peak memory of each part."""
    import tempfile

    from pstopt.studies import search
    from pstopt.studies.grid import write_grid
    from pstopt.studies.space import Space
    from pstopt.studies.study import load_study

    spec = load_study(study)
    compile_s = warm_up(spec)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        summary = search.run_search(spec, f"{tmp}/study.journal")
        trials = search.trials_frame(spec, f"{tmp}/study.journal")
        search_s = time.perf_counter() - t0
        designs = search.designs_frame(spec, f"{tmp}/study.journal")
        search_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        t0 = time.perf_counter()
        _, counts, _ = write_grid(Space.build(spec), f"{tmp}/grid")
        grid_s = time.perf_counter() - t0
    writer_fronts = counts.pop("fronts")
    rows = counts.pop("rows_by_architecture")
    front_all = pd_concat(list(writer_fronts.values()))
    cols = spec.objective_columns
    pruned = ~trials["simulated"].astype(bool) if len(trials) else trials.get("simulated")
    n_designs = int(summary["designs"])
    out = {
        "study": spec.name,
        "sampler": spec.search.sampler,
        "inner": spec.search.inner,
        "inner_generations": spec.search.inner_generations,
        "trials": len(trials),
        "search_seconds": round(search_s, 2),
        "grid_seconds": round(grid_s, 2),
        "time_ratio": search_s / grid_s if grid_s > 0 else float("nan"),
        "compile_seconds": round(compile_s, 2),
        "designs": n_designs,
        "designs_per_s": round(n_designs / search_s, 1),
        "population_rows": len(designs),
        "trials_per_s": round(summary["evaluations_per_s"], 1),
        "pruned_share": float(pruned.mean()) if len(trials) else 0.0,
        "trials_per_architecture": trials["architecture"].value_counts().to_dict(),
        "grid_points": counts["points"],
        "grid_points_per_architecture": counts["points_per_architecture"],
        "peak_memory_mib": {
            "search": round(search_rss),
            "search_and_grid": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
        },
        "all": _compared(trials, front_all, cols, counts["evaluations"], n_designs),
    }
    for arch in spec.architectures:
        mine = trials[trials["architecture"] == arch]
        n_arch = (
            int(designs["study"].eq(f"{spec.name}:{arch}").sum()) if len(designs) else len(mine)
        )
        out[arch] = _compared(
            mine, writer_fronts.get(arch, front_all.iloc[:0]), cols, rows.get(arch, 0), n_arch
        )
        out[arch]["pruned_share"] = (
            float((~mine["simulated"].astype(bool)).mean()) if len(mine) else 0.0
        )
    out["machine"] = machine_record()
    return out


def _compared(trials, grid_front, cols, grid_evaluations: int, designs: int) -> dict:
    """:func:`results.compare_to_grid`, the evaluations counted as designs simulated (a
    two-level trial scores a whole population)."""
    from pstopt.studies import results

    out = results.compare_to_grid(trials, grid_front, cols, grid_evaluations=grid_evaluations)
    out["search_evaluations"] = designs
    out["evaluation_share"] = designs / max(grid_evaluations, 1)
    return out


def random_positions(space, arch: str, n: int, rng: np.random.Generator) -> dict:
    """``n`` random coordinates of ``arch`` in ``space`` (every choice and every position in
    [0, 1] uniform), as :func:`pstopt.sizing.decode.decode` takes them."""
    return {
        p.name: rng.integers(len(p.choices), size=n) if p.kind == "choice" else rng.random(n)
        for p in space.params(arch)
    }


def measure_decode(study: str, n: int = 2000, seed: int = 0, repeats: int = 3) -> dict:
    """Decoding speed per architecture of a study: ``n`` random positions (every choice and
    position uniform) decoded on a fresh :class:`~pstopt.studies.space.Space` ("cold": its
    shaft tables empty) and ``n`` others on the same space after them ("warm"); the best of
    ``repeats`` runs, in designs/s, on one process (the compiled kernels loaded before, and
    on ``NUMBA_NUM_THREADS`` threads: the decoder's are sequential). ``reference``: the numpy
    reference (``decode(..., backend="numpy")``), once, on ``n // 4`` designs."""
    from pstopt.catalog import load_catalog
    from pstopt.sizing.decode import decode
    from pstopt.studies.space import Space

    spec = load_study_spec(study)
    catalog = load_catalog(spec.catalog)
    scratch = Space.build(spec, catalog)
    out = {"study": spec.name, "designs": n, "repeats": repeats, "architectures": {}}
    for arch in spec.architectures:

        def coords(k, m=n, arch=arch):
            return random_positions(scratch, arch, m, np.random.default_rng([seed, k]))

        decode(scratch, arch, coords(0, 8))  # compiled (or cached) kernels
        cold, warm = [], []
        for rep in range(repeats):
            space = Space.build(spec, catalog)
            first, second = coords(1 + 2 * rep), coords(2 + 2 * rep)
            t0 = time.perf_counter()
            decode(space, arch, first)
            cold.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            decode(space, arch, second)
            warm.append(time.perf_counter() - t0)
        m, space = max(1, n // 4), Space.build(spec, catalog)
        t0 = time.perf_counter()
        decode(space, arch, coords(99, m), backend="numpy")
        ref = time.perf_counter() - t0
        out["architectures"][arch] = {
            "cold_designs_per_s": round(n / min(cold), 1),
            "warm_designs_per_s": round(n / min(warm), 1),
            "reference_designs_per_s": round(m / ref, 1),
        }
    return dict(out, machine=machine_record())


def warm_up(spec) -> float:
    """Compile the scoring kernel (a few designs of the study's first architecture) before
    anything is timed, so that neither the search nor the grid pays for it; returns the
    seconds it took (numba compiles once per process; the numpy path needs nothing)."""
    from pstopt.studies.scoring import evaluate
    from pstopt.sizing.decode import decode
    from pstopt.studies.space import Space

    t0 = time.perf_counter()
    space = Space.build(spec)
    arch = spec.architectures[-1]
    coords = {
        p.name: (np.zeros(2, int) if p.kind == "choice" else np.full(2, 0.5))
        for p in space.params(arch)
    }
    if space.poly is None:
        evaluate(space, decode(space, arch, coords), backend="numba")
    return time.perf_counter() - t0


def measure_budget(study: str, factor: int = 10) -> dict:
    """For a space whose grid is out of reach: the study's search against the same search
    with ``factor`` times its budget (a two-level study: ``factor`` times the designs per cell
    visit, i.e. generations; else ``factor`` times the trials), compared as the grid is
    (best gap, hypervolume ratio over the larger run's front), with both wall times."""
    import tempfile

    from pstopt.studies import search

    spec = load_study_spec(study)
    compile_s = warm_up(spec)
    big = scaled_budget(spec, factor)
    runs = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, sp in (("search", spec), ("reference", big)):
            url = f"{tmp}/{name}.journal"
            t0 = time.perf_counter()
            summary = search.run_search(sp, url)
            trials = search.trials_frame(sp, url)
            runs[name] = (time.perf_counter() - t0, summary, trials)
    (s_t, s_sum, s_trials), (r_t, r_sum, r_trials) = runs["search"], runs["reference"]
    cols = spec.objective_columns
    out = {
        "study": spec.name,
        "sampler": spec.search.sampler,
        "inner": spec.search.inner,
        "inner_generations": spec.search.inner_generations,
        "reference_inner_generations": big.search.inner_generations,
        "trials": len(s_trials),
        "reference_trials": len(r_trials),
        "factor": factor,
        "compile_seconds": round(compile_s, 2),
        "search_seconds": round(s_t, 2),
        "reference_seconds": round(r_t, 2),
        "designs": int(s_sum["designs"]),
        "reference_designs": int(r_sum["designs"]),
        "designs_per_s": round(s_sum["designs"] / s_t, 1),
        "reference_designs_per_s": round(r_sum["designs"] / r_t, 1),
        "all": _compared(s_trials, r_trials, cols, int(r_sum["designs"]), int(s_sum["designs"])),
    }
    # the same per family and per architecture (each against the larger run's best of it)
    for key in ("family", "architecture"):
        out[f"by_{key}"] = {
            name: _compared(
                s_trials[s_trials[key] == name],
                r_trials[r_trials[key] == name],
                cols,
                int((r_trials[key] == name).sum()),
                int((s_trials[key] == name).sum()),
            )
            for name in dict.fromkeys(r_trials[key])
            if (s_trials[key] == name).any()
        }
    return out


def scaled_budget(spec, factor: int):
    """The study with ``factor`` times its budget, as a study text (the workers read the text):
    a two-level study's generations so that each visit scores ``factor`` times the designs,
    else its trials."""
    import re

    from pstopt.studies.study import parse_study

    s, text = spec.search, spec.text
    if s.inner != "none":
        line = f"inner_generations = {factor * (s.inner_generations + 1) - 1}"
        if re.search(r"(?m)^inner_generations\s*=", text):
            text = re.sub(r"(?m)^inner_generations\s*=\s*\d+", line, text)
        else:
            text = re.sub(r"(?m)^\[search\]\s*$", "[search]\n" + line, text)
    elif re.search(r"(?m)^trials\s*=", text):
        text = re.sub(r"(?m)^trials\s*=\s*\d+", f"trials = {factor * s.trials}", text)
    else:
        text = re.sub(r"(?m)^\[search\]\s*$", f"[search]\ntrials = {factor * s.trials}", text)
    big = parse_study(text, str(spec.path), base=spec.path.parent, path=spec.path)
    assert (big.search.inner_generations, big.search.trials) != (s.inner_generations, s.trials)
    return big


def load_study_spec(study: str):
    from pstopt.studies.study import load_study

    return load_study(study)


def pd_concat(frames: list):
    import pandas as pd

    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
