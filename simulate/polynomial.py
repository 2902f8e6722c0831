"""The paper's Eq. (19) loss model: polynomials in speed, dp and displacement, fitted to tests.

    T_s = sum a_ijk n^i dp^j x^k,   Q_s = sum b_ijk n^i dp^j x^k,   i + j + k <= degree

read as a full polynomial of total degree <= 5 (the printed index form ``beta^(5-i-j)`` is
ill-posed for i + j > 5). In the files: n [rpm], dp [bar], x = |beta| [-], T_s [N m],
Q_s [L/min]; coefficients are fitted for one displacement and scaled in proportion to
displacement for other sizes (an assumption stated in each file). Inside, coefficients are
converted to SI (omega [rad/s], dp [Pa], [N m], [m^3/s]).

The quasi-static solver needs the losses in the local bilinear form of
:func:`pstopt.simulate.pointsolve.make_point_solver`; :func:`local_coefficients` gives it by a
first-order expansion about the current point, and the solver iterates to a fixed point.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.linalg

from pstopt.errors import InputError, Problem
from pstopt.units import BAR_TO_PA, RPM_TO_RADPS

LPM_TO_M3PS = 1.0e-3 / 60.0
COLUMNS = ("i", "j", "k", "torque_loss", "flow_loss")  # the coefficient CSV (catalog validates it)
MEASUREMENT_COLUMNS = ("speed_rpm", "dp_bar", "beta", "torque_loss_nm", "flow_loss_lpm")


def exponents(degree: int) -> np.ndarray:
    """All (i, j, k) with i + j + k <= degree, shape (K, 3), in a fixed order."""
    return np.array([e for e in product(range(degree + 1), repeat=3) if sum(e) <= degree], int)


def si_coefficients(
    table: pd.DataFrame, degree: int, *, displacement_ratio: float = 1.0
) -> np.ndarray:
    """Coefficients in SI aligned with :func:`exponents`, shape (K, 2): torque [N m], flow [m^3/s]."""
    exps = exponents(degree)
    index = {tuple(e): n for n, e in enumerate(exps)}
    out = np.zeros((len(exps), 2))
    for (i, j, k), tq, fl in zip(
        table[["i", "j", "k"]].to_numpy(int), table["torque_loss"], table["flow_loss"]
    ):
        scale = displacement_ratio / (RPM_TO_RADPS**i * BAR_TO_PA**j)
        out[index[(i, j, k)]] += (tq * scale, fl * scale * LPM_TO_M3PS)
    return out


def _powers(v, degree):
    out = [np.ones_like(v)]
    for _ in range(degree):
        out.append(out[-1] * v)
    return out


def evaluate(coefficients, degree, speed_radps, dp_pa, fraction):
    """Torque loss [N m] and flow loss [m^3/s]; ``coefficients`` (..., K, 2) from :func:`si_coefficients`."""
    w, p, x = (np.abs(np.asarray(v, float)) for v in (speed_radps, dp_pa, fraction))
    return _expand(np.asarray(coefficients), degree, w, p, x)[0]


def _expand(coefficients, degree, w, p, x):
    """Value, d/dp, d/dx and d2/dxdp of both losses at (w, p, x)."""
    pw, pp, px = _powers(w, degree), _powers(p, degree), _powers(x, degree)
    shape = np.broadcast(w, p, x).shape
    val = [np.zeros(shape), np.zeros(shape)]
    dp_, dx_, dxp = ([np.zeros(shape), np.zeros(shape)] for _ in range(3))
    for n, (i, j, k) in enumerate(exponents(degree)):  # a few dozen terms, each on whole arrays
        for q in (0, 1):
            c = coefficients[..., n, q]
            if not np.any(c):
                continue
            base = c * pw[i]
            val[q] = val[q] + base * pp[j] * px[k]
            if j:
                dp_[q] = dp_[q] + base * j * pp[j - 1] * px[k]
            if k:
                dx_[q] = dx_[q] + base * k * pp[j] * px[k - 1]
            if j and k:
                dxp[q] = dxp[q] + base * j * k * pp[j - 1] * px[k - 1]
    return (val[0], val[1]), (dp_[0], dp_[1]), (dx_[0], dx_[1]), (dxp[0], dxp[1])


def local_coefficients(coefficients, degree, speed_radps, dp_pa, fraction):
    """Bilinear form ``(t0, tp, tx, txp, q0, qp, qx, qxp)`` of the losses about (dp, x).

    f(p, x) ~ f* + f_p (p - p*) + f_x (x - x*) + f_xp (x - x*)(p - p*), regrouped in powers of
    p and x, so that it is exact at (p*, x*) and in its first derivatives there.
    """
    w = np.abs(speed_radps)
    p = np.maximum(np.asarray(dp_pa, float), 0.0)
    x = np.abs(fraction)
    (tv, qv), (tp, qp), (tx, qx), (txp, qxp) = _expand(np.asarray(coefficients), degree, w, p, x)
    out = []
    for f, fp, fx, fxp in ((tv, tp, tx, txp), (qv, qp, qx, qxp)):
        out += [f - fp * p - fx * x + fxp * x * p, fp - fxp * x, fx - fxp * p, fxp]
    return tuple(out)


def fit(
    measurements: pd.DataFrame, degree: int = 5, *, where: str = "measurements"
) -> pd.DataFrame:
    """Least-squares fit of Eq. (19) to measured losses (columns :data:`MEASUREMENT_COLUMNS`).

    Variables are scaled to [0, 1] for conditioning and the coefficients scaled back. Returns a
    coefficient table with columns :data:`COLUMNS` in file units (rpm, bar, [-] -> N m, L/min).
    The measurements are finite numbers (:func:`fit_file` reads them through the catalogue's
    validation, :class:`pstopt.catalog.schemas.MeasuredLossTable`).
    """
    data = {c: measurements[c].to_numpy(float) for c in MEASUREMENT_COLUMNS}
    exps = exponents(degree)
    if len(measurements) < len(exps):
        raise InputError(
            Problem(
                where,
                None,
                None,
                f"{len(exps)} terms need at least that many measurements",
                len(measurements),
            )
        )
    n, p, x = (np.abs(data[c]) for c in MEASUREMENT_COLUMNS[:3])
    scales = np.array([max(n.max(), 1e-9), max(p.max(), 1e-9), max(x.max(), 1e-9)])
    basis = np.column_stack(
        [(n / scales[0]) ** i * (p / scales[1]) ** j * (x / scales[2]) ** k for i, j, k in exps]
    )
    targets = np.column_stack([data["torque_loss_nm"], data["flow_loss_lpm"]])
    solution, *_ = scipy.linalg.lstsq(basis, targets)
    unscale = 1.0 / np.prod(scales[None, :] ** exps, axis=1)
    coef = solution * unscale[:, None]
    return pd.DataFrame(
        {
            "i": exps[:, 0],
            "j": exps[:, 1],
            "k": exps[:, 2],
            "torque_loss": coef[:, 0],
            "flow_loss": coef[:, 1],
        }
    )


@dataclass(frozen=True)
class FittedModel:
    """An Eq. (19) fit to a measurement file and how well it reproduces the measurements."""

    table: pd.DataFrame  # coefficients, columns :data:`COLUMNS`, file units
    degree: int
    source: Path  # the measurement file
    points: int  # measurements fitted
    rms_torque_nm: float  # rms residual of T_s [N m]
    rms_flow_lpm: float  # rms residual of Q_s [L/min]


def fit_file(path: str | Path, degree: int = 5) -> FittedModel:
    """Read a measurement CSV (columns :data:`MEASUREMENT_COLUMNS`) and fit Eq. (19) to it.

    Raises :class:`InputError` for an unreadable file or bad values (by line and column).
    """
    from pstopt.catalog.schemas import MeasuredLossTable
    from pstopt.catalog.validate import read_table

    source = Path(path)
    if isinstance(degree, bool) or not isinstance(degree, int) or degree < 1:
        raise InputError(Problem("--degree", None, None, "must be a whole number >= 1", degree))
    measured, problems = read_table(source, MeasuredLossTable)
    if problems:
        raise InputError(problems)
    measured = measured.reset_index(drop=True)
    table = fit(measured, degree, where=str(source))
    w, p = measured["speed_rpm"].abs() * RPM_TO_RADPS, measured["dp_bar"].abs() * BAR_TO_PA
    torque, flow = evaluate(si_coefficients(table, degree), degree, w, p, measured["beta"])
    rms_t = float(((torque - measured["torque_loss_nm"]) ** 2).mean() ** 0.5)
    rms_q = float(((flow / LPM_TO_M3PS - measured["flow_loss_lpm"]) ** 2).mean() ** 0.5)
    return FittedModel(table, degree, source, len(measured), rms_t, rms_q)


def write_fitted(
    fitted: FittedModel, folder: str | Path, name: str, displacement_cc: float
) -> Path:
    """Write ``NAME.toml`` and its coefficient table ``NAME.csv`` (a catalogue loss model, form
    ``polynomial``) into ``folder``; returns the TOML's path. ``displacement_cc`` is the tested
    unit's displacement [cc/rev], to which other sizes are scaled.

    Raises :class:`InputError` for a name that is not a plain file name or a displacement that
    is not a number > 0; the written model is read back through the catalogue's validation."""
    import json
    import re

    from pstopt.catalog.validate import read_item

    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name) or name.endswith(".toml"):
        raise InputError(
            Problem(
                "--name",
                None,
                None,
                "must be a plain name (letters, digits, '-', '_', '.'; no folder, no suffix)",
                name,
            )
        )
    if not (
        isinstance(displacement_cc, (int, float))
        and np.isfinite(displacement_cc)
        and displacement_cc > 0
    ):
        raise InputError(
            Problem("--displacement-cc", None, None, "must be a number > 0", displacement_cc)
        )
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    fitted.table.to_csv(out / f"{name}.csv", index=False, float_format="%.10g")
    src = fitted.source.name
    path = out / f"{name}.toml"
    path.write_text(
        f"# Eq. (19) polynomial loss model fitted by `pstopt catalog fit-loss` to {src}\n"
        f"# ({fitted.points} points; rms residual {fitted.rms_torque_nm:.3g} N m torque, "
        f"{fitted.rms_flow_lpm:.3g} L/min flow).\n"
        f'name = {json.dumps(name)}\nform = "polynomial"\n'
        f"source = {json.dumps(f'least-squares fit to {src}; losses scaled in proportion to displacement (assumed)')}\n"
        f"coefficients = {json.dumps(name + '.csv')}\ndegree = {fitted.degree}\n"
        f"reference_displacement_cc = {displacement_cc:g}\n"
    )
    _, problems = read_item("loss_models", path)
    if problems:  # a bug of this writer, not of the user's input
        raise RuntimeError(f"the fitted model does not read back: {problems[0]}")
    return path
