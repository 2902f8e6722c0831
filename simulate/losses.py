"""Loss models of the axial piston units.

Default: the Wilson form with the Pourmovahed et al. (1992) coefficients (catalog
``loss_models/pourmovahed-1992.toml``), scaled by displacement through d [m^3/rad]:

    flow loss   Q_L = Cs d dp / mu + x d omega dp / B                       [m^3/s]
    torque loss T_L = Cv mu d omega + Cf d dp + x Ch omega^2 rho d^(5/3) / 2  [N m]

with x = |beta| the displacement fraction, omega the shaft speed [rad/s], dp [Pa]. These are
the T_s and Q_s of the paper's Eqs. (15)-(16), which the paper itself takes from Eq. (19).

At a fixed speed the Wilson losses are *bilinear* in (dp, x). The quasi-static solver works with
that local form, ``T_L = t0 + tp dp + tx x + txp x dp`` and ``Q_L = q0 + qp dp + qx x + qxp x dp``,
which makes each control mode one quadratic in dp (see :mod:`pstopt.simulate.quasistatic`).

References
----------
A. Pourmovahed, N. H. Beachley, F. J. Fronczak, "Modeling of a hydraulic energy regeneration
system, Part I: Analytical treatment", J. Dyn. Sys. Meas. Control 114 (1992) 155-159.
"""

from __future__ import annotations

import numpy as np

from pstopt.domain import WILSON_KEYS
from pstopt.simulate import polynomial


def wilson_terms(displacement_m3rad, coefficients):
    """Speed-independent factors of the Wilson model for units of displacement d.

    Parameters
    ----------
    displacement_m3rad : array_like
        Displacement per radian d. [m^3/rad]
    coefficients : array_like, shape (..., 7)
        ``Cs, Cv, Cf, Ch, viscosity_pas, bulk_modulus_pa, density_kgm3`` (:data:`WILSON_KEYS`).

    Returns
    -------
    numpy.ndarray, shape (..., 5)
        ``Cv mu d`` [N m s], ``Cf d`` [N m/Pa], ``Ch rho d^(5/3)/2`` [N m s^2],
        ``Cs d/mu`` [m^3/(s Pa)], ``d/B`` [m^3/(rad Pa)].
    """
    d = np.asarray(displacement_m3rad, dtype=float)
    c = np.asarray(coefficients, dtype=float)
    cs, cv, cf, ch, mu, bulk, rho = (c[..., k] for k in range(len(WILSON_KEYS)))
    return np.stack(
        [cv * mu * d, cf * d, 0.5 * ch * rho * d ** (5.0 / 3.0), cs * d / mu, d / bulk], axis=-1
    )


def wilson_losses(displacement_m3rad, coefficients, speed_radps, dp_pa, fraction):
    """Torque loss [N m] and flow loss [m^3/s] of the Wilson model (evaluated directly).

    Parameters
    ----------
    displacement_m3rad : array_like
        d. [m^3/rad]
    coefficients : array_like, shape (..., 7)
        Wilson coefficients in :data:`WILSON_KEYS` order.
    speed_radps : array_like
        Shaft speed omega (its magnitude is used). [rad/s]
    dp_pa : array_like
        Differential pressure (its magnitude is used). [Pa]
    fraction : array_like
        Displacement fraction x = |beta|. [-]
    """
    terms = wilson_terms(displacement_m3rad, coefficients)
    cv_mu_d, cf_d, ch_term, cs_d_mu, d_b = (terms[..., k] for k in range(5))
    w = np.abs(speed_radps)
    p = np.abs(dp_pa)
    x = np.abs(fraction)
    torque = cv_mu_d * w + cf_d * p + x * ch_term * w * w
    flow = cs_d_mu * p + x * d_b * w * p
    return torque, flow


def efficiency(displacement_m3rad, torque_loss, flow_loss, speed_radps, dp_pa, fraction, pump=True):
    """Total efficiency [-] of a unit at a steady point from its torque loss [N m] and flow loss
    [m^3/s] (Eqs. 15-16): hydraulic power out over shaft power in as a pump, the reverse as a
    motor."""
    ideal_flow = fraction * displacement_m3rad * speed_radps
    ideal_torque = fraction * displacement_m3rad * dp_pa
    if pump:
        return dp_pa * (ideal_flow - flow_loss) / ((ideal_torque + torque_loss) * speed_radps)
    return (ideal_torque - torque_loss) * speed_radps / (dp_pa * (ideal_flow + flow_loss))


def unit_efficiency(
    displacement_m3rad,
    coefficients,
    speed_radps,
    dp_pa,
    fraction,
    pump=True,
    *,
    poly=None,
    degree=5,
):
    """Total efficiency of a unit working as a pump (or motor) at a steady point. [-]

    Losses of the Wilson model with ``coefficients`` plus, with ``poly`` (SI coefficients of
    :func:`pstopt.simulate.polynomial.si_coefficients`, of total ``degree``), those of the
    Eq. (19) polynomial (a polynomial unit has the no-loss Wilson coefficients).
    """
    torque_loss, flow_loss = wilson_losses(
        displacement_m3rad, coefficients, speed_radps, dp_pa, fraction
    )
    if poly is not None:
        t_poly, q_poly = polynomial.evaluate(poly, degree, speed_radps, dp_pa, fraction)
        torque_loss, flow_loss = torque_loss + t_poly, flow_loss + q_poly
    return efficiency(
        displacement_m3rad, torque_loss, flow_loss, speed_radps, dp_pa, fraction, pump
    )


def wilson_local(terms, speed_radps, dp_guess=0.0, x_guess=0.0):
    """The Wilson losses in the solver's local bilinear form (exact; the guesses are unused).

    ``terms`` are the five factors of :func:`wilson_terms`. Returns
    ``(t0, tp, tx, txp, q0, qp, qx, qxp)`` with T_L = t0 + tp dp + tx x + txp x dp [N m] and
    Q_L = q0 + qp dp + qx x + qxp x dp [m^3/s].
    """
    cv_mu_d, cf_d, ch_term, cs_d_mu, d_b = terms
    w = speed_radps
    return (cv_mu_d * w, cf_d, ch_term * w * w, 0.0 * w, 0.0 * w, cs_d_mu, 0.0 * w, d_b * w)
