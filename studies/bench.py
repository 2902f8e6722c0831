"""``pstopt bench``: speed of the quasi-static scoring engine, measured (never asserted in tests)."""

from __future__ import annotations

import json
import os
import platform
import resource
import sys
import time
from dataclasses import replace


def register(sub) -> None:
    p = sub.add_parser("bench", help="benchmark the simulation engine (design-steps per second)",
                       description="Times the quasi-static batch for random PST designs on paper-120s "
                                   "at 0.1 s (1200 intervals), compiled kernel on all cores, and the numpy "
                                   "reference on a smaller batch. Compile time is reported apart.")
    p.add_argument("--designs", type=int, default=10_000, help="designs in the timed batch (default 10000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random designs")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.set_defaults(handler=run)


def random_pst_designs(catalog, n: int, seed: int):
    """Random PST designs around the paper's (catalogue units, ratios spread about Table 7)."""
    import numpy as np

    rng = np.random.default_rng(seed)
    base = catalog.design("paper-pst")
    ids = np.array(catalog.units.index)
    u1, u2 = rng.choice(ids, n), rng.choice(ids, n)
    scale = rng.uniform(0.9, 1.1, (n, 2))
    i_o = rng.uniform(0.66, 1.2, n)
    i1, i2 = rng.uniform(1.2, 2.0, n), rng.uniform(0.8, 1.2, n)
    speed = rng.uniform(1900, 2300, n)
    return [replace(base, name=f"bench-{k}", unit1=str(u1[k]), unit2=str(u2[k]),
                    gearbox_ratios=(20.0 * scale[k, 0], 4.0 * scale[k, 1]), planetary_ratio=float(i_o[k]),
                    split_ratio_1=float(i1[k]), split_ratio_2=float(i2[k]), engine_speed_rpm=float(speed[k]))
            for k in range(n)]


def measure(n_designs: int = 10_000, seed: int = 0) -> dict:
    import numba

    from pstopt.catalog import load_catalog
    from pstopt.simulate.batch import batch_from_designs
    from pstopt.simulate.quasistatic import Scenario, simulate_batch

    catalog = load_catalog()
    vehicle = catalog.vehicle("paper-10t")
    scenario = Scenario.build(catalog.cycle("paper-120s"), vehicle, catalog.engine("jd-4045-90kw"))
    batch = batch_from_designs(random_pst_designs(catalog, n_designs, seed), catalog)
    steps = scenario.load.steps

    t0 = time.perf_counter()
    simulate_batch(batch_from_designs(random_pst_designs(catalog, 2, seed), catalog), scenario,
                   backend="numba")
    compile_s = time.perf_counter() - t0

    t0 = time.perf_counter()
    results = simulate_batch(batch, scenario, backend="numba")
    seconds = time.perf_counter() - t0

    n_ref = max(1, n_designs // 10)
    ref_batch = batch_from_designs(random_pst_designs(catalog, n_ref, seed), catalog)
    t0 = time.perf_counter()
    simulate_batch(ref_batch, scenario, backend="numpy")  # the reference, chunked
    ref_seconds = time.perf_counter() - t0

    return {
        "quasistatic": {
            "designs": n_designs,
            "steps": steps,
            "seconds": round(seconds, 4),
            "design_steps_per_s": n_designs * steps / seconds,
            "threads": numba.get_num_threads(),
            "compile_seconds": round(compile_s, 3),
            "feasible_share": float(results["feasible"].mean()),
        },
        "quasistatic_numpy_reference": {
            "designs": n_ref, "steps": steps, "seconds": round(ref_seconds, 4),
            "design_steps_per_s": n_ref * steps / ref_seconds,
        },
        "peak_memory_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                    "python": platform.python_version()},
    }


def run(args) -> int:
    figures = measure(args.designs, args.seed)
    if args.json:
        json.dump(figures, sys.stdout, indent=2)
        print()
        return 0
    q, r = figures["quasistatic"], figures["quasistatic_numpy_reference"]
    print(f"quasi-static kernel: {q['designs']} designs x {q['steps']} steps in {q['seconds']:.3f} s "
          f"= {q['design_steps_per_s']:.3g} design-steps/s on {q['threads']} threads "
          f"(compile {q['compile_seconds']:.1f} s, {100 * q['feasible_share']:.0f} % feasible)")
    print(f"numpy reference:     {r['designs']} designs x {r['steps']} steps in {r['seconds']:.3f} s "
          f"= {r['design_steps_per_s']:.3g} design-steps/s")
    print(f"peak memory: {figures['peak_memory_mib']:.0f} MiB; machine: {figures['machine']['cpus']} CPUs, "
          f"{figures['machine']['platform']}")
    return 0
