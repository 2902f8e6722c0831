"""``pstopt catalog``: list every kind, plot-unit through the unit's own loss model (the Eq. (19)
polynomial included) without touching matplotlib's backend, fit-loss writes a usable model."""

import json
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose

from pstopt.catalog import load_catalog
from pstopt.cli import main
from pstopt.cli.catalog import LIST_KINDS
from pstopt.reports.unit_map import FRACTIONS, efficiency_grid

CAT = load_catalog()
POLY = "poly-s90-075-synthetic"


def use_loss_model(root, unit, model):
    units = pd.read_csv(root / "units.csv")
    units.loc[units["id"] == unit, "loss_model"] = model
    units.to_csv(root / "units.csv", index=False)


@pytest.mark.parametrize("kind", list(LIST_KINDS))
def test_list_every_kind_as_table_and_json(kind, capsys):
    assert main(["catalog", "list", kind, "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == len(CAT.names(kind)) > 0
    fields = {name for name, _ in LIST_KINDS[kind].columns}
    assert fields <= set(rows[0]), fields - set(rows[0])
    assert main(["catalog", "list", kind]) == 0
    out = capsys.readouterr().out
    assert all(str(name) in out for name in CAT.names(kind))


def test_list_without_a_kind_names_everything(capsys):
    assert main(["catalog", "list", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {kind: CAT.names(kind) for kind in LIST_KINDS}


def test_plot_unit_on_the_polynomial_loss_model(catalog_copy, tmp_path, capsys):
    """The synthetic polynomial is a fit to the Wilson model's losses of the 75 cc unit: its map
    must match the Wilson map (and not be the lossless map of its zero Wilson part)."""
    use_loss_model(catalog_copy, "S90-075", POLY)
    poly_cat = load_catalog(catalog_copy)
    out = tmp_path / "poly.png"
    assert (
        main(["catalog", "plot-unit", "S90-075", "--catalog", str(catalog_copy), "--out", str(out)])
        == 0
    )
    assert out.stat().st_size > 10_000 and f"wrote {out}" in capsys.readouterr().out
    for pump in (True, False):
        _, _, poly = efficiency_grid(poly_cat, "S90-075", pump=pump, max_dp_bar=380.0)
        _, _, wilson = efficiency_grid(CAT, "S90-075", pump=pump, max_dp_bar=380.0)
        assert set(poly) == set(FRACTIONS)
        for x in FRACTIONS:
            assert_allclose(poly[x], wilson[x], atol=5e-3)
            assert np.nanmax(poly[x]) < 0.97


def test_plot_unit_leaves_the_backend_alone(tmp_path):
    """No ``matplotlib.use`` at import and no pyplot state: a user's backend stays as it was."""
    code = (
        "import sys, matplotlib\n"
        "from pstopt.catalog import load_catalog\n"
        "from pstopt.reports.unit_map import plot_unit_map\n"
        f"plot_unit_map(load_catalog(), 'S90-042', {str(tmp_path / 'm.png')!r})\n"
        "assert matplotlib.rcParams['backend'] == 'svg', matplotlib.rcParams['backend']\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
    )
    run = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={**os.environ, "MPLBACKEND": "svg"},
    )
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "m.png").read_bytes()[:4] == b"\x89PNG"


def test_fit_loss_writes_a_model_the_catalogue_loads(catalog_copy, capsys):
    measured = catalog_copy / "loss_models" / "measurements" / "s90-075-synthetic.csv"
    folder = catalog_copy / "loss_models"
    assert (
        main(
            [
                "catalog",
                "fit-loss",
                str(measured),
                "--name",
                "refit",
                "--displacement-cc",
                "75",
                "--out",
                str(folder),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert out.startswith("fitted 56 terms to ") and "refit.toml" in out
    use_loss_model(catalog_copy, "S90-075", "refit")
    cat = load_catalog(catalog_copy)
    spec = cat.loss_model("refit")
    assert spec.form == "polynomial" and spec.params["reference_displacement_cc"] == 75
    _, _, refit = efficiency_grid(cat, "S90-075")
    _, _, wilson = efficiency_grid(CAT, "S90-075")
    assert_allclose(refit[1.0], wilson[1.0], atol=5e-3)


def test_plot_unit_unknown_id_is_one_line(capsys):
    assert main(["catalog", "plot-unit", "S90-999", "--out", "never.png"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "S90-999" in err[0] and "known ids" in err[0]


MEASURED = load_catalog().root / "loss_models" / "measurements" / "s90-075-synthetic.csv"


@pytest.mark.parametrize(
    "edit, args, says",
    [
        (
            ("300.0,75.0,0.25,", "inf,75.0,0.25,"),
            (),
            "m.csv:11: speed_rpm: must be a number (found 'inf')",
        ),
        (("300.0,75.0,0.25,", "300.0,75.0,1.25,"), (), "m.csv:11: beta: "),
        (("300.0,75.0,0.25,", "300.0,75.0,"), (), "m.csv:11: "),
        (("torque_loss_nm,", "torque_nm,"), (), "torque_loss_nm: "),
        (None, ("--degree", "0"), "--degree: must be a whole number >= 1"),
        (None, ("--displacement-cc", "-75"), "--displacement-cc: must be a number > 0"),
        (None, ("--displacement-cc", "nan"), "--displacement-cc: must be a number > 0"),
        (None, ("--name", 'a"b'), "--name: must be a plain name"),
        (None, ("--name", "../up"), "--name: must be a plain name"),
    ],
)
def test_fit_loss_bad_input_is_one_line_and_nothing_written(edit, args, says, tmp_path, capsys):
    """The measurement file goes through the catalogue's validation (file:line: column); the
    arguments are checked; nothing is written for bad input (comment lines keep line numbers)."""
    text = "# measured on a test rig\n" + MEASURED.read_text()
    if edit:
        assert edit[0] in text
        text = text.replace(edit[0], edit[1], 1)
    (tmp_path / "m.csv").write_text(text)
    options = {"--name": "fitted", "--displacement-cc": "75", **dict(zip(args[::2], args[1::2]))}
    out = tmp_path / "out"
    argv = ["catalog", "fit-loss", str(tmp_path / "m.csv"), "--out", str(out)]
    for key, value in options.items():
        argv += [key, value] if key != "--degree" else []
    if "--degree" in options:
        argv += ["--degree", options["--degree"]]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert says in err and "Traceback" not in err, err
    assert not out.exists() or not list(out.iterdir())


def test_plot_engine_checks_its_output_before_any_work(tmp_path, capsys):
    assert main(["catalog", "plot-engine", "jd-4045-90kw", "--out", str(tmp_path / "e.txt")]) == 1
    assert "--out: must end in" in capsys.readouterr().err
    out = tmp_path / "new" / "e.png"
    assert main(["catalog", "plot-engine", "jd-4045-90kw", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_catalog_help_names_every_subcommand(capsys):
    # the description names each subcommand the parser has, the newest (import-cycle) included
    import argparse

    from pstopt.cli import build_parser

    top = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    catalog = top.choices["catalog"]
    sub = next(a for a in catalog._actions if isinstance(a, argparse._SubParsersAction))
    assert "import-cycle" in sub.choices and len(sub.choices) >= 6
    for name in sub.choices:
        assert f"({name})" in catalog.description, name
    with pytest.raises(SystemExit):
        main(["catalog", "--help"])
    shown = " ".join(capsys.readouterr().out.split())
    assert "turn a measured log into a cycle file (import-cycle)" in shown
