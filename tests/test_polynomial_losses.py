"""The paper's Eq. (19) polynomial loss model: fit, linearisation, and the iterative solver."""

import math
import shutil

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose

from pstopt.catalog import load_catalog
from pstopt.cli import main
from pstopt.domain import WILSON_KEYS
from pstopt.simulate import polynomial
from pstopt.simulate.batch import batch_from_designs
from pstopt.simulate.losses import wilson_losses
from pstopt.simulate.quasistatic import Scenario, simulate_batch

CAT = load_catalog()
MEASURED = CAT.root / "loss_models" / "measurements" / "s90-075-synthetic.csv"


def test_exponents_are_the_full_polynomial_of_degree_5():
    e = polynomial.exponents(5)
    assert len(e) == 56 and e.sum(1).max() == 5 and len({tuple(r) for r in e}) == 56


def test_local_form_is_exact_in_value_and_first_derivatives_at_the_point():
    # T = 2 + 3 w p^2 x + 0.5 x^2 p  (SI units, by hand)
    exps = polynomial.exponents(5)
    coef = np.zeros((len(exps), 2))
    for (i, j, k), c in (((0, 0, 0), 2.0), ((1, 2, 1), 3.0), ((0, 1, 2), 0.5)):
        coef[np.flatnonzero((exps == (i, j, k)).all(1))[0], 0] = c
    w, p, x = 1.3, 0.7, 0.4
    t0, tp, tx, txp, *_ = polynomial.local_coefficients(coef, 5, w, p, x)
    value = lambda p_, x_: 2 + 3 * w * p_**2 * x_ + 0.5 * x_**2 * p_  # noqa: E731
    assert_allclose(t0 + tp * p + tx * x + txp * x * p, value(p, x))
    h = 1e-6
    assert_allclose(tp + txp * x, (value(p + h, x) - value(p - h, x)) / (2 * h), rtol=1e-6)
    assert_allclose(tx + txp * p, (value(p, x + h) - value(p, x - h)) / (2 * h), rtol=1e-6)


def test_fit_recovers_the_model_that_made_the_data():
    """The synthetic test data come from the Wilson model (degree 3), so a degree-5 fit is exact."""
    measured = pd.read_csv(MEASURED)
    table = polynomial.fit(measured, 5)
    si = polynomial.si_coefficients(table, 5)
    lm = CAT.loss_model("pourmovahed-1992")
    c = np.array([lm.params[k] for k in WILSON_KEYS])
    d = 75e-6 / (2 * math.pi)
    rng = np.random.default_rng(0)
    n, dp, b = rng.uniform(300, 3900, 200), rng.uniform(25, 425, 200), rng.uniform(0.1, 1, 200)
    want_t, want_q = wilson_losses(d, c, n * math.pi / 30, dp * 1e5, b)
    got_t, got_q = polynomial.evaluate(si, 5, n * math.pi / 30, dp * 1e5, b)
    assert_allclose(got_t, want_t, rtol=2e-3, atol=2e-3)
    assert_allclose(got_q, want_q, rtol=2e-3, atol=2e-8)


def test_fit_rejects_bad_measurements_by_line_and_column(tmp_path, capsys):
    bad = pd.read_csv(MEASURED).head(80)
    bad["dp_bar"] = bad["dp_bar"].astype(object)
    bad.loc[4, "dp_bar"] = "high"
    path = tmp_path / "bad.csv"
    bad.to_csv(path, index=False)
    assert (
        main(
            [
                "catalog",
                "fit-loss",
                str(path),
                "--name",
                "x",
                "--displacement-cc",
                "75",
                "--out",
                str(tmp_path),
            ]
        )
        == 1
    )
    err = capsys.readouterr().err
    assert f"{path}:6: dp_bar: must be a number (found 'high')" in err


@pytest.fixture(scope="module")
def poly_catalog(tmp_path_factory):
    """A catalogue copy whose 75 cc unit uses the polynomial fitted to its own Wilson losses."""
    root = tmp_path_factory.mktemp("cat") / "catalog"
    shutil.copytree(CAT.root, root, ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    units = pd.read_csv(root / "units.csv")
    units.loc[units["id"] == "S90-075", "loss_model"] = "poly-s90-075-synthetic"
    units.to_csv(root / "units.csv", index=False)
    return load_catalog(root)


def test_iterative_solver_with_polynomial_matches_closed_form_wilson(poly_catalog):
    """paper-hst has two 75 cc units: with the fitted polynomial it must score as with Wilson."""
    scenario = Scenario.build(
        CAT.cycle("paper-120s"), CAT.vehicle("paper-10t"), CAT.engine("jd-4045-90kw")
    )
    designs = [CAT.design("paper-hst")]
    wilson = simulate_batch(batch_from_designs(designs, CAT), scenario).iloc[0]
    batch = batch_from_designs(designs, poly_catalog)
    assert batch.poly1 is not None
    poly = simulate_batch(batch, scenario).iloc[0]
    for key in (
        "engine_energy_kj",
        "efficiency",
        "loss_unit1_torque_kj",
        "loss_unit2_flow_kj",
        "max_dp_bar",
    ):
        assert_allclose(poly[key], wilson[key], rtol=2e-3)
    assert poly["reasons"] == wilson["reasons"]
    with pytest.raises(ValueError, match="polynomial"):
        simulate_batch(batch, scenario, backend="numba")


def test_catalog_check_names_a_bad_coefficient_table(tmp_path, capsys):
    root = tmp_path / "catalog"
    shutil.copytree(CAT.root, root, ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    table = root / "loss_models" / "poly-s90-075-synthetic.csv"
    text = table.read_text().splitlines()
    text[3] = "6,0,0,1.0,0.0"  # i + j + k = 6 > degree 5, on line 4
    table.write_text("\n".join(text) + "\n")
    before = table.read_bytes()
    assert main(["catalog", "check", str(root)]) == 1
    out = capsys.readouterr().out
    assert (
        "loss_models/poly-s90-075-synthetic.csv:4: i: i + j + k above the model's degree 5" in out
    )
    assert table.read_bytes() == before
