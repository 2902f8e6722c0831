"""The closed form's relations (simulate/pointsolve.py) one by one, in their numpy form, against
hand calculations of the paper's equations at one point: the gearbox and axle (Eqs. 20, 22),
a unit's shaft torque (Eq. 15), flow continuity and the torque balance that the solved setting
must satisfy (Eqs. 15-16), and the engine load through the split gears (Eq. 22)."""

import numpy as np
from pytest import approx

from pstopt.simulate.pointsolve import make_point_relations

R = make_point_relations(np.where, np.sqrt, local_losses=None)

#: A unit's local loss coefficients (t0, tp, tx, txp [N m, N m/Pa], q0, qp, qx, qxp [m^3/s,
#: m^3/s/Pa]): a few per cent of a 1e-5 m^3/rad unit at 200 rad/s and 20 MPa, *assumed*.
LOSS = (2.0, 1e-7, 1.0, 5e-8, 1e-5, 1e-12, 2e-5, 5e-13)


def test_shaft_demand_divides_driving_and_multiplies_braking_by_the_meshes():
    """T_O = T_W / (i_g i_axle eta_g eta_axle) driving, times eta_g eta_axle braking, plus the
    spin torque: 1000 N m at i = 20, eta 0.95 * 0.97, 5 N m spin."""
    demand, braking, brake = R.shaft_demand(np.array([1000.0, -1000.0]), 20.0, 0.95, 0.97, 5.0)
    assert demand[0] == approx(1000.0 / 20.0 / (0.95 * 0.97) + 5.0, rel=1e-12)
    assert list(braking) == [False, True]
    assert brake[1] == approx(1000.0 / 20.0 * 0.95 * 0.97 - 5.0, rel=1e-12)
    assert demand[1] == 0.0 and brake[0] == 0.0


def test_unit_torque_is_displacement_torque_plus_the_loss_along_the_speed():
    """Eq. (15) at steady state: T = x D dp + sgn(w) T_L, T_L = t0 + tp dp + tx |x| + txp |x| dp;
    Q_L = q0 + qp dp + qx |x| + qxp |x| dp. A motoring unit (x = -0.5) turning backwards."""
    p, x, d = 2e7, -0.5, 1e-5
    t1, t2, tl1, tl2, ql1, ql2 = R.unit_torques(p, 1.0, x, d, d, 1.0, -1.0, LOSS, LOSS)
    assert tl2 == approx(2.0 + 2.0 + 0.5 + 0.5, rel=1e-12)  # 5 N m
    assert t2 == approx(-0.5 * 1e-5 * 2e7 - 5.0, rel=1e-12)  # -105 N m
    assert ql2 == approx(1e-5 + 2e-5 + 1e-5 + 5e-6, rel=1e-12)
    assert t1 == approx(1e-5 * 2e7 + (2.0 + 2.0 + 1.0 + 1.0), rel=1e-12)  # full pump: 206 N m


def test_solved_setting_holds_flow_continuity_and_the_torque_balance():
    """An HST (Unit 1 on the engine at 200 rad/s, Unit 2 on the output at 100 rad/s) asked for
    200 N m at the output: the solved dp and x satisfy Eq. (16) at steady state,
    x1 D1 w1 - Q_L1 + x2 D2 w2 - Q_L2 = 0, and the output balance c1 T1 + c2 T2 = -T_O with the
    gear efficiencies of the power directions found (Eq. 15 for the T_i)."""
    d, w1, w2 = 1e-5, 200.0, 100.0
    c = R.balance_coefficients(1.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 0.98, 1.0, 1.0)
    o1a, o1d, o2a, o2d = c[:4]
    assert (o2a, o2d) == approx((1.0 / 0.98, 0.98), rel=1e-12)
    p, x1, x2, absorb1, absorb2, found = R.solve_balance(
        o1a, o1d, o2a, o2d, np.array([-200.0]), d, d, w1, w2, 1.0, 1.0, LOSS, LOSS
    )
    assert found[0] and not absorb2[0] and absorb1[0]
    assert 1.5e7 < p[0] < 3e7  # about 200 N m / D
    assert x2[0] == approx(-1.0) and 0.5 < x1[0] < 0.6  # Unit 2 full motoring, Unit 1 strokes
    t1, t2, _, _, q1, q2 = R.unit_torques(p, x1, x2, d, d, 1.0, 1.0, LOSS, LOSS)
    flow = x1 * d * w1 - q1 + x2 * d * w2 - q2
    assert abs(flow[0]) < 1e-12 * d * w1
    assert (o2d * t2)[0] == approx(-200.0, rel=1e-12)


def test_engine_load_through_the_split_gears():
    """Eq. (22) generalised: T_E = sum a_i phi_i T_i with phi = 1/eta where the unit absorbs,
    eta where it delivers (no planetary), and each split gear's loss P_i (1/eta - 1) or
    -P_i (1 - eta) [W]."""
    t1, t2, w1, w2 = 100.0, -50.0, 150.0, 300.0
    engine, split1, split2, planet = R.mesh_losses(
        t1, t2, w1, w2, 1.5, 0.5, True, False, 0.98, 0.96, 1.0, 1.0, 200.0
    )
    assert engine == approx(1.5 * 100.0 / 0.98 + 0.5 * 0.96 * -50.0, rel=1e-12)
    assert split1 == approx(100.0 * 150.0 * (1.0 / 0.98 - 1.0), rel=1e-12)
    assert split2 == approx(50.0 * 300.0 * (1.0 - 0.96), rel=1e-12)
    assert planet == 0.0


def test_gearbox_and_axle_losses_close_the_power_balance():
    """Eqs. (20, 22): T_W = i T eta_g eta_axle driving; the shaft power less the gearbox and
    axle losses is the wheel power, driving and braking."""
    ratio, speed = 20.0, 100.0
    for shaft_torque in (50.0, -50.0):
        wheel, gearbox, axle = R.gearbox_losses(shaft_torque, speed, ratio, 0.95, 0.97)
        assert shaft_torque * speed - gearbox - axle == approx(wheel * speed / ratio, rel=1e-12)
    wheel, gearbox, _ = R.gearbox_losses(50.0, speed, ratio, 0.95, 0.97)
    assert wheel == approx(50.0 * 20.0 * 0.95 * 0.97, rel=1e-12)
    assert gearbox == approx(50.0 * 100.0 * 0.05, rel=1e-12)
