"""The one compiled point evaluator (simulate/point.py) on its own: design by design and step by
step against the numpy reference's operating points (quasistatic.evaluate_points), and the
kernel's column counts against the names the results read them by."""

import numpy as np
from numpy.testing import assert_allclose

from pstopt.catalog import load_catalog
from pstopt.simulate import kernel, point
from pstopt.simulate.batch import batch_from_designs
from pstopt.simulate.quasistatic import REASONS, SUMS, Scenario, design_arrays, evaluate_points

CAT = load_catalog()


def test_kernel_columns_are_the_results_names():
    assert kernel.N_SUMS == len(SUMS)
    assert point.N_LIMITS == len(REASONS)


def test_point_evaluator_equals_the_numpy_reference_at_every_step():
    """paper-hst and paper-pst on v-loading-27s (work hydraulics, braking, shifts): engine
    torque, fuel rate, dp, unit speeds, losses and the five limit flags at each step."""
    batch = batch_from_designs([CAT.design("paper-hst"), CAT.design("paper-pst")], CAT)
    scenario = Scenario.build(
        CAT.cycle("v-loading-27s"), CAT.vehicle("paper-10t"), CAT.engine("jd-4045-90kw")
    )
    arrays = design_arrays(batch, scenario)
    ref = evaluate_points(arrays, scenario, slice(0, 2))
    steps = np.arange(scenario.load.steps)
    args = point.kernel_arguments(arrays, scenario, steps)
    speeds = args[2][3]
    assert np.any(scenario.load.work_power_w > 0)
    for j in range(2):
        w = float(batch.engine_speed_radps[j])
        cell = point.ENGINE.speed_cell(speeds, w)
        t1, t2 = point.unit_terms(args[0][2], j), point.unit_terms(args[0][3], j)
        got = [
            point.evaluate_point(*args, j, k, w, float(arrays["max_torque"][j]), cell, t1, t2)
            for k in steps
        ]
        out = [g[0] for g in got]
        assert_allclose([g[1] for g in got], ref["engine_torque_nm"][j], rtol=1e-9, atol=1e-9)
        assert_allclose([g[5] for g in got], ref["fuel_rate_kgps"][j], rtol=1e-9, atol=1e-15)
        assert_allclose([o[0] for o in out], ref["dp_pa"][j], rtol=1e-9, atol=1e-3)
        assert_allclose([o[3] for o in out], ref["speed1_radps"][j], rtol=1e-9, atol=1e-9)
        assert_allclose(np.array([o[9:18] for o in out]), ref["losses_w"][j], rtol=1e-9, atol=1e-6)
        assert (np.array([g[6] for g in got]) == ref["flags"][j]).all()
