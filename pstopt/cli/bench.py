"""``pstopt bench``: the measurements of :mod:`pstopt.studies.bench`, formatted."""

from __future__ import annotations

import json
import sys


def register(sub) -> None:
    p = sub.add_parser(
        "bench",
        help="benchmark the simulation engine (design-steps per second)",
        description="Times the quasi-static batch for random PST designs that meet the sizing norms "
        "(drawn in the default study's space) on paper-120s "
        "at 0.1 s (1200 intervals), compiled kernel on all cores, and the numpy "
        "reference on a smaller batch. Compile time is reported apart.",
    )
    p.add_argument(
        "--designs", type=int, default=10_000, help="designs in the timed batch (default 10000)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the random designs")
    p.add_argument(
        "--json",
        action="store_true",
        help="print the figures as JSON (each section with the CPU model, thread count, "
        "numba version and date)",
    )
    p.add_argument(
        "--profile",
        action="store_true",
        help="instead: only where the evaluator's time goes, per mode, per candidate and "
        "per loss term with the pruning held fixed (one thread, CPU time)",
    )
    p.add_argument(
        "--profile-designs",
        type=int,
        default=256,
        help="designs in the profile's batch (default 256)",
    )
    p.add_argument(
        "--study",
        metavar="STUDY",
        help="instead: the search against the exhaustive grid on a study (file or bundled "
        "name, e.g. paper-wheel-loader): best energy gap, share of the grid's "
        "evaluations, hypervolume ratio, wall times (minutes, not seconds)",
    )
    p.add_argument(
        "--decode",
        metavar="STUDY",
        help="instead: decoding speed per architecture of a study (designs/s, one "
        "process; cold and warm shaft tables, and the numpy reference)",
    )
    p.add_argument(
        "--against",
        choices=["grid", "budget"],
        default="grid",
        help="with --study: compare with the exhaustive grid (default), or, for a space "
        "whose grid is out of reach, with the same search at ten times its budget",
    )
    p.set_defaults(handler=run)


def print_study(f: dict) -> None:
    how = (
        f"two-level ({f['sampler']} over the cells, inner DE of {f['inner_generations']} "
        "generations)"
        if f.get("inner", "none") != "none"
        else f"{f['sampler']}"
    )
    print(
        f"study {f['study']}: {how} search, {f['trials']} trials, {f['designs']} designs in "
        f"{f['search_seconds']:.1f} s ({f['designs_per_s']:.0f} designs/s, {f['trials_per_s']:.0f} trials/s; "
        + ", ".join(f"{a.upper()} {n}" for a, n in sorted(f["trials_per_architecture"].items()))
        + f"; {100 * f['pruned_share']:.2f} % PRUNED); grid {f['all']['grid_evaluations']} designs "
        f"simulated of {f['grid_points']} points in {f['grid_seconds']:.1f} s"
    )
    print(
        f"search / grid wall time: {f['search_seconds']:.1f} s / {f['grid_seconds']:.1f} s = "
        f"{f['time_ratio']:.3f} (scoring kernel compiled before both: {f['compile_seconds']:.1f} s)"
    )
    for key in [k for k in f.get("trials_per_architecture", {}) if k in f] + ["all"]:
        c = f[key]
        hv = (
            f", hypervolume {100 * c['hypervolume_ratio']:.2f} % of the grid's"
            if "hypervolume_ratio" in c
            else ""
        )
        print(
            f"  {key:>3}: best {c['objective']} {c['search_best']:.2f} vs grid {c['grid_best']:.2f} "
            f"({100 * c['best_gap']:+.3f} %) with {100 * c['evaluation_share']:.2f} % of the grid's "
            f"evaluations{hv}"
        )
    m = f["peak_memory_mib"]
    print(
        f"peak memory: {m['search']} MiB after the search, {m['search_and_grid']} MiB with the grid"
    )


def print_budget(f: dict) -> None:
    how = (
        f"two-level ({f['sampler']} over the cells, inner DE of {f['inner_generations']} "
        f"generations; the reference {f['reference_inner_generations']})"
        if f.get("inner", "none") != "none"
        else f"{f.get('sampler', '')}"
    )
    c = f["all"]
    hv = (
        f", hypervolume {100 * c['hypervolume_ratio']:.2f} % of its front"
        if "hypervolume_ratio" in c
        else ""
    )
    print(
        f"study {f['study']}: {how} search, {f.get('trials', '?')} trials, {f['designs']} designs "
        f"in {f['search_seconds']:.1f} s ({f['designs_per_s']:.0f} designs/s) against "
        f"{f['factor']}x the budget ({f.get('reference_trials', '?')} trials, "
        f"{f['reference_designs']} designs in {f['reference_seconds']:.1f} s): best "
        f"{c['objective']} {c['search_best']:.2f} vs {c['grid_best']:.2f} "
        f"({100 * c['best_gap']:+.3f} %){hv}"
    )
    for key, title in (("by_family", "per family"), ("by_architecture", "per architecture")):
        if f.get(key):
            print(f"{title}:")
        for name, c in f.get(key, {}).items():
            hv = (
                f", hypervolume {100 * c['hypervolume_ratio']:.2f} %"
                if "hypervolume_ratio" in c
                else ""
            )
            if c["grid_best"] != c["grid_best"]:  # NaN: nothing feasible
                print(f"  {name:>22}: no feasible design in either run")
                continue
            print(
                f"  {name:>22}: best {c['search_best']:.2f} vs {c['grid_best']:.2f} "
                f"({100 * c['best_gap']:+.3f} %){hv}"
            )


def print_profile(f: dict) -> None:
    """The profile's table: a row per piece, a column per cycle. [ns]"""
    modes = f["modes"]
    names = list(modes)
    print(
        f"where the evaluator's time goes, {f['unit']} ({f['clock']}, {f['designs']} designs; "
        "pruning held fixed: each piece timed on every point):"
    )
    short = [n.replace(" in gear", "").replace("braking", "brake")[:12] for n in names]
    print(f"  {'':80} " + " ".join(f"{n:>12}" for n in short))
    for row in next(iter(modes.values())):
        print(f"  {row[:80]:80} " + " ".join(f"{modes[n][row]:12.1f}" for n in names))
    print(
        "  (a piece is its prefix's time less the set-up's: on a shared machine a small one can "
        "come out negative; only the set-up, evaluate_point and the kernel are whole times)"
    )
    terms = f["six_candidates_by_loss_term"]
    print(
        "  six candidates' pass 1 (no pruning) on the bench's cycle, by loss term: "
        + "; ".join(f"{k} {v:.1f}" for k, v in terms.items())
    )
    lanes = f.get("vectorised_over_designs")
    if lanes:
        print(
            f"  with the designs innermost (blocks of {lanes['block']}, numba's SIMD; "
            "not the kernel's loop), per design and point:"
        )
        for v in (lanes["predicted_candidate"], lanes["six_candidates"]):
            print(
                f"    {v['label']}: {v['vectorised']:.1f} ns vectorised, "
                f"{v['one_design_at_a_time']:.1f} one design at a time ({v['speed_up']:.1f}x)"
            )


def run(args) -> int:
    from pstopt.studies.bench import measure, measure_study

    if args.decode:
        from pstopt.studies.bench import measure_decode

        f = measure_decode(args.decode, seed=args.seed)
        if args.json:
            json.dump(f, sys.stdout, indent=2)
            print()
            return 0
        print_decode(f)
        return 0
    if args.study and args.against == "budget":
        from pstopt.studies.bench import measure_budget

        f = measure_budget(args.study)
        if args.json:
            json.dump(f, sys.stdout, indent=2)
            print()
            return 0
        print_budget(f)
        return 0
    if args.study:
        figures = measure_study(args.study)
        if args.json:
            json.dump(figures, sys.stdout, indent=2)
            print()
        else:
            print_study(figures)
        return 0
    if args.profile:
        from pstopt.studies.bench import measure_profile_only

        f = measure_profile_only(args.profile_designs, args.seed)
        if args.json:
            json.dump(f, sys.stdout, indent=2)
            print()
        else:
            print_profile(f)
        return 0
    figures = measure(args.designs, args.seed, args.profile_designs)
    if args.json:
        json.dump(figures, sys.stdout, indent=2)
        print()
        return 0
    print_figures(figures)
    return 0


def print_decode(f: dict) -> None:
    """The decoders' speed per architecture (``--decode``). [designs/s]"""
    print(
        f"decoding {f['study']}: {f['designs']} random designs per architecture, best of "
        f"{f['repeats']}, designs/s (cold: a fresh space; warm: the next {f['designs']})"
    )
    for name, c in f["architectures"].items():
        print(
            f"  {name:>22}: cold {c['cold_designs_per_s']:9.0f}  warm "
            f"{c['warm_designs_per_s']:9.0f}  numpy reference "
            f"{c['reference_designs_per_s']:9.0f}"
        )


def print_figures(figures: dict) -> None:
    """The bench's figures (:func:`pstopt.studies.bench.measure`), a line or two each."""
    q, r = figures["quasistatic"], figures["quasistatic_numpy_reference"]
    print(
        f"quasi-static kernel: {q['designs']} designs x {q['steps']} steps in {q['seconds']:.3f} s "
        f"= {q['design_steps_per_s']:.3g} design-steps/s on {q['threads']} threads (wall); "
        f"{q['one_thread_design_steps_per_s']:.3g} on one thread (CPU time) "
        f"(compile {q['compile_seconds']:.1f} s, {100 * q['feasible_share']:.0f} % feasible)"
    )
    print(
        "entry point:         the same through simulate_designs from their designs table in "
        "{seconds:.3f} s = {design_steps_per_s:.3g} design-steps/s".format(**q["entry_point"])
    )
    print(
        f"numpy reference:     {r['designs']} designs x {r['steps']} steps in {r['seconds']:.3f} s "
        f"= {r['design_steps_per_s']:.3g} design-steps/s"
    )
    c = figures["control"]
    print(
        f"control strategies:  {c['designs']} designs x {c['steps']} steps, "
        f"{c['candidate_speeds']} candidate engine speeds: "
        + ", ".join(
            f"{k} {c[k]['ns_per_design_step']:.0f} ns" for k in ("paper", "best-speed", "dp")
        )
        + " per design-step (candidate speeds and the chosen schedule by the compiled kernels)"
    )
    m = {k: v for k, v in figures["modes"].items() if k != "machine"}
    print(
        "where the kernel's time goes, ns per solved point per core ("
        f"{next(iter(m.values()))['designs']} designs, one-mode cycles): "
        + "; ".join(f"{k} {v['ns_per_point_per_core']:.0f}" for k, v in m.items())
    )
    lt = {k: v for k, v in figures["loss_terms_ns_per_point_per_core"].items() if k != "machine"}
    print(
        "per loss term, ns per solved point per core on the cycle (each set to zero in turn): "
        + "; ".join(f"{k} {v:.0f}" for k, v in lt.items())
    )
    print_profile(figures["profile"])
    t = figures["target"]
    print(
        f"{t['design_steps_per_s']:.0e} design-steps/s on {t['threads']} threads would need "
        f"{t['ns_per_design_step_per_core']:.1f} ns per design-step per core "
        f"({t['ns_per_distinct_point_per_core']:.1f} ns per distinct point); measured "
        f"{t['measured_ns_per_design_step_one_thread']:.1f} ns on one thread: "
        f"{t['speed_up_needed_per_core']:.1f} times faster per core"
    )
    fs = figures["fastsim"]
    if fs is None:
        print("FASTSim: not installed (pip install pstopt[fastsim]): no ratio measured")
    else:
        print(
            f"FASTSim {fs['version']} ({fs['vehicle']} on {fs['cycle']}, {fs['steps']} steps): "
            f"{fs['steps_per_s']:.3g} steps/s on one thread; pstopt {fs['ratio_one_thread']:.0f} "
            f"times it on one thread, {fs['ratio_wall']:.0f} times on {q['threads']} threads"
        )
    d = figures["dynamic"]
    print(
        f"dynamic model:       one design x {d['cycle_seconds']:g} s at dt = {1e3 * d['dt_s']:g} ms in "
        f"{d['one_design']['seconds']:.3f} s = {d['realtime_factor']:.0f}x real time; "
        f"{d['batch']['designs']} designs in {d['batch']['seconds']:.2f} s = "
        f"{d['batch']['realtime_factor']:.0f}x real time ({d['batch']['design_realtime_factor']:.3g} "
        f"design-seconds/s; compile or cache load {d['compile_or_load_seconds']:.1f} s)"
    )
    print(
        f"dynamic numpy ref.:  {d['numpy_reference']['designs']} designs x "
        f"{d['numpy_reference']['simulated_seconds']:g} s in {d['numpy_reference']['seconds']:.2f} s = "
        f"{d['numpy_reference']['realtime_factor']:.2f}x real time"
    )
    mc = figures["machine"]
    print(
        f"peak memory: {figures['peak_memory_mib']:.0f} MiB; machine: {mc['cpu_model']}, {mc['cpus']} CPUs, "
        f"{mc['threads']} threads, numba {mc['numba']}, {mc['platform']}, {mc['date_utc']}"
    )
