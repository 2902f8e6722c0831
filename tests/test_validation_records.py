"""The dynamic verifier against the quasi-static scorer: the figures docs/validation.md shows,
recorded here and recomputed through the pipeline's one entry point
(:func:`pstopt.simulate.designs.simulate_designs`, as ``pstopt simulate`` runs it).

Three records, rendered into the Validation page by ``docs/hooks.py`` (``gen_dynamic_paper``,
``gen_dynamic_dp``, ``gen_dynamic_dp_ablation``; a record of the wrong shape fails the site's
build):

- ``PAPER_DYNAMIC``: the paper's designs on paper-120s at their own constant engine speed
  (``pstopt simulate --model dynamic``) against the quasi-static model (``pstopt simulate``):
  speed-tracking RMS, engine energy both ways, the energy balance's residual.
- ``DYNAMIC_DP``: the quasi-static dp schedule as the dynamic model's engine set speed
  (``pstopt simulate --model dynamic --control dp``), on the four shipped cycles and five
  designs: paper-hst, paper-pst and three GOOD designs of tests/test_dynamic_architectures.py.
  The page's hand-typed table of 2026-12-20 had a sixth row, front 1 of the default study
  (``make demo``); the study's designs have no catalogue or design-file form to run it from, so
  it is left out. Per row: the quasi-static fuel along the schedule with the engine's flywheel
  counted both ways (``fuel_kg_quasistatic``), dp's own figure (the quasi-static dp
  ``fuel_kg``, speeding up charged and slowing down credited nothing), the dynamic fuel (None
  where the run ended early), the engine speed's RMS against the schedule over the trace's
  interval means (up to its end where it ended early), and the reasons of infeasibility of the dynamic run and of the quasi-static
  run under dp.
- ``DP_ABLATION``: what each part of dp's torque reserve does (``catalog/data/control.toml``
  ``full_load_reserve``, ``reserve_droop``, ``work_lead_s``, one switched off in turn): dp's
  own fuel and where the dynamic model's run at that schedule stalls, on load-carry-90m only
  (``DP_ABLATION_CYCLES`` says why).

Tolerances. Both models are deterministic: the same inputs give the same figures to the last
bits on one machine; what may move them across machines is floating-point order (numba, BLAS),
orders below 1e-9. Fuels are recorded to 0.1 mg and held to rtol 1e-4 (0.03 g at 300 g, under the page's 0.1 g digit;
any change of the physics or of the control moves a fuel by more, e.g. the governor of
2026-12-20 moved paper-pst's dynamic energy by 0.08 %), the dynamic-over-quasi-static gap to
1e-4 absolute (the page prints it to 0.01 %), the speed RMS to 0.5 rpm (the page prints whole
rpm), the balance residual (the scheme's O(dt) mismatch, about 1e-5) to 2 % of itself, the
reasons exactly. A change that moves a figure must update the record, with why, in the same
commit (the page then shows the new figure).

Run time: one whole run of the paper's designs, five designs on each of four cycles (272 s of
cycles) and four variants of the reserve on load-carry-90m, dynamic at 1 ms and quasi-static
dp. Measured with numba's on-disk cache warm, under load (load average about 5.7): the first
two records 17.5 s of one-thread CPU (31 s wall); the whole file 31.5 s of CPU (59.5 s wall,
load average 4.7-5.4 on 2 cores), where DP_ABLATION on two cycles made it 42 s (89 s wall),
hence one cycle. A first run in a fresh environment adds the dynamic loop's compilation
(about 20 s of CPU).
"""

import copy

import numpy as np
import pytest
from numpy.testing import assert_allclose
from test_dynamic_architectures import GOOD

from pstopt.catalog import load_catalog
from pstopt.simulate.designs import simulate_designs

CAT = load_catalog()

#: (design, tracking RMS [km/h], dynamic engine energy [kJ], quasi-static [kJ], balance
#: residual [-]) on paper-120s at the design's own engine speed.
PAPER_DYNAMIC = (
    ("paper-hst", 0.2315, 4771.40, 4783.11, 5.968e-06),
    ("paper-pst", 0.1656, 4393.01, 4380.47, 1.067e-05),
)

#: The designs of DYNAMIC_DP: the paper's two and three GOOD ones (their parameters:
#: tests/test_dynamic_architectures.py).
DP_DESIGNS = ("paper-hst", "paper-pst", "good-oc-paper", "good-oc-carrier-out", "good-cpd")
DP_CYCLES = ("paper-120s", "v-loading-27s", "short-loading-40s", "load-carry-90m")

_TORQUE_24 = "engine torque above its full-load curve (first at t = 24.8 s)"
_TORQUE_9 = "engine torque above its full-load curve (first at t = 9.4 s)"
_RELIEF = "relief valve open for more than 1 s (first at t = 7.66 s)"

#: (cycle, design, quasi-static fuel along the dp schedule, flywheel both ways [g], dp's own
#: [g], dynamic [g] or None (ended early), engine speed RMS against the schedule [rpm],
#: reasons of the dynamic run, reasons of the quasi-static run under dp)
DYNAMIC_DP = (
    ("paper-120s", "paper-hst", 304.7528, 308.4995, 304.6667, 16.8, (), (_TORQUE_24,)),
    ("paper-120s", "paper-pst", 279.2923, 282.7643, 279.6797, 14.9, (), ()),
    ("paper-120s", "good-oc-paper", 267.0908, 271.6484, 266.7012, 19.0, (), ()),
    ("paper-120s", "good-oc-carrier-out", 262.1725, 266.3524, 261.5469, 20.1, (), ()),
    ("paper-120s", "good-cpd", 272.4302, 276.8069, 271.77, 22.0, (), ()),
    ("v-loading-27s", "paper-hst", 43.2216, 46.3015, 42.1674, 25.2, (), (_TORQUE_9,)),
    ("v-loading-27s", "paper-pst", 40.1783, 43.0580, 40.0017, 55.7, (), ()),
    ("v-loading-27s", "good-oc-paper", 40.4311, 43.7659, 39.6834, 116.1, (), (_TORQUE_9,)),
    ("v-loading-27s", "good-oc-carrier-out", 40.9440, 44.3712, 39.9057, 125.9, (), ()),
    ("v-loading-27s", "good-cpd", 40.3171, 43.7098, 39.8029, 121.6, (), ()),
    ("short-loading-40s", "paper-hst", 50.4603, 52.0924, None, 12.7, (_RELIEF,), ()),
    ("short-loading-40s", "paper-pst", 47.1568, 47.6793, 46.3858, 150.3, (), ()),
    ("short-loading-40s", "good-oc-paper", 49.8663, 50.9995, 48.3956, 197.5, (), ()),
    ("short-loading-40s", "good-oc-carrier-out", 51.2733, 51.7422, 49.3169, 227.6, (), ()),
    ("short-loading-40s", "good-cpd", 48.0900, 49.2300, 46.5814, 187.0, (), ()),
    ("load-carry-90m", "paper-hst", 81.8734, 83.9051, 81.6692, 135.8, (), ()),
    ("load-carry-90m", "paper-pst", 78.5456, 80.1964, 79.227, 150.9, (), ()),
    ("load-carry-90m", "good-oc-paper", 81.1059, 84.5289, 80.299, 152.3, (), ()),
    ("load-carry-90m", "good-oc-carrier-out", 81.8735, 85.7691, 80.729, 131.6, (), ()),
    ("load-carry-90m", "good-cpd", 81.6960, 84.4761, 80.5087, 143.7, (), ()),
)

#: What the page says of the table, held here: every dynamic run that completes burns within
#: DP_AGREEMENT of its quasi-static fuel along the same schedule, except the rows of
#: DP_BEYOND_AGREEMENT (the dynamic model storing braking energy in the flywheel, the page
#: says), which stay within DP_AGREEMENT_BEYOND and burn less, not more.
DP_AGREEMENT = 0.03
DP_BEYOND_AGREEMENT = (
    ("short-loading-40s", "good-oc-carrier-out"),
    ("short-loading-40s", "good-cpd"),
)
DP_AGREEMENT_BEYOND = 0.04

#: What dp's torque reserve does (``catalog/data/control.toml``; each part switched off in turn,
#: the catalogue's settings otherwise): dp planned with (a name the page shows) -> the change.
DP_VARIANTS = {
    "no reserve": {"full_load_reserve": 0.0},
    "10 % instead of 15 %": {"full_load_reserve": 0.10},
    "no drooped curve": {"reserve_droop": 0.0},
    "no work lead": {"work_lead_s": 0.0},
}
#: The cycle of DP_ABLATION: every kind of stall of 2026-12-20's hand-made table (all four
#: cycles) happens on it (the pile at 3.2-3.6 s, the 21 s shift, the 26 kW lift at 41 s; on
#: v-loading-27s the same pile at the same instants); the other cycles are left out to keep
#: this file's run time short (each cycle costs about 5 s of CPU a variant).
DP_ABLATION_CYCLES = ("load-carry-90m",)


def _stall(t_s: float) -> str:
    return f"engine stalled (speed more than 5 % below its low idle) (first at t = {t_s:.2f} s)"


#: (dp planned with, cycle, design, dp's own fuel [g], reasons of the dynamic run at its
#: schedule); the quasi-static run's reasons are those of DYNAMIC_DP (the reserve changes no
#: design's feasibility).
DP_ABLATION = (
    (
        "no reserve",
        "load-carry-90m",
        "paper-hst",
        82.4002,
        (_stall(21.15), "Unit 2 over its max_speed_rpm (first at t = 19.64 s)"),
    ),
    ("no reserve", "load-carry-90m", "paper-pst", 79.4295, (_stall(3.55),)),
    ("no reserve", "load-carry-90m", "good-oc-paper", 83.7957, (_stall(3.17),)),
    ("no reserve", "load-carry-90m", "good-oc-carrier-out", 84.4711, (_stall(3.63),)),
    ("no reserve", "load-carry-90m", "good-cpd", 83.3069, (_stall(3.62),)),
    ("10 % instead of 15 %", "load-carry-90m", "paper-hst", 83.5644, ()),
    ("10 % instead of 15 %", "load-carry-90m", "paper-pst", 79.9222, (_stall(21.18),)),
    ("10 % instead of 15 %", "load-carry-90m", "good-oc-paper", 84.4736, (_stall(3.36),)),
    ("10 % instead of 15 %", "load-carry-90m", "good-oc-carrier-out", 85.3652, ()),
    ("10 % instead of 15 %", "load-carry-90m", "good-cpd", 84.0518, (_stall(21.16),)),
    ("no drooped curve", "load-carry-90m", "paper-hst", 83.5715, ()),
    ("no drooped curve", "load-carry-90m", "paper-pst", 80.0373, (_stall(21.18),)),
    ("no drooped curve", "load-carry-90m", "good-oc-paper", 84.3026, (_stall(3.36),)),
    ("no drooped curve", "load-carry-90m", "good-oc-carrier-out", 85.2455, ()),
    ("no drooped curve", "load-carry-90m", "good-cpd", 84.1565, (_stall(21.16),)),
    ("no work lead", "load-carry-90m", "paper-hst", 83.6786, (_stall(41.02),)),
    ("no work lead", "load-carry-90m", "paper-pst", 79.9748, (_stall(41.02),)),
    ("no work lead", "load-carry-90m", "good-oc-paper", 84.3514, (_stall(41.03),)),
    ("no work lead", "load-carry-90m", "good-oc-carrier-out", 85.5887, (_stall(41.03),)),
    ("no work lead", "load-carry-90m", "good-cpd", 84.2925, (_stall(41.03),)),
)

FUEL_RTOL = 1e-4
GAP_ATOL = 1e-4
RMS_ATOL_RPM = 0.5
RESIDUAL_RTOL = 0.02


def _designs():
    good = {d.name: d for d in GOOD}
    return [CAT.design(n) if n.startswith("paper-") else good[n] for n in DP_DESIGNS]


@pytest.fixture(scope="module")
def paper_runs():
    designs = [CAT.design(n) for n, *_ in PAPER_DYNAMIC]
    dynamic, _ = simulate_designs(designs, CAT, "paper-120s", model="dynamic")
    quasi, _ = simulate_designs(designs, CAT, "paper-120s")
    return dynamic.set_index("name"), quasi.set_index("name")


@pytest.fixture(scope="module", params=DP_CYCLES)
def dp_runs(request):
    """One cycle: the dynamic model at the dp schedule (with its traces) and the quasi-static
    dp run, the five designs in one call each, as ``pstopt simulate`` makes them."""
    cycle = request.param
    designs = _designs()
    dynamic, traces = simulate_designs(
        designs, CAT, cycle, model="dynamic", control="dp", traces=True
    )
    quasi, _ = simulate_designs(designs, CAT, cycle, control="dp")
    return cycle, dynamic.set_index("name"), traces, quasi.set_index("name")


def test_the_records_have_their_shape():
    assert [r[0] for r in PAPER_DYNAMIC] == ["paper-hst", "paper-pst"]
    assert [(r[0], r[1]) for r in DYNAMIC_DP] == [(c, d) for c in DP_CYCLES for d in DP_DESIGNS]
    assert set(DP_DESIGNS) - {"paper-hst", "paper-pst"} <= {d.name for d in GOOD}


def test_the_paper_designs_dynamic_figures_stay_as_recorded(paper_runs):
    dynamic, quasi = paper_runs
    for name, rms, energy, quasi_energy, residual in PAPER_DYNAMIC:
        row = dynamic.loc[name]
        assert row["completed"] and row["feasible"], name
        assert_allclose(row["tracking_rms_kmh"], rms, atol=5e-5, err_msg=name)
        assert_allclose(row["engine_energy_kj"], energy, rtol=FUEL_RTOL, err_msg=name)
        assert_allclose(
            quasi.loc[name, "engine_energy_kj"], quasi_energy, rtol=FUEL_RTOL, err_msg=name
        )
        assert_allclose(row["balance_residual"], residual, rtol=RESIDUAL_RTOL, err_msg=name)


def test_the_dp_table_stays_as_recorded(dp_runs):
    cycle, dynamic, traces, quasi = dp_runs
    for c, name, flywheel, own, fuel, rms, dyn_reasons, qs_reasons in DYNAMIC_DP:
        if c != cycle:
            continue
        row = dynamic.loc[name]
        assert row["control"] == "dp"
        assert_allclose(row["fuel_kg_quasistatic"] * 1e3, flywheel, rtol=FUEL_RTOL, err_msg=name)
        assert_allclose(quasi.loc[name, "fuel_kg_flywheel"] * 1e3, flywheel, rtol=FUEL_RTOL)
        assert_allclose(quasi.loc[name, "fuel_kg"] * 1e3, own, rtol=FUEL_RTOL, err_msg=name)
        assert bool(row["completed"]) == (fuel is not None), name
        if fuel is not None:
            assert_allclose(row["fuel_kg"] * 1e3, fuel, rtol=FUEL_RTOL, err_msg=name)
            assert_allclose(row["fuel_vs_quasistatic"], fuel / flywheel - 1, atol=GAP_ATOL)
        else:
            assert np.isnan(row["fuel_vs_quasistatic"])
        trace = traces[name]
        error = trace["engine_speed_rpm"].to_numpy() - trace["engine_speed_set_rpm"].to_numpy()
        assert_allclose(np.sqrt(np.nanmean(error**2)), rms, atol=RMS_ATOL_RPM, err_msg=name)
        assert tuple(row["reasons"]) == dyn_reasons, name
        assert tuple(quasi.loc[name, "reasons"]) == qs_reasons, name
        assert bool(quasi.loc[name, "feasible"]) == (not qs_reasons)


def test_what_the_page_says_of_the_dp_table():
    """The bounds the page states, on the recorded figures (the test above holds those to the
    models): agreement within DP_AGREEMENT, the named exceptions within DP_AGREEMENT_BEYOND
    and below the plan; dp's own figure is conservative (above the flywheel-both-ways one)."""
    for cycle, name, flywheel, own, fuel, *_ in DYNAMIC_DP:
        assert own > flywheel, (cycle, name)
        if fuel is None:
            continue
        gap = fuel / flywheel - 1
        if (cycle, name) in DP_BEYOND_AGREEMENT:
            assert -DP_AGREEMENT_BEYOND < gap < -DP_AGREEMENT, (cycle, name, gap)
        else:
            assert abs(gap) < DP_AGREEMENT, (cycle, name, gap)


@pytest.fixture(scope="module", params=list(DP_VARIANTS))
def ablation_runs(request):
    """One part of dp's reserve switched off: the quasi-static dp plan and the dynamic model at
    its schedule on DP_ABLATION_CYCLES (the catalogue's control settings changed, nothing else)."""
    catalog = copy.copy(CAT)
    catalog.control_settings = dict(CAT.control_settings) | DP_VARIANTS[request.param]
    runs = {}
    for cycle in DP_ABLATION_CYCLES:
        quasi, _ = simulate_designs(_designs(), catalog, cycle, control="dp")
        dynamic, _ = simulate_designs(_designs(), catalog, cycle, model="dynamic", control="dp")
        runs[cycle] = quasi.set_index("name"), dynamic.set_index("name")
    return request.param, runs


def test_the_ablation_record_has_its_shape():
    assert [(v, c, d) for v, c, d, *_ in DP_ABLATION] == [
        (v, c, d) for v in DP_VARIANTS for c in DP_ABLATION_CYCLES for d in DP_DESIGNS
    ]


def test_what_each_part_of_the_reserve_does_stays_as_recorded(ablation_runs):
    """The plan's fuel and the dynamic run's reasons (the stalls, where and when) with one part
    of the reserve off; the quasi-static feasibility as with the whole reserve."""
    variant, runs = ablation_runs
    default = {(c, d): qs for c, d, *_, qs in DYNAMIC_DP}
    for v, cycle, name, fuel, reasons in DP_ABLATION:
        if v != variant:
            continue
        quasi, dynamic = runs[cycle]
        assert_allclose(
            quasi.loc[name, "fuel_kg"] * 1e3,
            fuel,
            rtol=FUEL_RTOL,
            err_msg=f"{variant} {cycle} {name}",
        )
        assert tuple(quasi.loc[name, "reasons"]) == default[cycle, name], (variant, cycle, name)
        assert tuple(dynamic.loc[name, "reasons"]) == reasons, (variant, cycle, name)
        assert bool(dynamic.loc[name, "completed"]) == (not any("stalled" in r for r in reasons))
    # with the whole reserve nothing stalls (DYNAMIC_DP): each part is needed somewhere
    assert any(r for v, *_, r in DP_ABLATION if v == variant)
