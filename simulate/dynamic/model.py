"""The physics of the dynamic model (paper Section 4, Eqs. 12-24), written once on element-wise
operations so that it runs as numpy over all designs and compiled by numba per design.

Per design, the states are the engine speed, the vehicle speed, the pressures of lines A and B,
the two swash plates, the throttle and the controller states. Everything else is kinematics:

* Engine, Eq. (12) with Eq. (13) (torque = throttle x full-load torque) and friction Eq. (14);
  a PID holds the engine set speed through a first-order throttle lag t_E (Fig. 5): the
  design's constant ``engine_speed_rpm`` (the paper's control), or per step an engine-speed
  schedule (a quasi-static control strategy's, :mod:`pstopt.simulate.control`, mapped to the
  steps by :func:`.inputs.schedule_steps`); throttle limited to [0, 1], back-calculation anti-windup. The cycle's work
  hydraulics power P (``work_power_kw``) loads the engine shaft with P / omega_E besides the
  transmission; the engine energy counts both. The engine file's curve
  is read as brake torque (as the quasi-static model does), so the combustion torque at full
  throttle is the curve plus the friction (``[engine] full_load_curve`` in the parameter file).
* Units, Eq. (15): ideal torque beta d dp, the Wilson losses of :mod:`pstopt.simulate.losses`
  with the torque loss opposing rotation (its sign smoothed below ``friction_sign_speed``) and
  the leakage flowing from the high to the low line (cross-port). Catalogue inertias.
* Lines, Eq. (16), with bulk modulus and line volumes; relief valves Eq. (17) as linear
  orifices above p_r from the high to the low line; charge/check valves Eq. (18) as a linear
  orifice between the charge circuit at p_c and the low line (the check valve feeding it and the
  loop flushing taking excess back), plus the check valve of the high line should it fall
  below p_c.
* Gears, Eqs. (6), (20)-(23), one description for every architecture (``catalog/data/architectures``):
  two mechanical degrees of freedom, the engine speed omega_E and the output (gearbox input)
  speed omega_O; every unit and every planetary member carrying a unit turns at
  n = a omega_E + b omega_O (:mod:`pstopt.kinematics`, per gear: a multi-mode layout changes
  with the range). The units' shaft torques T_i = J_i dn_i/dt - (fluid torque) load the engine
  with sum_i g_i (a_i f_i T_i + a_m J_m dn_m/dt) and drive the output with
  -sum_i (b_i f_i T_i + b_m J_m dn_m/dt): the quasi-static torque map
  (:mod:`pstopt.simulate.pointsolve`) with its efficiency placement, f_i the unit's fixed gear
  by the unit's power direction, g_i the planetary on the unit's engine share by that share's
  direction, each from the previous step (one step of lag); so the mass matrix is the bodies'
  inertias reflected through the coefficients (:func:`mass_matrix`; at unit efficiency twice
  the kinetic energy's form). For the HST (a = (1, 0), b = (0, 1)) and the paper's PST this is
  term for term the paper-only model it replaced (T_S = T_R / i_o, Eq. 22).
* Gear shifts from the cycle's gear column (or the vehicle's shift rule): the gearbox opens for ``shift_time_s`` (a torque
  interruption; the vehicle coasts) while the speed controller brings the gearbox input to the
  vehicle's speed in the new gear, then the clutch closes with a momentum-conserving impulse;
  the kinetic energy destroyed is ``loss_shift_kj``. A multi-mode architecture changes layout
  with the range: at the shift the new mode's clutches engage in a plastic impulse (the new
  layout's generalised momenta from the bodies' momenta), then the shift proceeds as any. (``shift_time_s = 0`` is an ideal
  instantaneous shift; with the swash plates' lag it drives the relief valve and can stall the
  engine of a PST whose Unit 1 is at full stroke near the full mechanical point.)
* Vehicle, Eq. (24) (with T_W / r; the printed equation omits r), rolling resistance, pull and
  grade from the cycle; rolling resistance, pull and the service brakes act as Coulomb friction
  treated implicitly (they hold the vehicle at rest exactly). Reverse mirrors forward, as in
  the quasi-static model (a forward/reverse shuttle in the gearbox, changed over at rest).
* Speed control, Fig. 6: a PI on the speed error corrects a feed-forward of the commanded speed
  (``lead_s`` ahead, which offsets the swash lag); the ideal displacement ratio at that
  corrected speed gives the displacement commands with the sequential selection S_beta,
  generalised (:func:`command`) at the measured engine speed (so the ratio follows a
  scheduled engine speed as the engine does): the unit whose full-displacement flow |d n| is the smaller at
  full displacement, the other setting the ratio by flow continuity (the only lossless setting,
  so the quasi-static engine's choice), signed so that line A drives. HST and the paper's PST:
  Unit 2 at full motoring displacement while Unit 1 strokes, then Unit 1 at full stroke while
  Unit 2 de-strokes (over centre, pumping, beyond a PST's full mechanical point); the other
  output-coupled layouts the same from rest (Unit 2's shaft stands), the input-coupled and
  compound ones start with both shafts turning, one unit full and the other part-stroked. First-order swash lags
  t_1, t_2; conditional-integration anti-windup. (Feeding the loss model's leakage forward from
  the measured dp cancels the damping the leakage gives the hydraulic spring-vehicle mass
  resonance, about 0.4 Hz in high gear, and made the loop oscillate: it is not done.)
* Brakes, as the quasi-static model: the transmission brakes first (Unit 2 pumping, Unit 1
  motoring the engine against its drag at zero throttle); when the engine is driven above its
  set speed the service brakes take the rest; they also act when the vehicle is too fast with
  the displacement command at zero, and hold the vehicle at rest (on a slope until the
  transmission's force holds the grade).

Lumped inertias (the vehicle file's ``[inertias]``, which the quasi-static model reads too):
the engine's own (engine file) is before the engine's output torque T_L; the input shaft and
the planetary members tied to the engine shaft (the paper PST's carrier and planets) turn with
the engine; each planetary member carrying a unit (the paper PST's ring,
``planetary_member_kgm2``) at its own speed; the gearbox input and the members tied to it (the
paper PST's sun and split gear 2) with the output shaft; wheels with the vehicle mass (zero by
default, as the paper's Eq. (24)).
Gearbox and axle shafts beyond the input are not modelled (small next to the vehicle).

Numerics. Fixed step, 1 ms by default (``[numerics] time_step_s``). The pressures are advanced
by backward Euler: the relief, check valve and leakage terms are linear in the new pressures,
so the two line equations are one 2x2 solve (the valves' open/closed state iterated once); this
removes the valve stiffness (K/V x K_r, about 1e3 1/s) from the step limit. The mechanical
speeds advance by semi-implicit Euler (the new speeds feed the flows), stable while the step is
small next to the hydraulic spring-mass periods (0.4 s and longer) and the controller and swash
time constants (50 ms and up); the vehicle's Coulomb friction is implicit. The step is set by
accuracy, not stability: on ``paper-120s`` halving 1 ms changes the engine energy by about
0.01 % (tests; 10 ms still runs, 0.05 % off). Powers are integrated with mid-step speeds and
pressures, so the energy balance telescopes: what remains (``balance_residual``, about 1e-5)
is the O(dt) mismatch of the explicit unit torque and the implicit flow, all of it (to rounding;
tests).

The physics is written once (:func:`make_model`); :mod:`.loops` runs it as numpy over all
designs (the reference) and compiled by numba, parallel over designs.
"""

from __future__ import annotations

import numpy as np

from pstopt.simulate.dynamic.layout import A, A_FIRST, D, K, O, P, S, U
from pstopt.simulate.engine import make_engine
from pstopt.simulate.fuel import search_right


def make_model(where, interp=np.interp, jit=lambda f: f, search=search_right, inline=None):
    """Build ``step``, ``jump``, ``kinetic``, ``command``, ``mass_matrix`` and ``rotating`` from an element-wise ``where(cond, a, b)`` and a
    linear interpolation ``interp(x, xp, fp)`` clamped at the ends (as ``np.interp``), and
    ``search`` for the fuel map (the engine's relations: :func:`pstopt.simulate.engine.make_engine`).

    The functions take the state ``s``, accumulators ``a``, outputs ``o``, design constants
    ``d``, shared parameters ``p`` and one step's inputs ``u``, indexed by the columns of
    :mod:`.layout` (``s[S.WE]``): with numpy, the transposed arrays (a row per column, one
    entry per design), with numba a single design's row. ``G`` is the total gear ratio
    i_g i_axle. ``inline`` (default ``jit``) wraps the step's relations: numba's
    ``njit(inline="always")`` puts them in the step's code, as one function (with plain
    ``njit`` LLVM leaves four of them called, each call passing arrays with reference counts).
    """
    engine = make_engine(where, search, interp, jit)
    kinematics, kinetic, mass_matrix, rotating = _make_mechanics(where, jit)
    command = _make_command(where, jit)
    jump = _make_jump(where, jit, kinematics, kinetic, mass_matrix)
    rel = jit if inline is None else inline
    step = _make_step(
        where,
        jit,
        kinematics,
        _make_forces(where, rel, engine),
        _make_road(where, rel),
        _make_drivetrain(where, rel, kinematics, mass_matrix),
        _make_powers(where, rel),
        _make_lines(where, rel),
        _make_control(where, rel, command),
        _make_records(where, rel, engine),
        _make_state(where, rel),
    )
    return step, jump, kinetic, command, mass_matrix, rotating


def _make_mechanics(where, jit):
    """The kinematics and the inertias of the drivetrain (``where`` and ``jit`` as
    :func:`make_model`'s)."""

    @jit
    def kinematics(k, wE, v, G, r, slip):
        """Shaft speeds from the engine and vehicle speeds (:mod:`pstopt.kinematics`): the
        output shaft n_O, Units 1 and 2 and the planetary members they hang on. [rad/s]

        ``slip`` is the gearbox input's speed above ``G v / r`` (non-zero only during a shift).
        """
        wO = G * v / r + slip
        w1 = k[K.KA1] * wE + k[K.KB1] * wO
        w2 = k[K.KA2] * wE + k[K.KB2] * wO
        m1 = k[K.MA1] * wE + k[K.MB1] * wO
        m2 = k[K.MA2] * wE + k[K.MB2] * wO
        return wO, w1, w2, m1, m2

    @jit
    def rotating(d, k, p, wE, v, G, slip):
        """Kinetic energy of the transmission's rotating parts after the engine's flywheel: the
        units, the shafts and the planetary members, not the vehicle nor its wheels (the wheel
        power counts their spin-up, as the quasi-static road load does; the results'
        ``rotating_energy_kj``). [J]"""
        r = p[P.R]
        wO, w1, w2, m1, m2 = kinematics(k, wE, v, G, r, slip)
        return 0.5 * (
            p[P.JIN] * wE * wE
            + k[K.JM1] * m1 * m1
            + d[D.J1] * w1 * w1
            + p[P.JS] * wO * wO
            + k[K.JM2] * m2 * m2
            + d[D.J2] * w2 * w2
        )

    @jit
    def kinetic(d, k, p, wE, v, G, mass, slip):
        """Kinetic energy of the transmission after the engine's flywheel and the vehicle (its
        ``mass`` and its wheels). [J]"""
        r = p[P.R]
        return rotating(d, k, p, wE, v, G, slip) + 0.5 * (mass + p[P.JW] / (r * r)) * v * v

    @jit
    def mass_matrix(d, k, p, f1, f2, g1, g2):
        """The 2x2 mass matrix of (omega_E, omega_O) without the vehicle, the engine's flywheel
        in M11: each body's inertia J reflected by its speed coefficients (a, b), the engine row
        through the efficiency placement of the torque map, as pointsolve's: ``f_i`` the factor
        of Unit i's fixed gear (1/eta where it absorbs, eta where it delivers; 1 without a gear),
        ``g_i`` the planetary's on its engine share. [kg m^2]"""
        a1, b1, a2, b2 = k[K.KA1], k[K.KB1], k[K.KA2], k[K.KB2]
        c1, e1, c2, e2 = k[K.MA1], k[K.MB1], k[K.MA2], k[K.MB2]
        j1, j2 = k[K.JM1], k[K.JM2]
        u1 = f1 * d[D.J1]
        u2 = f2 * d[D.J2]
        M11 = (
            p[P.JE]
            + p[P.JIN]
            + g1 * (a1 * a1 * u1 + c1 * c1 * j1)
            + g2 * (a2 * a2 * u2 + c2 * c2 * j2)
        )
        M12 = g1 * (a1 * b1 * u1 + c1 * e1 * j1) + g2 * (a2 * b2 * u2 + c2 * e2 * j2)
        M21 = a1 * b1 * u1 + c1 * e1 * j1 + a2 * b2 * u2 + c2 * e2 * j2
        M22 = p[P.JS] + b1 * b1 * u1 + e1 * e1 * j1 + b2 * b2 * u2 + e2 * e2 * j2
        return M11, M12, M21, M22

    return kinematics, kinetic, mass_matrix, rotating


def _make_command(where, jit):
    """The speed controller's displacement commands (``where`` and ``jit`` as
    :func:`make_model`'s)."""
    mn, mx, ab = np.minimum, np.maximum, np.abs

    @jit
    def command(k, d, p, wE, wO):
        """The displacement commands that give output speed ``wO`` at engine speed ``wE``
        (Section 4.4's S_beta, generalised): flow continuity x1 d1 n1 + x2 d2 n2 = 0 with the
        unit of the smaller flow |d n| at full displacement and the other setting the ratio
        (the only lossless setting with both |x| <= 1), the sign such that the high line A
        (dp > 0) drives the output forward. Returns x1, x2 and whether Unit 2's command was
        limited on its over-centre side (``max_unit2_pumping``)."""
        a1, b1, a2, b2 = k[K.KA1], k[K.KB1], k[K.KA2], k[K.KB2]
        q1 = d[D.D1] * (a1 * wE + b1 * wO)  # flow each unit passes at full displacement
        q2 = d[D.D2] * (a2 * wE + b2 * wO)
        det = a1 * b2 - b1 * a2
        full2 = ab(q2) <= ab(q1)
        # T_O / dp = -(b1 x1 d1 + b2 x2 d2) = d1 omega_E det / n2 (x1 = 1), -d2 omega_E det / n1 (x2 = 1)
        x2f = where(det * q1 >= 0.0, -1.0, 1.0)
        x1f = where(det * q2 >= 0.0, 1.0, -1.0)
        x1_free = -x2f * q2 / where(q1 != 0.0, q1, 1.0)
        x2_free = -x1f * q1 / where(q2 != 0.0, q2, 1.0)
        x1 = where(full2, where(q1 != 0.0, x1_free, 0.0), x1f)
        x2 = where(full2, x2f, x2_free)
        side = k[K.X2SIDE]
        lo = where(side < 0.0, -1.0, -p[P.B2MAX])
        hi = where(side < 0.0, p[P.B2MAX], 1.0)
        limited = (x2 > hi) | (x2 < lo)
        return mx(mn(x1, 1.0), -1.0), mx(mn(x2, hi), lo), limited

    return command


def _make_jump(where, jit, kinematics, kinetic, mass_matrix):
    """The events between steps (``where`` and ``jit`` as :func:`make_model`'s)."""
    mn, mx = np.minimum, np.maximum

    @jit
    def jump(s, d, k0, k1, p, a, G_old, G_new, m_old, m_new, engage, flip):
        """Events between steps; the kinetic energy they remove is the shift loss.

        A gear change opens the gearbox: its input keeps its speed, the slip takes the jump of
        the ratio. A change of the layout with it (multi-mode: ``k0`` and ``k1`` have different
        ``MODE``) engages the new mode's clutches: a plastic impulse, the generalised momenta of
        the new layout from the bodies' momenta, M_new q+ = sum_b J_b n_b- (a_b, b_b)_new (a body
        a layout does not hold has none; the kinetic energy can only fall). ``engage`` closes
        the gearbox: an impulse in the clutch brings the input to the vehicle's speed, conserving
        momentum (inertias at unit efficiency), which changes the vehicle and engine speeds a
        little; the work of the engine's flywheel in the impulses counts as engine energy.
        ``flip``: the forward/reverse shuttle changes the direction of travel (the state is the
        speed along it, so it changes sign; the cycle holds the vehicle at rest when this
        happens). A load change happens at constant speed.
        """
        live = s[S.ALIVE]
        on = live > 0.5
        r = p[P.R]
        wE, v, slip = s[S.WE], s[S.V], s[S.SLIP]
        before = kinetic(d, k0, p, wE, v, G_old, m_old, slip)
        wO, w1, w2, m1, m2 = kinematics(k0, wE, v, G_old, r, slip)
        v = where(flip, -v, v)
        slip = where(flip, slip + 2.0 * G_old * (-v) / r, slip)  # the gearbox input keeps its speed
        slip = slip + (G_old - G_new) * v / r
        # Mode change: the new layout's generalised momenta (unit efficiency).
        M11, M12, M21, M22 = mass_matrix(d, k1, p, 1.0, 1.0, 1.0, 1.0)
        J1, J2 = d[D.J1], d[D.J2]
        h1 = (
            (p[P.JE] + p[P.JIN]) * wE
            + J1 * w1 * k1[K.KA1]
            + J2 * w2 * k1[K.KA2]
            + k0[K.JM1] * m1 * k1[K.MA1]
            + k0[K.JM2] * m2 * k1[K.MA2]
        )
        h2 = (
            p[P.JS] * wO
            + J1 * w1 * k1[K.KB1]
            + J2 * w2 * k1[K.KB2]
            + k0[K.JM1] * m1 * k1[K.MB1]
            + k0[K.JM2] * m2 * k1[K.MB2]
        )
        det = M11 * M22 - M12 * M21
        changed = k0[K.MODE] != k1[K.MODE]
        wEc = where(changed, (h1 * M22 - M12 * h2) / det, wE)
        slip = where(changed, (M11 * h2 - M21 * h1) / det - G_new * v / r, slip)
        meff = m_new + p[P.JW] / (r * r)
        impulse = where(engage, slip / (M11 / det + G_new * G_new / (r * r * meff)), 0.0)
        wE1 = wEc + impulse * M12 / det
        v1 = v + impulse * G_new / (r * meff)
        slip1 = where(engage, 0.0, slip)
        after = kinetic(d, k1, p, wE1, v1, G_new, m_new, slip1)
        flywheel = 0.5 * p[P.JE] * (wE1 * wE1 - wE * wE)
        work = -flywheel  # engine output work in the impulse
        a[A.SHIFT] += live * (before - after - flywheel)
        a[A.EPOS] += live * mx(work, 0.0)
        a[A.ENEG] += live * mn(work, 0.0)
        s[S.WE] = where(on, wE1, wE)
        s[S.V] = where(on, v1, v)
        s[S.SLIP] = where(on, slip1, s[S.SLIP])

    return jump


def _make_forces(where, jit, engine):
    """The step's forces at the start of the step: efficiency placement, unit losses, engine
    and road (``where`` and ``jit`` as :func:`make_model`'s)."""
    mn, mx, ab = np.minimum, np.maximum, np.abs

    @jit
    def efficiency_factors(s, k):
        """Efficiency placement of the last step's power directions (pointsolve's, Eqs. 20-23):
        each unit's fixed gear divides where the unit absorbs, multiplies where it delivers
        (f1, f2); the planetary on a unit's engine share divides where the engine supplies it
        (g1, g2). [-]"""
        f1 = where(s[S.ABS1] > 0.5, 1.0 / k[K.ETL1], k[K.ETL1])
        f2 = where(s[S.ABS2] > 0.5, 1.0 / k[K.ETL2], k[K.ETL2])
        g1 = where(s[S.SUP1] > 0.5, 1.0 / k[K.ETP1], k[K.ETP1])
        g2 = where(s[S.SUP2] > 0.5, 1.0 / k[K.ETP2], k[K.ETP2])
        return f1, f2, g1, g2

    @jit
    def unit_losses(d, p, w1, w2, dp, b1, b2):
        """Units, Eq. (15), with the Wilson losses of :mod:`pstopt.simulate.losses`: the speeds'
        and dp's magnitudes [rad/s, Pa], the torque losses Ts against rotation [N m], the
        leakage conductances L from A to B [m^3/(s Pa)] and the fluid torque Tfl on each unit's
        shaft along its rotation [N m]."""
        aw1, aw2, adp, x1, x2 = ab(w1), ab(w2), ab(dp), ab(b1), ab(b2)
        weps = p[P.WEPS]
        Ts1 = (d[D.CV1] * aw1 + d[D.CF1] * adp + x1 * d[D.CH1] * w1 * w1) * mx(
            mn(w1 / weps, 1.0), -1.0
        )
        Ts2 = (d[D.CV2] * aw2 + d[D.CF2] * adp + x2 * d[D.CH2] * w2 * w2) * mx(
            mn(w2 / weps, 1.0), -1.0
        )
        L1 = d[D.CS1] + x1 * d[D.CB1] * aw1
        L2 = d[D.CS2] + x2 * d[D.CB2] * aw2
        # Fluid torque on each unit shaft along its rotation, Eq. (15).
        Tfl1 = -b1 * d[D.D1] * dp - Ts1
        Tfl2 = -b2 * d[D.D2] * dp - Ts2
        return aw1, aw2, adp, Ts1, Ts2, L1, L2, Tfl1, Tfl2

    @jit
    def engine_torques(p, xp, fp, u, wE, thr):
        """Engine, Eqs. (12)-(14): the full-load curve Tcurve, the friction Tf, whether the
        curve is brake torque, the combustion torque Tcomb = throttle x full load and the work
        hydraulics' load torque Twork. [N m]"""
        Tcurve = engine.full_load_torque(xp, fp, wE)
        Tf = engine.friction_torque(p[P.KF], wE)
        brake_curve = p[P.CURVE_BRAKE] > 0.5
        Tfull = Tcurve + where(brake_curve, Tf, 0.0)
        Tcomb = thr * Tfull
        # Work hydraulics (lift, tilt): a load torque P / omega_E on the engine shaft (below low
        # idle, where the engine has stalled anyway, at the idle speed's torque).
        Twork = u[U.PWORK] / mx(wE, p[P.IDLE])
        return Tcurve, Tf, brake_curve, Tcomb, Twork

    return efficiency_factors, unit_losses, engine_torques


def _make_road(where, jit):
    """The vehicle's road loads, the speed controller's reference and the brakes at the start of
    the step (``where`` and ``jit`` as :func:`make_model`'s)."""
    mn, mx, ab = np.minimum, np.maximum, np.abs

    @jit
    def road_loads(p, u):
        """Road, Eq. (24): the mass [kg], the effective mass with the wheels' inertia [kg], the
        grade force (conservative) and the rolling resistance with the pull (friction). [N]"""
        mass = u[U.MASS]
        g = p[P.G]
        r = p[P.R]
        meff = mass + p[P.JW] / (r * r)
        Fgrade = mass * g * u[U.SIN]
        Froll = u[U.R] * mass * g * u[U.COS] + u[U.PULL]
        return mass, meff, Fgrade, Froll

    @jit
    def speed_reference(p, s, u, v, slip, G, free, Fgrade):
        """Speed controller's corrected speed vstar (Fig. 6): feed-forward of the command plus
        PI; during a shift it brings the open gearbox's input to the vehicle's speed in the new
        gear. Also whether the vehicle is held at rest, whether the PI resets, and the speed
        error. [m/s]"""
        r = p[P.R]
        vc = u[U.VC]
        still = u[U.STILL] > 0.5
        slow = ab(v) < p[P.VSTOP]
        hold = slow & (
            still | (s[S.FDRIVE] < Fgrade)
        )  # at rest: hold, also until the drive holds the grade
        err = vc - v
        reset = hold & still
        vsync = v - p[P.SKP] * slip * r / G
        vstar = where(reset, 0.0, where(free, vsync, u[U.VLEAD] + p[P.SKP] * err + s[S.XI]))
        return hold, reset, err, vstar

    @jit
    def service_brakes(d, p, s, u, v, wE, wref, vstar, hold, mass, Froll):
        """Brakes (as the quasi-static model): the service brake force Fb and the largest
        friction force Ffmax (rolling resistance, pull and brakes). [N]

        The transmission brakes first, Unit 2 pumping into Unit 1 motoring the engine, which
        absorbs its drag (throttle at zero). When that is not enough the engine speeds up: the
        service brakes take over as it passes engine_overspeed_start above its set speed, fully
        at engine_overspeed_full; and they help when the vehicle is too fast with the
        displacement command already at zero. Under a schedule the engine may be driven up to
        the highest speed the schedule sets before the service brakes take over: an engine above
        a falling set speed is slowing down (by friction alone at most k_f omega / J), not being
        overrun."""
        g = p[P.G]
        excess = where(vstar <= 0.0, mx(v - u[U.VC] - p[P.BDB], 0.0), 0.0)
        over = (wE / mx(wref, d[D.WDES]) - 1.0 - p[P.EOS0]) / (p[P.EOS1] - p[P.EOS0])
        overspeed = where(s[S.FDRIVE] < 0.0, mx(mn(over, 1.0), 0.0), 0.0)
        Fb = mn(p[P.BFB] * mass * excess + overspeed * p[P.BMAX] * mass * g, p[P.BMAX] * mass * g)
        Fb = where(hold, mx(Fb, p[P.HOLD] * mass * g), Fb)
        Ffmax = Froll + Fb
        return Fb, Ffmax

    return road_loads, speed_reference, service_brakes


def _make_drivetrain(where, jit, kinematics, mass_matrix):
    """The drivetrain's equations of motion, its internal torques and the directions of power
    for the next step (``where`` and ``jit`` as :func:`make_model`'s)."""
    mn, mx, ab = np.minimum, np.maximum, np.abs

    @jit
    def drivetrain(
        d,
        k,
        p,
        f1,
        f2,
        g1,
        g2,
        free,
        G,
        eG,
        meff,
        Tcomb,
        Tf,
        Twork,
        Tfl1,
        Tfl2,
        Fgrade,
        Ffmax,
        wE,
        v,
        slip,
    ):
        """Drivetrain, Eqs. (20)-(24) generalised: two degrees of freedom (engine speed, gearbox
        input speed), the vehicle locked to the gearbox input except during a shift. The units'
        shaft torques T_i = J_i dn_i/dt - Tfl_i load the engine with sum g_i (a_i f_i T_i +
        members) and drive the output with -sum (b_i f_i T_i + members) (the torque map); the
        vehicle's friction (rolling, pull, brakes) implicit. Returns the gearbox factor fr
        [m], the vehicle's reflected inertia kv [kg m^2], the accelerations aE, aS [rad/s^2],
        the friction force Ffr [N] and the new speeds wE1 [rad/s], v1 [m/s], slip1 [rad/s]."""
        dt = p[P.DT]
        r = p[P.R]
        ka1, kb1, ka2, kb2 = k[K.KA1], k[K.KB1], k[K.KA2], k[K.KB2]
        fr = where(free, 0.0, r / (G * eG))
        kv = meff * r * fr / G
        M11, M12, M21, M22 = mass_matrix(d, k, p, f1, f2, g1, g2)
        M22 = M22 + kv
        r1 = Tcomb - Tf + g1 * ka1 * f1 * Tfl1 + g2 * ka2 * f2 * Tfl2 - Twork
        r2 = kb1 * f1 * Tfl1 + kb2 * f2 * Tfl2 - Fgrade * fr
        det = M11 * M22 - M12 * M21
        aE0 = (r1 * M22 - M12 * r2) / det
        aS0 = (M11 * r2 - M21 * r1) / det
        sE = M12 * fr / det  # response to a unit friction force [1/(N s^2)]
        sS = -M11 * fr / det
        sv = where(free, -1.0 / meff, r * sS / G)
        av0 = where(free, -Fgrade / meff, r * aS0 / G)
        Fneed = -(v + dt * av0) / (dt * sv)  # friction that stops the vehicle in this step
        stuck = ab(Fneed) <= Ffmax
        Ffr = mx(mn(Fneed, Ffmax), -Ffmax)
        aE = aE0 + sE * Ffr
        aS = aS0 + sS * Ffr
        av = av0 + sv * Ffr
        wE1 = wE + dt * aE
        v1 = where(stuck, 0.0, v + dt * av)
        slip1 = where(free, slip + dt * aS - G * (v1 - v) / r, 0.0)
        return fr, kv, aE, aS, Ffr, wE1, v1, slip1

    @jit
    def internal_torques(
        d, k, p, f1, f2, g1, g2, Tfl1, Tfl2, aE, aS, free, kv, fr, Fgrade, Ffr, G, eG
    ):
        """Internal torques with the efficiencies used, Eqs. (20)-(23): T1 driving Unit 1's
        shaft, T2s driving Unit 2's, T2 that Unit 2 delivers to its gear, the units' engine
        shares sh1, sh2 before the planetary (the paper PST's ring torque times c, Eq. 22; the
        engine gives g_i times it), the torque into the gearbox Tg, the wheel torque TW and the
        engine output torque TL. [N m]"""
        ka1, kb1, ka2, kb2 = k[K.KA1], k[K.KB1], k[K.KA2], k[K.KB2]
        ma1, mb1, ma2, mb2 = k[K.MA1], k[K.MB1], k[K.MA2], k[K.MB2]
        jm1, jm2 = k[K.JM1], k[K.JM2]
        a1 = ka1 * aE + kb1 * aS
        a2 = ka2 * aE + kb2 * aS
        T1 = d[D.J1] * a1 - Tfl1  # torque driving Unit 1's shaft
        T2s = d[D.J2] * a2 - Tfl2  # torque driving Unit 2's shaft
        T2 = -T2s  # torque Unit 2 delivers to its gear
        sh1 = ka1 * f1 * T1 + ma1 * jm1 * (ma1 * aE + mb1 * aS)
        sh2 = ka2 * f2 * T2s + ma2 * jm2 * (ma2 * aE + mb2 * aS)
        # Torque into the gearbox: the load the input shaft's equation of motion carries (kv and
        # fr hold the efficiency already), so that the wheel torque is r (m a + F).
        Tg = where(free, 0.0, kv * aS + (Fgrade + Ffr) * fr)
        TW = G * eG * Tg  # wheel torque, Eqs. (20), (22)
        TL = p[P.JIN] * aE + g1 * sh1 + g2 * sh2  # engine output torque
        return T1, T2s, T2, sh1, sh2, Tg, TW, TL

    return drivetrain, internal_torques, _make_directions(where, jit)


def _make_directions(where, jit):
    """The power directions a step leaves for the next one's efficiency placement (``where``
    and ``jit`` as :func:`make_model`'s)."""

    @jit
    def power_directions(p, T1, T2s, sh1, sh2, Tg, w1m, w2m, wSm, wEm):
        """The power directions for the next step's efficiency placement (Eqs. 20-23): whether
        Units 1 and 2 absorb, whether the engine supplies each unit's share (1 or 0), and the
        gearbox and axle factor (eta_G eta_A forward, its inverse backward). [-]"""
        etaG, etaA = p[P.ETA_G], p[P.ETA_A]
        abs1n = where(T1 * w1m >= 0.0, 1.0, 0.0)
        abs2n = where(T2s * w2m > 0.0, 1.0, 0.0)
        sup1n = where(sh1 * wEm >= 0.0, 1.0, 0.0)
        sup2n = where(sh2 * wEm >= 0.0, 1.0, 0.0)
        eGn = where(Tg * wSm >= 0.0, etaG * etaA, 1.0 / (etaG * etaA))
        return abs1n, abs2n, sup1n, sup2n, eGn

    return power_directions


def _make_powers(where, jit):
    """The step's powers and losses, integrated into the accumulators ``a`` with the weight
    ``h`` (live x dt) (``where`` and ``jit`` as :func:`make_model`'s)."""

    @jit
    def mechanical_losses(
        a, h, p, Tg, TW, T1, T2s, Ts1, Ts2, sh1, sh2, f1, f2, g1, g2, eG, wEm, wSm, vm, w1m, w2m
    ):
        """Losses of the gearbox and axle (eta_G, eta_A), the units' fixed gears and the
        planetary (Eqs. 20-23) and the units' torque losses (Eq. 15) at the mid-step speeds,
        integrated into ``a``. [W] x [s]"""
        etaG, etaA = p[P.ETA_G], p[P.ETA_A]
        Pgin = Tg * wSm
        PW = TW * vm / p[P.R]
        forward = eG < 1.0
        loss_gb = where(forward, Pgin * (1.0 - etaG), -PW * etaA * (1.0 - etaG))
        loss_ax = where(forward, Pgin * etaG * (1.0 - etaA), -PW * (1.0 - etaA))
        loss_s1 = T1 * w1m * (f1 - 1.0)
        loss_s2 = T2s * w2m * (f2 - 1.0)
        loss_pl = (sh1 * (g1 - 1.0) + sh2 * (g2 - 1.0)) * wEm
        a[A.L_U1T] += h * (Ts1 * w1m)
        a[A.L_U2T] += h * (Ts2 * w2m)
        a[A.L_GB] += h * loss_gb
        a[A.L_AX] += h * loss_ax
        a[A.L_S1] += h * loss_s1
        a[A.L_S2] += h * loss_s2
        a[A.L_PL] += h * loss_pl

    @jit
    def wheel_powers(p, TW, Ffr, Fb, Ffmax, Fgrade, vm):
        """Vehicle, Eq. (24): the service brakes' power Pbrake, the road's Proad (friction
        besides the brakes, and grade) and the wheels' net power Pwnet. [W]"""
        PW = TW * vm / p[P.R]
        Pfr = Ffr * vm
        Pbrake = Pfr * where(Ffmax > 0.0, Fb / where(Ffmax > 0.0, Ffmax, 1.0), 0.0)
        Proad = Pfr - Pbrake + Fgrade * vm
        Pwnet = PW - Pbrake
        return Pbrake, Proad, Pwnet

    return mechanical_losses, wheel_powers


def _make_lines(where, jit):
    """The closed circuit's lines, Eqs. (16)-(18): the new pressures and the lines' losses
    (``where`` and ``jit`` as :func:`make_model`'s)."""
    lnot = np.logical_not

    @jit
    def line_pressures(p, pA, pB, qA, L):
        """Lines, Eqs. (16)-(18), backward Euler with the new speeds: the new pressures nA, nB
        [Pa] and the conductances of the relief (rA, rB) and charge/check valves (kA, kB)
        [m^3/(s Pa)]; the valve states iterated once. ``qA`` is the ideal flow into line A (out
        of B) [m^3/s], ``L`` the units' leakage conductance [m^3/(s Pa)]."""
        dt = p[P.DT]
        CA, CB = p[P.CA] / dt, p[P.CB] / dt
        pr, pc, Kr, Kc = p[P.PR], p[P.PC], p[P.KR], p[P.KC]
        gA, gB = pA, pB
        nA, nB = pA, pB
        rA, rB, kA, kB = 0.0 * pA, 0.0 * pA, 0.0 * pA, 0.0 * pA
        for _ in range(2):
            a_high = gA >= gB
            rA = where(a_high & (gA > pr), Kr, 0.0)
            rB = where(lnot(a_high) & (gB > pr), Kr, 0.0)
            kA = where(lnot(a_high) | (gA < pc), Kc, 0.0)
            kB = where(a_high | (gB < pc), Kc, 0.0)
            a11 = CA + L + rA + kA
            a12 = -(L + rB)
            a21 = -(L + rA)
            a22 = CB + L + rB + kB
            q1 = CA * pA + qA + (rA - rB) * pr + kA * pc
            q2 = CB * pB - qA - (rA - rB) * pr + kB * pc
            dh = a11 * a22 - a12 * a21
            nA = (q1 * a22 - a12 * q2) / dh
            nB = (a11 * q2 - a21 * q1) / dh
            gA, gB = nA, nB
        return nA, nB, rA, rB, kA, kB

    @jit
    def line_losses(a, h, d, p, pA, pB, nA, nB, rA, rB, kA, kB, L1, L2, qA, dp, b1, b2, w1m, w2m):
        """The lines' flows, Eqs. (16)-(18), at the mid-step pressures: the units' leakage, the
        relief and charge losses, the charge supply and the explicit torque's mismatch with the
        implicit flow, integrated into ``a`` [W] x [s]; returns the new dp [Pa] and whether a
        relief valve is open."""
        pr, pc = p[P.PR], p[P.PC]
        dpn = nA - nB
        pAm, pBm = 0.5 * (pA + nA), 0.5 * (pB + nB)
        dpm = pAm - pBm
        QrA = rA * (nA - pr)
        QrB = rB * (nB - pr)
        QcA = kA * (pc - nA)
        QcB = kB * (pc - nB)
        # The explicit torque (dp at the start) against the implicit flow (speeds at the end).
        mismatch = qA * dpm + (-b1 * d[D.D1] * dp) * w1m + (-b2 * d[D.D2] * dp) * w2m
        a[A.L_U1F] += h * (L1 * dpn * dpm)
        a[A.L_U2F] += h * (L2 * dpn * dpm)
        a[A.L_REL] += h * ((QrA - QrB) * dpm)
        a[A.L_CHG] += h * (QcA * (pc - pAm) + QcB * (pc - pBm))
        a[A.CHSUP] += h * (pc * (QcA + QcB))
        a[A.MISMATCH] += h * mismatch
        return dpn, (QrA > 0.0) | (QrB > 0.0)

    return line_pressures, line_losses


def _make_control(where, jit, command):
    """The controllers (Figs. 5 and 6) and the monitoring of a step (``where`` and ``jit`` as
    :func:`make_model`'s, ``command`` the displacement commands)."""
    mn, mx, ab, lnot = np.minimum, np.maximum, np.abs, np.logical_not

    @jit
    def speed_controller(k, d, p, s, wE, wref, v, vstar, err, reset, free, G, b1, b2):
        """Speed controller, Fig. 6, with the sequential selection S_beta (generalised:
        :func:`command`) and the anti-stall limiter: the limiter's factor fas [-] and whether it
        cuts, the new integrator state xi1 [m/s] and the new swash plates b1n, b2n after the
        first-order lags t_1, t_2 [-].

        Anti-stall (engine-speed droop) limiter: with the engine more than AS0 below its set
        speed, the output speed command falls in proportion, to zero at AS1, so the
        displacements unload the engine (a machine controller's underspeed / load-limiting
        control); the speed integrator holds meanwhile. Not during a shift (the gearbox open)."""
        dt = p[P.DT]
        w_cut0 = mx(wref * (1.0 - p[P.AS1]), (1.0 - p[P.DROOP]) * p[P.IDLE])
        w_cut1 = mx(wref * (1.0 - p[P.AS0]), p[P.IDLE])
        fas = mx(mn((wE - w_cut0) / (w_cut1 - w_cut0), 1.0), 0.0)
        vfloor = v * (1.0 - p[P.AS2])
        cut = (fas < 1.0) & (vstar > vfloor) & lnot(free)
        vpos = where(cut, mx(vfloor + fas * (vstar - vfloor), 0.0), mx(vstar, 0.0))
        b1c, b2c, limited = command(k, d, p, wE, G * vpos / p[P.R])
        sat_hi = limited | cut
        sat_lo = vstar < 0.0
        block = (sat_hi & (err > 0.0)) | (sat_lo & (err < 0.0)) | free
        xi1 = where(reset, 0.0, s[S.XI] + where(block, 0.0, p[P.SKI] * err * dt))
        lag1, lag2 = p[P.F1], p[P.F2]  # exp(-dt / t_1), exp(-dt / t_2)
        b1n = b1c + (b1 - b1c) * lag1
        b2n = b2c + (b2 - b2c) * lag2
        return fas, cut, xi1, b1n, b2n

    @jit
    def engine_controller(p, s, wE, wref, thr):
        """Engine speed controller, Fig. 5: PID (derivative on the filtered measured speed),
        throttle limited to [0, 1] with back-calculation anti-windup and a first-order lag t_E.
        Returns the new integrator state ie1 [-], filtered speed wf1 [rad/s] and throttle thr1
        [-]."""
        dt = p[P.DT]
        ee = wref - wE
        td = p[P.ETD]
        deriv = (wE - s[S.WF]) / td
        ucmd = p[P.EKP] * ee + s[S.IE] - p[P.EKD] * deriv
        usat = mx(mn(ucmd, 1.0), 0.0)
        ie1 = s[S.IE] + dt * (p[P.EKI] * ee + (usat - ucmd) / p[P.EAW])
        wf1 = s[S.WF] + (wE - s[S.WF]) * (1.0 - p[P.FTD])
        thr1 = usat + (thr - usat) * p[P.FTE]
        return ie1, wf1, thr1

    @jit
    def monitoring(a, d, p, s, on, t, wE, wE1, wref, thr, err, aw1, aw2, relief_open):
        """What makes a design infeasible, and what ends it: the times [s] the relief has been
        open, the tracking error too large and the engine lugging, whether the engine lugs and
        whether the design ends; the first time [s] of each reason (:data:`.layout.REASONS`)
        recorded in ``a``."""
        dt = p[P.DT]
        trel = where(relief_open, s[S.TREL] + dt, 0.0)
        ttrk = where(ab(err) > p[P.TRKERR], s[S.TTRK] + dt, 0.0)
        # Stalled: more than the droop below low idle (a governor held at low idle, as a
        # schedule may hold it, sags a little under load without stalling).
        stall = wE1 < (1.0 - p[P.DROOP]) * p[P.IDLE]
        t_end = t + dt
        ended = stall | (trel > p[P.RELMAX]) | (ttrk > p[P.TRKTIME])
        droop = (thr >= 0.999) & (wE < (1.0 - p[P.DROOP]) * wref)
        tovl = where(droop, s[S.TOVL] + dt, 0.0)
        conds = (
            stall,
            trel > p[P.RELMAX],
            ttrk > p[P.TRKTIME],
            aw1 > d[D.MAX1],
            aw2 > d[D.MAX2],
            tovl > p[P.OVLTIME],
        )  # in the order of layout.REASONS
        for c in range(len(conds)):
            a[A_FIRST + c] = where(on & conds[c] & (a[A_FIRST + c] < 0.0), t_end, a[A_FIRST + c])
        return trel, ttrk, tovl, droop, ended

    return speed_controller, engine_controller, monitoring


def _make_records(where, jit, engine):
    """What a step leaves: its integrals and extremes in ``a``, its outputs in ``o`` and the new
    state in ``s`` (``where`` and ``jit`` as :func:`make_model`'s)."""
    mn, mx, ab = np.minimum, np.maximum, np.abs

    @jit
    def energies_and_fuel(a, h, p, fuel, PE, Pwork, Pwnet, Pbrake, Proad, Tcomb, Tf, wEm, err):
        """Integrate the engine energy (transmission and work hydraulics) by sign, the work
        hydraulics', the wheels' by sign, the brakes', the road's [J], the fuel [kg] and the
        squared tracking error [m^2/s] into ``a``. Fuel: the map at the mean speed and the
        brake torque, else the Willans line (:mod:`pstopt.simulate.engine`). Returns the fuel
        rate [kg/s]."""
        a[A.EPOS] += h * mx(PE + Pwork, 0.0)
        a[A.ENEG] += h * mn(PE + Pwork, 0.0)
        a[A.WORK] += h * Pwork
        a[A.WPOS] += h * mx(Pwnet, 0.0)
        a[A.WNEG] += h * mn(Pwnet, 0.0)
        a[A.BRAKE] += h * Pbrake
        fuel_rate = engine.fuel_rate_at(
            p[P.MAP] > 0.5,
            fuel[1],
            fuel[2],
            fuel[3],
            fuel[4],
            engine.speed_cell(fuel[0], wEm),
            p[P.FUEL],
            Tf,
            wEm,
            Tcomb - Tf,
        )
        a[A.FUEL] += h * fuel_rate
        a[A.ROAD] += h * Proad
        a[A.TRK2] += h * err * err
        a[A.TIME] += h
        return fuel_rate

    @jit
    def extremes(
        a, h, k, on, err, adp, aw1, aw2, load, wE1, nA, nB, relief_open, cut, droop, fas, w1, w2
    ):
        """Record the maxima of the tracking error [m/s], dp [Pa], the units' speeds [rad/s]
        and the engine load [-], the minima of the engine speed [rad/s], the line pressures
        [Pa] and the anti-stall factor [-], and the times [s] with the relief open, the
        anti-stall cutting, the engine lugging and a planetary beyond a mechanical point."""
        a[A.TRKMAX] = where(on, mx(a[A.TRKMAX], ab(err)), a[A.TRKMAX])
        a[A.MAXDP] = where(on, mx(a[A.MAXDP], adp), a[A.MAXDP])
        a[A.MAXW1] = where(on, mx(a[A.MAXW1], aw1), a[A.MAXW1])
        a[A.MAXW2] = where(on, mx(a[A.MAXW2], aw2), a[A.MAXW2])
        a[A.MAXLOAD] = where(on, mx(a[A.MAXLOAD], load), a[A.MAXLOAD])
        a[A.MINWE] = where(on, mn(a[A.MINWE], wE1), a[A.MINWE])
        a[A.MINP] = where(on, mn(a[A.MINP], mn(nA, nB)), a[A.MINP])
        a[A.RELT] += h * where(relief_open, 1.0, 0.0)
        a[A.ASTIME] += h * where(cut, 1.0, 0.0)
        a[A.LUGTIME] += h * where(droop, 1.0, 0.0)
        a[A.ASMIN] = where(on & cut, mn(a[A.ASMIN], fas), a[A.ASMIN])
        ka1, kb1, ka2, kb2 = k[K.KA1], k[K.KB1], k[K.KA2], k[K.KB2]
        beyond = ((ka1 * w1 < 0.0) & (kb1 != 0.0)) | ((ka2 * w2 < 0.0) & (kb2 != 0.0))
        a[A.RINGREV] += h * where(beyond, 1.0, 0.0)  # beyond a mechanical point

    return energies_and_fuel, extremes


def _make_state(where, jit):
    """A step's outputs ``o`` and the new state ``s`` (``where`` and ``jit`` as
    :func:`make_model`'s)."""

    @jit
    def write_outputs(
        o, v, b1, b2, dp, wE, PE, Pwnet, T2, thr, Pbrake, pA, pB, T1, TE, fuel_rate, Pwork, wref
    ):
        """The step's outputs (:data:`.layout.O`): the signed vehicle speed [m/s], the swash
        plates [-], dp [Pa], the engine speed [rad/s], the powers into the transmission and at
        the wheels [W], Unit 2's torque [N m], the throttle [-], the brakes' power [W], the line
        pressures [Pa], Unit 1's and the engine's torque [N m], the fuel rate [kg/s], the work
        hydraulics' power [W] and the engine set speed [rad/s]."""
        o[O.V] = v  # signed, as the cycle's speed
        o[O.B1] = b1
        o[O.B2] = b2
        o[O.DP] = dp
        o[O.WE] = wE
        o[O.PE] = PE
        o[O.PW] = Pwnet
        o[O.T2] = T2
        o[O.THR] = thr
        o[O.PBRAKE] = Pbrake
        o[O.PA] = pA
        o[O.PB] = pB
        o[O.T1] = T1
        o[O.TE] = TE
        o[O.FUEL] = fuel_rate
        o[O.PWORK] = Pwork
        o[O.WSET] = wref

    @jit
    def new_state(
        s,
        on,
        ended,
        wE1,
        v1,
        nA,
        nB,
        b1n,
        b2n,
        thr1,
        ie1,
        wf1,
        xi1,
        abs1n,
        abs2n,
        sup1n,
        sup2n,
        eGn,
        trel,
        tovl,
        ttrk,
        Fdrive,
        slip1,
    ):
        """The new state (a design that has ended keeps its last state; ``Fdrive`` the wheels'
        force [N])."""
        s[S.WE] = where(on, wE1, s[S.WE])
        s[S.V] = where(on, v1, s[S.V])
        s[S.PA] = where(on, nA, s[S.PA])
        s[S.PB] = where(on, nB, s[S.PB])
        s[S.B1] = where(on, b1n, s[S.B1])
        s[S.B2] = where(on, b2n, s[S.B2])
        s[S.THR] = where(on, thr1, s[S.THR])
        s[S.IE] = where(on, ie1, s[S.IE])
        s[S.WF] = where(on, wf1, s[S.WF])
        s[S.XI] = where(on, xi1, s[S.XI])
        s[S.ABS1] = where(on, abs1n, s[S.ABS1])
        s[S.ABS2] = where(on, abs2n, s[S.ABS2])
        s[S.SUP1] = where(on, sup1n, s[S.SUP1])
        s[S.SUP2] = where(on, sup2n, s[S.SUP2])
        s[S.EG] = where(on, eGn, s[S.EG])
        s[S.TREL] = where(on, trel, s[S.TREL])
        s[S.TOVL] = where(on, tovl, s[S.TOVL])
        s[S.TTRK] = where(on, ttrk, s[S.TTRK])
        s[S.FDRIVE] = where(on, Fdrive, s[S.FDRIVE])
        s[S.SLIP] = where(on, slip1, s[S.SLIP])
        s[S.ALIVE] = where(on & np.logical_not(ended), 1.0, 0.0)

    return write_outputs, new_state


# A compiled kernel's flat scalar argument lists, kept packed by hand: one argument a line
# would take it past 130 lines, and a split is 2-6 times slower in numba (measured).
# fmt: off
def _make_step(where, jit, kinematics, forces, road, drive, powers, lines, control, records,
               state):
    """The step of :func:`make_model`, composed of the relations the other factories make
    (each a tuple in the order they return them)."""
    efficiency_factors, unit_losses, engine_torques = forces
    road_loads, speed_reference, service_brakes = road
    drivetrain, internal_torques, power_directions = drive
    mechanical_losses, wheel_powers = powers
    line_pressures, line_losses = lines
    speed_controller, engine_controller, monitoring = control
    energies_and_fuel, extremes = records
    write_outputs, new_state = state
    mx = np.maximum

    @jit
    def step(s, d, k, p, xp, fp, fuel, G, u, a, o, t, wref):
        """Advance one time step ``p[P.DT]`` from time ``t``; accumulate energies and flags.

        ``fuel`` holds the engine's fuel map (:func:`pstopt.simulate.fuel.table_arrays`), used
        where ``p[P.MAP]`` says so. ``wref`` is the engine set speed of this step [rad/s] (the
        design's constant speed, or its engine-speed schedule at this step,
        :func:`.inputs.schedule_steps`): the PID's setpoint and the reference of the droop that
        flags an overload; the engine overspeed that calls the service brakes is counted from
        the larger of it and the design's own speed."""
        dt = p[P.DT]
        r = p[P.R]
        live = s[S.ALIVE]
        on = live > 0.5
        h = live * dt
        wE, v, pA, pB = s[S.WE], s[S.V], s[S.PA], s[S.PB]
        b1, b2, thr = s[S.B1], s[S.B2], s[S.THR]
        eG = s[S.EG]
        slip = s[S.SLIP]
        free = u[U.FREE] > 0.5          # gearbox open during a shift
        f1, f2, g1, g2 = efficiency_factors(s, k)
        # Kinematics, Eqs. (6), (21), (23), generalised.
        wS, w1, w2, wm1, wm2 = kinematics(k, wE, v, G, r, slip)
        dp = pA - pB
        aw1, aw2, adp, Ts1, Ts2, L1, L2, Tfl1, Tfl2 = unit_losses(d, p, w1, w2, dp, b1, b2)
        Tcurve, Tf, brake_curve, Tcomb, Twork = engine_torques(p, xp, fp, u, wE, thr)
        mass, meff, Fgrade, Froll = road_loads(p, u)
        hold, reset, err, vstar = speed_reference(p, s, u, v, slip, G, free, Fgrade)
        Fb, Ffmax = service_brakes(d, p, s, u, v, wE, wref, vstar, hold, mass, Froll)
        fr, kv, aE, aS, Ffr, wE1, v1, slip1 = drivetrain(d, k, p, f1, f2, g1, g2, free, G, eG, meff,
                                                         Tcomb, Tf, Twork, Tfl1, Tfl2, Fgrade,
                                                         Ffmax, wE, v, slip)
        T1, T2s, T2, sh1, sh2, Tg, TW, TL = internal_torques(d, k, p, f1, f2, g1, g2, Tfl1, Tfl2,
                                                             aE, aS, free, kv, fr, Fgrade, Ffr, G, eG)
        # Mid-step speeds: powers integrate to the exact kinetic energy change.
        wEm = 0.5 * (wE + wE1)
        vm = 0.5 * (v + v1)
        wSm, w1m, w2m, wm1m, wm2m = kinematics(k, wEm, vm, G, r, 0.5 * (slip + slip1))
        abs1n, abs2n, sup1n, sup2n, eGn = power_directions(p, T1, T2s, sh1, sh2, Tg, w1m, w2m,
                                                           wSm, wEm)
        PE = TL * wEm                              # into the transmission
        Pwork = Twork * wEm                        # into the work hydraulics
        mechanical_losses(a, h, p, Tg, TW, T1, T2s, Ts1, Ts2, sh1, sh2, f1, f2, g1, g2, eG,
                          wEm, wSm, vm, w1m, w2m)
        Pbrake, Proad, Pwnet = wheel_powers(p, TW, Ffr, Fb, Ffmax, Fgrade, vm)
        # Lines with the new speeds.
        wSn, w1n, w2n, wm1n, wm2n = kinematics(k, wE1, v1, G, r, slip1)
        qA = b1 * d[D.D1] * w1n + b2 * d[D.D2] * w2n   # ideal flow into line A (out of B)
        nA, nB, rA, rB, kA, kB = line_pressures(p, pA, pB, qA, L1 + L2)
        dpn, relief_open = line_losses(a, h, d, p, pA, pB, nA, nB, rA, rB, kA, kB, L1, L2, qA, dp,
                                       b1, b2, w1m, w2m)
        fas, cut, xi1, b1n, b2n = speed_controller(k, d, p, s, wE, wref, v, vstar, err, reset, free,
                                                   G, b1, b2)
        ie1, wf1, thr1 = engine_controller(p, s, wE, wref, thr)
        trel, ttrk, tovl, droop, ended = monitoring(a, d, p, s, on, t, wE, wE1, wref, thr, err,
                                                    aw1, aw2, relief_open)
        tcurve_brake = where(brake_curve, Tcurve, Tcurve - Tf)
        load = (Tcomb - Tf) / mx(tcurve_brake, 1.0)
        fuel_rate = energies_and_fuel(a, h, p, fuel, PE, Pwork, Pwnet, Pbrake, Proad, Tcomb, Tf,
                                      wEm, err)
        extremes(a, h, k, on, err, adp, aw1, aw2, load, wE1, nA, nB, relief_open, cut, droop, fas,
                 w1, w2)
        write_outputs(o, v1 * u[U.DIR], b1, b2, dpn, wE1, PE, Pwnet, T2, thr, Pbrake, nA, nB, T1,
                      Tcomb - Tf, fuel_rate, Pwork, wref)
        o[O.W1] = w1m   # the units' signed speeds at the step's middle
        o[O.W2] = w2m
        new_state(s, on, ended, wE1, v1, nA, nB, b1n, b2n, thr1, ie1, wf1, xi1, abs1n, abs2n,
                  sup1n, sup2n, eGn, trel, tovl, ttrk, TW / r, slip1)

    return step
# fmt: on
