"""The quasi-static operating point of any architecture at one instant, in closed form.

Written once, with the element-wise ``where`` and ``sqrt`` injected, so the same source runs as
vectorised numpy over ``(designs, steps)`` arrays (the reference) and, compiled by numba, as a
scalar kernel (:mod:`pstopt.simulate.kernel`). Only arithmetic, ``where`` and ``sqrt`` appear.
It is composed of named relations, each a small function of the same factory for both
backends (:func:`make_point_relations` returns them with ``solve_point``; numba compiles each
and the kernel calls them): the output shaft's demand, the balance coefficients, the least
output torque, the torque-balance candidates and their solve, braking, the unit torques and
the mesh and gearbox losses.

**The general form.** An architecture's kinematics (:mod:`pstopt.kinematics`) gives each
unit's speed ``w_i = a_i w_E + b_i w_O`` from the engine speed and the output (gearbox input)
speed. Signed throughout: a unit's displacement fraction x_i in [-1, 1] and its speed w_i give
its flow into the high-pressure line ``x_i D_i w_i - Q_L,i`` and the torque its shaft takes
``T_i = x_i D_i dp + sgn(w_i) T_L,i`` (Eqs. 15-18 with the losses of the loss model in their
local bilinear form in (dp, |x|), :mod:`pstopt.simulate.losses`); it pumps where x_i w_i > 0.
Flow continuity: the two flows add to zero. The mechanical network delivers
``T_O = -(b_1 phi_1 T_1 + b_2 phi_2 T_2)`` to the output and loads the engine with
``T_E = sum_i a_i phi_i T_i psi_i``, where phi_i is the efficiency of the unit's fixed gear
(split gear i; divided where power flows into the unit, multiplied where it flows out) and
psi_i the planetary efficiency, charged at the engine shaft as in the paper's Eq. (22)
(T_C = (T_S + T_R)/eta_o), by the direction of that share's power, for a unit on a planetary.

**Control** (the paper's Section 4.4, generalised): one unit at full displacement, the other
setting the ratio. For the HST and the paper's PST this is the sequence Unit 1 strokes with
Unit 2 full (mode A), then Unit 2 de-strokes with Unit 1 full (mode B), then Unit 2 over
centre (mode C, also beyond the full mechanical point where the ring reverses and Unit 1
motors). In general every candidate -- which unit is full, whether it pumps or motors, on
which side of centre the other sits -- is one quadratic in dp (the torque balance and flow
continuity are both affine in the free x with coefficients affine in dp); the point is the
candidate with the least dp whose root is admissible (dp >= 0, |x| <= 1) and whose power
directions through the gears are those its efficiencies assumed (a second pass with the
directions found where the first pass's were wrong: at low dp a unit's drag can exceed its
hydraulic torque). Least dp is least loss, the choice a controller makes where several
settings hold (beyond a mechanical point, where power recirculates); elsewhere one holds and
the choice is the paper's sequence. Below the least output torque (the drag of the units reacting on the
output at dp = 0) the transmission idles and the brakes make up the difference.
**Braking**: the same candidates with the braking torque; where the engine cannot absorb it
(more than its drag torque, Eq. 14) the transmission brakes as hard as the drag allows and the
service brakes take the rest; where neither holds, the transmission idles (zero demand).
"""

from __future__ import annotations

from types import SimpleNamespace


#: Rounding allowed in the sign of a torque that decides the direction of a mesh's power. [N m]
TORQUE_SLACK = 1e-9
#: Candidates (which unit is full, its role, the side of centre of the other): (unit 2 full?,
#: full unit's role +1 pump / -1 motor, free unit's side +1 pumping / -1 motoring), in the
#: order ties are broken: the paper PST's modes A (Unit 2 full motoring, Unit 1 strokes) and
#: its braking mirror, B (Unit 1 full, Unit 2 de-strokes) and its mirror, C (Unit 2 over
#: centre), and Unit 2 full pumping with Unit 1 pumping (leakage at a standing unit). Both
#: units motoring never holds (both take flow from the high line; leakage only adds to it).
CANDIDATES = (
    (True, -1.0, 1.0),
    (True, 1.0, -1.0),
    (False, 1.0, -1.0),
    (False, -1.0, 1.0),
    (False, 1.0, 1.0),
    (True, 1.0, 1.0),
)
N_CANDIDATES = len(CANDIDATES)


def _make_unit_relations(where, sqrt, jit):
    """One unit's shaft torque (Eq. 15), its bounds, and the quadratic in dp that flow
    continuity and a torque balance give together: ``(quadratic_mode, torque, torque_span)``."""

    @jit
    def quadratic_mode(coefficients):
        """Solve x = N/M with x G = F for dp, N, M, G, F affine in dp: (N G = F M).

        ``coefficients`` = (n0, n1, m0, m1, g0, g1, f0, f1, sign) with N = n0 + n1 p etc.
        Returns the smallest dp >= 0 with 0 <= sign * x <= 1, the x there, and whether such a
        root exists. x comes from the torque balance (N/M), or from the flow (F/G) where the
        free unit's torque does not enter the balance (M = 0).
        """
        n0, n1, m0, m1, g0, g1, f0, f1, sign = coefficients
        a = n1 * g1 - f1 * m1
        b = n0 * g1 + n1 * g0 - f0 * m1 - f1 * m0
        c = n0 * g0 - f0 * m0
        disc = b * b - 4.0 * a * c
        real = disc >= 0.0
        root = sqrt(where(real, disc, 0.0))
        q = -0.5 * (b + where(b >= 0.0, root, -root))
        q = where(q == 0.0, -1e-300, q)
        a_safe = where(a == 0.0, 1e-300, a)
        r1 = q / a_safe
        r2 = c / q
        lo = where(r1 < r2, r1, r2)
        hi = where(r1 < r2, r2, r1)
        torque_x = (m0 != 0.0) | (m1 != 0.0)
        m_lo = where(torque_x, m0 + m1 * lo, g0 + g1 * lo)
        m_hi = where(torque_x, m0 + m1 * hi, g0 + g1 * hi)
        x_lo = where(torque_x, n0 + n1 * lo, f0 + f1 * lo) / where(m_lo == 0.0, 1e-300, m_lo)
        x_hi = where(torque_x, n0 + n1 * hi, f0 + f1 * hi) / where(m_hi == 0.0, 1e-300, m_hi)
        ok_lo = real & (lo >= 0.0) & (m_lo != 0.0) & (sign * x_lo >= 0.0) & (sign * x_lo <= 1.0)
        ok_hi = real & (hi >= 0.0) & (m_hi != 0.0) & (sign * x_hi >= 0.0) & (sign * x_hi <= 1.0)
        p = where(ok_lo, lo, hi)
        x = where(ok_lo, x_lo, x_hi)
        return p, x, ok_lo | ok_hi

    @jit
    def torque(x, d, p, s, loss):
        """The torque a unit's shaft takes, T = x D dp + sgn(w) T_L(dp, |x|). [N m]"""
        t0, tp, tx, txp = loss[0], loss[1], loss[2], loss[3]
        x_abs = where(x < 0.0, -x, x)
        return x * d * p + s * (t0 + tp * p + tx * x_abs + txp * x_abs * p)

    @jit
    def torque_span(x_lo, x_hi, d, p_max, s, loss, ca, cd):
        """Bounds of c T over x in [x_lo, x_hi], dp in [0, p_max] and either power direction
        (c = ca or cd, one sign): T = x D dp + sgn(w) T_L with 0 <= T_L <= its value at
        |x| = 1, dp = p_max."""
        h_lo = min(min(x_lo * d * p_max, x_hi * d * p_max), 0.0)
        h_hi = max(max(x_lo * d * p_max, x_hi * d * p_max), 0.0)
        t_l = loss[0] + loss[2] + (loss[1] + loss[3]) * p_max
        t_lo = h_lo + min(s * t_l, 0.0)
        t_hi = h_hi + max(s * t_l, 0.0)
        c_lo = min(ca, cd)
        c_hi = max(ca, cd)
        a = c_lo * t_lo
        b = c_lo * t_hi
        c = c_hi * t_lo
        e = c_hi * t_hi
        return min(min(a, b), min(c, e)), max(max(a, b), max(c, e))

    return quadratic_mode, torque, torque_span


def _make_candidate(where, jit, quadratic_mode):
    """``candidate``: one candidate's dp and displacements from the torque balance and flow
    continuity (Eqs. 15-16 at steady state) with one unit at full displacement."""

    @jit
    def candidate(
        full2, role, side, absorb1, absorb2, c1a, c1d, c2a, c2d, rhs, d1, d2, w1, w2, s1, s2, l1, l2
    ):
        """One candidate of the balance sum_i c_i T_i = rhs with flow continuity.

        ``absorb1``/``absorb2`` (bool) are the assumed power directions (the shaft drives the
        unit), which pick each unit's coefficient ``c_ia`` (absorbing) or ``c_id``.
        Returns dp, x1, x2 and whether the root is admissible.
        """
        dk = where(full2, d2, d1)
        dj = where(full2, d1, d2)
        wk = where(full2, w2, w1)
        wj = where(full2, w1, w2)
        sk = where(full2, s2, s1)
        sj = where(full2, s1, s2)
        ck = where(full2, where(absorb2, c2a, c2d), where(absorb1, c1a, c1d))
        cj = where(full2, where(absorb1, c1a, c1d), where(absorb2, c2a, c2d))
        t0k = where(full2, l2[0], l1[0])
        tpk = where(full2, l2[1], l1[1])
        txk = where(full2, l2[2], l1[2])
        txpk = where(full2, l2[3], l1[3])
        q0k = where(full2, l2[4], l1[4])
        qpk = where(full2, l2[5], l1[5])
        qxk = where(full2, l2[6], l1[6])
        qxpk = where(full2, l2[7], l1[7])
        t0j = where(full2, l1[0], l2[0])
        tpj = where(full2, l1[1], l2[1])
        txj = where(full2, l1[2], l2[2])
        txpj = where(full2, l1[3], l2[3])
        q0j = where(full2, l1[4], l2[4])
        qpj = where(full2, l1[5], l2[5])
        qxj = where(full2, l1[6], l2[6])
        qxpj = where(full2, l1[7], l2[7])
        xk = role * sk  # the full unit's signed displacement
        rho = side * sj  # the sign of the free unit's x
        # Full unit: T_k = alpha + beta p; free unit: T_j = x (g0 + g1 p) + delta0 + delta1 p.
        alpha = sk * (t0k + txk)
        beta = xk * dk + sk * (tpk + txpk)
        gam0 = sj * rho * txj
        gam1 = dj + sj * rho * txpj
        n0 = rhs - cj * sj * t0j - ck * alpha
        n1 = -cj * sj * tpj - ck * beta
        m0 = cj * gam0
        m1 = cj * gam1
        g0 = dj * wj - rho * qxj
        g1 = -rho * qxpj
        f0 = q0j + q0k + qxk - xk * dk * wk
        f1 = qpj + qpk + qxpk
        p, xj, ok = quadratic_mode((n0, n1, m0, m1, g0, g1, f0, f1, rho))
        x1 = where(full2, xj, xk)
        x2 = where(full2, xk, xj)
        return p, x1, x2, ok

    return candidate


def _make_screening(jit, torque_span):
    """The scalar kernel's shortcuts through the candidates: ``(may_hold, unit_may_hold,
    predicted)``."""

    @jit
    def may_hold(full2, role, side, p_max, c1a, c1d, c2a, c2d, rhs, d1, d2, w1, w2, s1, s2, l1, l2):
        """Whether a candidate can have a root at some dp in [0, p_max], whatever the power
        directions: flow continuity must let its free x reach its side of centre (x = F/G is
        monotone in dp where the affine G keeps its sign), and the torque balance's bounds
        over the box of dp, x and both directions must contain rhs. A necessary condition:
        the scalar kernel skips candidates that fail it once it holds a root at p_max."""
        dk = d2 if full2 else d1
        dj = d1 if full2 else d2
        wk = w2 if full2 else w1
        wj = w1 if full2 else w2
        sk = s2 if full2 else s1
        sj = s1 if full2 else s2
        lk = l2 if full2 else l1
        lj = l1 if full2 else l2
        rho = side * sj
        xk = role * sk
        g0 = dj * wj - rho * lj[6]
        g1 = -rho * lj[7]
        f0 = lj[4] + lk[4] + lk[6] - xk * dk * wk
        f1 = lj[5] + lk[5] + lk[7]
        g_end = g0 + g1 * p_max
        if g0 != 0.0 and g_end != 0.0 and (g0 > 0.0) == (g_end > 0.0):
            x0 = rho * f0 / g0
            x1 = rho * (f0 + f1 * p_max) / g_end
            if max(x0, x1) < -1e-12 or min(x0, x1) > 1.0 + 1e-12:
                return False
        xj_lo = min(rho, 0.0)
        xj_hi = max(rho, 0.0)
        if full2:
            lo1, hi1 = torque_span(xj_lo, xj_hi, d1, p_max, s1, l1, c1a, c1d)
            lo2, hi2 = torque_span(xk, xk, d2, p_max, s2, l2, c2a, c2d)
        else:
            lo1, hi1 = torque_span(xk, xk, d1, p_max, s1, l1, c1a, c1d)
            lo2, hi2 = torque_span(xj_lo, xj_hi, d2, p_max, s2, l2, c2a, c2d)
        slack = 1e-9 * (abs(lo1) + abs(hi1) + abs(lo2) + abs(hi2)) + TORQUE_SLACK
        return lo1 + lo2 - slack <= rhs <= hi1 + hi2 + slack

    @jit
    def unit_may_hold(full2, p_max, d1, d2, w1, w2, s1, s2, l1, l2):
        """Whether flow continuity lets any candidate with unit 2 (``full2``), else unit 1, at
        full displacement reach |x| <= 1 with the other unit at some dp in [0, p_max]: the free
        x is F/G (:func:`may_hold`), and |F| >= D_k |w_k| - |q0_j + q0_k + qx_k| -
        |qp_j + qp_k + qxp_k| p_max, |G| <= D_j |w_j| + |qx_j| + |qxp_j| p_max whatever the
        roles and sides. One test for the three candidates of a unit: the kernel screens the
        unit the lossless solution does not put at full (:func:`predicted`) with it before
        screening each of its candidates."""
        dk = d2 if full2 else d1
        dj = d1 if full2 else d2
        wk = w2 if full2 else w1
        wj = w1 if full2 else w2
        lk = l2 if full2 else l1
        lj = l1 if full2 else l2
        f_lo = dk * abs(wk) - abs(lj[4] + lk[4] + lk[6]) - abs(lj[5] + lk[5] + lk[7]) * p_max
        g_hi = dj * abs(wj) + abs(lj[6]) + abs(lj[7]) * p_max
        return f_lo <= (1.0 + 1e-9) * g_hi

    @jit
    def predicted(c1a, c2a, rhs, d1, d2, w1, w2, s1, s2):
        """Index in :data:`CANDIDATES` of the lossless solution's candidate: the unit with the
        smaller flow capacity D |w| at full, its role from the torque balance's sign."""
        full2 = d2 * w2 * s2 <= d1 * w1 * s1
        ck = c2a if full2 else c1a
        cj = c1a if full2 else c2a
        wk = w2 if full2 else w1
        wj = w1 if full2 else w2
        sk = s2 if full2 else s1
        denom = ck * sk - cj * wk * sk / (wj if wj != 0.0 else 1e-300)
        role = 1.0 if rhs * denom > 0.0 else -1.0
        for index in range(N_CANDIDATES):
            f2, r, side = CANDIDATES[index]
            if f2 == full2 and r == role and side == -role:
                return index
        return 0

    return may_hold, unit_may_hold, predicted


# A compiled kernel's flat scalar argument lists, kept packed by hand: one argument a line
# would take it past 130 lines, and a split is 2-6 times slower in numba (measured).
# fmt: off
def _make_balance_solver(where, jit, branching, candidate, torque, may_hold, unit_may_hold,
                         predicted):
    """``solve_balance``: the candidate of a torque balance with the least dp."""

    @jit
    def solve_balance(c1a, c1d, c2a, c2d, rhs, d1, d2, w1, w2, s1, s2, l1, l2):
        """The admissible candidate of sum_i c_i T_i = rhs with the least dp (ties: the order
        of :data:`CANDIDATES`). Each is solved with the power directions of the units'
        hydraulic roles and, where its root exists but those do not hold there, again with the
        directions found at that root.

        Returns dp, x1, x2, whether unit 1 and unit 2 absorb power, and whether any candidate
        holds (dp = 0 and x = 0 where none does).
        """
        best_p = 0.0 * rhs + 1e300
        best_x1 = 0.0 * rhs
        best_x2 = 0.0 * rhs
        best_a1 = rhs != rhs     # all False (same shape as rhs)
        best_a2 = rhs != rhs
        found = rhs != rhs
        first = 0
        best_index = N_CANDIDATES
        other_screened = False   # the other unit's three candidates screened at once
        other_may_hold = True
        if branching:
            first = predicted(c1a, c2a, rhs, d1, d2, w1, w2, s1, s2)
        for step in range(N_CANDIDATES):
            index = step
            if branching:  # the predicted candidate first, then the others in order
                index = first if step == 0 else (step - 1 if step - 1 < first else step)
            full2, role, side = CANDIDATES[index]
            if branching and found:
                if full2 != CANDIDATES[first][0]:
                    if not other_screened:   # at this best_p: valid for any smaller one
                        other_may_hold = unit_may_hold(full2, best_p, d1, d2, w1, w2, s1, s2,
                                                       l1, l2)
                        other_screened = True
                    if not other_may_hold:
                        continue
                if not may_hold(full2, role, side, best_p, c1a, c1d, c2a, c2d, rhs,
                                d1, d2, w1, w2, s1, s2, l1, l2):
                    continue
            # Pass 1: power directions from the hydraulic roles (a pump absorbs).
            absorb1 = where(full2, side > 0.0, role > 0.0) | (rhs != rhs)   # (shaped like rhs)
            absorb2 = where(full2, role > 0.0, side > 0.0) | (rhs != rhs)
            p, x1, x2, ok = candidate(full2, role, side, absorb1, absorb2, c1a, c1d, c2a, c2d,
                                      rhs, d1, d2, w1, w2, s1, s2, l1, l2)
            t1 = torque(x1, d1, p, s1, l1)
            t2 = torque(x2, d2, p, s2, l2)
            fits1 = where(absorb1, t1 * s1 >= -TORQUE_SLACK, t1 * s1 <= TORQUE_SLACK)
            fits2 = where(absorb2, t2 * s2 >= -TORQUE_SLACK, t2 * s2 <= TORQUE_SLACK)
            good = ok & fits1 & fits2
            again = ok & where(good, False, True)
            if branching:
                if not ok:
                    continue
            if branching and good:
                p2, x1b, x2b, absorb1b, absorb2b, good2 = p, x1, x2, absorb1, absorb2, False
            elif not branching and not again.any():   # numpy: no element needs a second pass
                p2, x1b, x2b, absorb1b, absorb2b, good2 = p, x1, x2, absorb1, absorb2, again
            else:
                # Pass 2: the directions found at the first root.
                absorb1b = where(fits1, absorb1, t1 * s1 > 0.0)
                absorb2b = where(fits2, absorb2, t2 * s2 > 0.0)
                p2, x1b, x2b, ok2 = candidate(full2, role, side, absorb1b, absorb2b, c1a, c1d,
                                              c2a, c2d, rhs, d1, d2, w1, w2, s1, s2, l1, l2)
                t1b = torque(x1b, d1, p2, s1, l1)
                t2b = torque(x2b, d2, p2, s2, l2)
                good2 = (again & ok2
                         & where(absorb1b, t1b * s1 >= -TORQUE_SLACK, t1b * s1 <= TORQUE_SLACK)
                         & where(absorb2b, t2b * s2 >= -TORQUE_SLACK, t2b * s2 <= TORQUE_SLACK))
            p = where(good, p, p2)
            take = (good | good2) & (p < best_p)
            if branching:   # a tie keeps the candidate earlier in CANDIDATES' order
                take = take or ((good or good2) and p == best_p and index < best_index)
                if take:
                    best_index = index
            best_p = where(take, p, best_p)
            best_x1 = where(take, where(good, x1, x1b), best_x1)
            best_x2 = where(take, where(good, x2, x2b), best_x2)
            best_a1 = where(take, where(good, absorb1, absorb1b), best_a1)
            best_a2 = where(take, where(good, absorb2, absorb2b), best_a2)
            found = found | take
        return where(found, best_p, 0.0), best_x1, best_x2, best_a1, best_a2, found

    return solve_balance
# fmt: on


def _make_drive_relations(where, jit):
    """The output shaft's demand (Eqs. 20, 22), the balance coefficients of the mechanical
    network (Eq. 22) and the least output torque (Eqs. 15-16 at dp = 0):
    ``(shaft_demand, balance_coefficients, least_output_torque)``."""

    @jit
    def shaft_demand(wheel_torque, total_ratio, eta_gear, eta_axle, shaft_spin):
        """The output shaft's torque for a wheel torque [N m]: the wheels' through the gearbox
        and axle, T_W = i_g i_axle T_O eta_g eta_axle (Eqs. 20, 22; divided by the mesh
        efficiencies where power flows to the wheels), plus ``shaft_spin`` [N m].

        Returns the driving demand (>= 0), whether it brakes, and the braking demand (>= 0)
        [N m]."""
        # The output shaft's torque: the wheels' through the gearbox and axle (mesh efficiency
        # by power direction), plus what spins up the rotating parts.
        eta_drive = eta_gear * eta_axle
        road_shaft = (
            wheel_torque / total_ratio * where(wheel_torque > 0.0, 1.0 / eta_drive, eta_drive)
        )
        total_shaft = road_shaft + shaft_spin
        demand_shaft_torque = where(total_shaft > 0.0, total_shaft, 0.0)
        braking = total_shaft < 0.0
        brake_shaft_torque = where(braking, -total_shaft, 0.0)
        return demand_shaft_torque, braking, brake_shaft_torque

    @jit
    def balance_coefficients(
        a1, b1, a2, b2, s1, s2, eta_link1, eta_link2, eta_planet1, eta_planet2
    ):
        """Coefficients c of the output balance T_O = -(c_1 T_1 + c_2 T_2) and e of the engine
        load T_E = e_1 T_1 + e_2 T_2 (Eq. 22 generalised: T_R = T_1 / (i_1 eta_g1),
        T_C = (T_S + T_R) / eta_o), each for a unit absorbing (``a``) and delivering (``d``)
        power: ``(o1a, o1d, o2a, o2d, e1a, e1d, e2a, e2d)``. [-] (a_i, b_i [-]; s_i the sign
        of w_i)"""
        # Output balance coefficients: T_O = -(c_1 T_1 + c_2 T_2), by power direction.
        o1a, o1d = b1 / eta_link1, b1 * eta_link1
        o2a, o2d = b2 / eta_link2, b2 * eta_link2
        # Engine balance: T_E = e_1 T_1 + e_2 T_2; the planetary divides where the share's
        # power flows from the engine (sign of a_i T_i, T_i along w_i when absorbing).
        e1a = a1 / eta_link1 * where(a1 * s1 > 0.0, 1.0 / eta_planet1, eta_planet1)
        e1d = a1 * eta_link1 * where(a1 * s1 < 0.0, 1.0 / eta_planet1, eta_planet1)
        e2a = a2 / eta_link2 * where(a2 * s2 > 0.0, 1.0 / eta_planet2, eta_planet2)
        e2d = a2 * eta_link2 * where(a2 * s2 < 0.0, 1.0 / eta_planet2, eta_planet2)
        return o1a, o1d, o2a, o2d, e1a, e1d, e2a, e2d

    @jit
    def least_output_torque(d1, d2, w1, w2, s1, s2, l1, l2, o1a, o2a):
        """The least output torque [N m]: both units' drag at dp = 0 (Eq. 15), Unit 2 full
        motoring, else Unit 1 full pumping, the other's |x| from flow continuity at dp = 0
        (Eq. 16: x_1 D_1 w_1 - Q_L1 + x_2 D_2 w_2 - Q_L2 = 0). D_i [m^3/rad], w_i [rad/s],
        l_i the local loss coefficients. Returns it and the two |x| there [-]."""
        # Least output torque: both units' drag at dp = 0 (Unit 2 full motoring, else Unit 1
        # full pumping, the other's x from flow continuity at dp = 0).
        q_loss1 = l1[4] + l1[6]
        motor_net = d1 * w1 * s1 - l1[6]
        x1_idle = (d2 * w2 * s2 + l2[4] + l2[6] + l1[4]) / where(motor_net > 0.0, motor_net, 1e-300)
        pump_net = d2 * w2 * s2 + l2[6]
        x2_idle = (d1 * w1 * s1 - q_loss1 - l2[4]) / where(pump_net > 0.0, pump_net, 1e-300)
        full2_idle = x1_idle < 1.0
        x1_idle_abs = where(full2_idle, where(x1_idle > 0.0, x1_idle, 0.0), 1.0)
        x2_idle_abs = where(
            full2_idle, 1.0, where(x2_idle > 0.0, where(x2_idle < 1.0, x2_idle, 1.0), 0.0)
        )
        drag1 = l1[0] + l1[2] * x1_idle_abs
        drag2 = l2[0] + l2[2] * x2_idle_abs
        min_shaft_torque = -(o1a * s1 * drag1 + o2a * s2 * drag2)
        return min_shaft_torque, x1_idle_abs, x2_idle_abs

    return shaft_demand, balance_coefficients, least_output_torque


# A compiled kernel's flat scalar argument lists, kept packed by hand: one argument a line
# would take it past 130 lines, and a split is 2-6 times slower in numba (measured).
# fmt: off
def _make_setting(where, jit, branching, solve_balance, torque, least_output_torque,
                  drive_balance):
    """The setting for a demand: ``(braking_point, setting_for_demand)``. ``drive_balance`` is
    ``solve_balance`` for the driving demand (the kernel's copy inlined: every point solves
    it; the braking solves stay calls)."""

    @jit
    def braking_point(o1a, o1d, o2a, o2d, e1a, e1d, e2a, e2d, brake_shaft_torque, engine_drag,
                      d1, d2, w1, w2, s1, s2, l1, l2):
        """Braking the output shaft by ``brake_shaft_torque`` [N m]: the whole demand where the
        engine's load T_E = e_1 T_1 + e_2 T_2 (Eq. 22) stays within its drag ``engine_drag``
        (T_f, Eq. 14) [N m], else as much as that drag absorbs.

        Returns whether either holds, dp [Pa], x1, x2 [-], whether unit 1 and 2 absorb power,
        and the output torque delivered (<= 0) [N m]."""
        # Braking: the whole demand, then as much as the engine's drag absorbs.
        pb, x1b, x2b, ab1, ab2, okb = solve_balance(o1a, o1d, o2a, o2d, brake_shaft_torque,
                                                    d1, d2, w1, w2, s1, s2, l1, l2)
        t1b = torque(x1b, d1, pb, s1, l1)
        t2b = torque(x2b, d2, pb, s2, l2)
        engine_b = where(ab1, e1a, e1d) * t1b + where(ab2, e2a, e2d) * t2b
        whole = okb & (engine_b >= -engine_drag)
        if branching and whole:   # the engine takes it all: no limited solve needed
            pl, x1l, x2l, al1, al2, okl, braked_l = pb, x1b, x2b, ab1, ab2, False, 0.0
        else:
            pl, x1l, x2l, al1, al2, okl = solve_balance(e1a, e1d, e2a, e2d, -engine_drag,
                                                        d1, d2, w1, w2, s1, s2, l1, l2)
            t1l = torque(x1l, d1, pl, s1, l1)
            t2l = torque(x2l, d2, pl, s2, l2)
            braked_l = where(al1, o1a, o1d) * t1l + where(al2, o2a, o2d) * t2l
        limited = (okl & where(whole, False, True) & (braked_l >= 0.0)
                   & (braked_l <= brake_shaft_torque * (1.0 + 1e-12)))
        return (whole | limited, where(whole, pb, pl), where(whole, x1b, x1l),
                where(whole, x2b, x2l), where(whole, ab1, al1), where(whole, ab2, al2),
                -where(whole, brake_shaft_torque, braked_l))


    @jit
    def setting_for_demand(demand_shaft_torque, braking, brake_shaft_torque, engine_drag,
                           coefficients, d1, d2, w1, w2, s1, s2, l1, l2):
        """The setting that delivers the output shaft's demand [N m] (:func:`shaft_demand`):
        idling below the least output torque (:func:`least_output_torque`), else the torque
        balance's candidate of least dp (:func:`solve_balance`, Eqs. 15-16, 22), or braking
        (:func:`braking_point`). ``coefficients`` are :func:`balance_coefficients`'.

        Returns dp [Pa], x1, x2 [-], whether unit 1 and 2 absorb power, the output torque
        delivered [N m] and whether the setting follows the demand."""
        o1a, o1d, o2a, o2d, e1a, e1d, e2a, e2d = coefficients
        min_shaft_torque, x1_idle_abs, x2_idle_abs = least_output_torque(
            d1, d2, w1, w2, s1, s2, l1, l2, o1a, o2a)
        idle = (demand_shaft_torque <= min_shaft_torque) & where(braking, False, True)
        shaft_torque = where(idle, min_shaft_torque, demand_shaft_torque)

        if branching:
            brakes = braking
        else:       # numpy: only where some point brakes
            brakes = bool(braking.any())
        use_b = braking & False
        if brakes:
            held, pb, x1b, x2b, ab1, ab2, braked = braking_point(
                o1a, o1d, o2a, o2d, e1a, e1d, e2a, e2d, brake_shaft_torque, engine_drag,
                d1, d2, w1, w2, s1, s2, l1, l2)
            use_b = braking & held
        if branching and (idle or use_b):   # the driving balance's answer is not used
            p, x1, x2, absorb1, absorb2, ok = 0.0, 0.0, 0.0, False, False, False
        else:
            p, x1, x2, absorb1, absorb2, ok = drive_balance(o1a, o1d, o2a, o2d, -shaft_torque,
                                                            d1, d2, w1, w2, s1, s2, l1, l2)
        p = where(idle, 0.0, p)
        x1 = where(idle, s1 * x1_idle_abs, x1)
        x2 = where(idle, -s2 * x2_idle_abs, x2)
        absorb1 = absorb1 | idle
        absorb2 = absorb2 | idle
        valid = idle | ok
        delivered_shaft = shaft_torque
        if brakes:
            p = where(use_b, pb, p)
            x1 = where(use_b, x1b, x1)
            x2 = where(use_b, x2b, x2)
            absorb1 = where(use_b, ab1, absorb1)
            absorb2 = where(use_b, ab2, absorb2)
            delivered_shaft = where(use_b, braked, delivered_shaft)
            valid = valid | use_b
        return p, x1, x2, absorb1, absorb2, delivered_shaft, valid

    return braking_point, setting_for_demand
# fmt: on


def _make_loss_relations(where, jit):
    """The torques and losses at a solved point: ``(unit_torques, mesh_losses,
    gearbox_losses)``."""

    @jit
    def unit_torques(p, x1, x2, d1, d2, s1, s2, l1, l2):
        """Each unit's shaft torque T_i = x_i D_i dp + sgn(w_i) T_L,i (Eq. 15 at steady state)
        [N m], with its torque loss T_L,i [N m] and flow loss Q_L,i [m^3/s] (Eq. 19 in the
        local bilinear form ``l_i``) at dp [Pa] and x_i [-]: ``(t1, t2, torque_loss1,
        torque_loss2, flow_loss1, flow_loss2)``."""
        x1_abs = where(x1 < 0.0, -x1, x1)
        x2_abs = where(x2 < 0.0, -x2, x2)
        torque_loss1 = l1[0] + l1[1] * p + l1[2] * x1_abs + l1[3] * x1_abs * p
        torque_loss2 = l2[0] + l2[1] * p + l2[2] * x2_abs + l2[3] * x2_abs * p
        flow_loss1 = l1[4] + l1[5] * p + l1[6] * x1_abs + l1[7] * x1_abs * p
        flow_loss2 = l2[4] + l2[5] * p + l2[6] * x2_abs + l2[7] * x2_abs * p
        t1 = x1 * d1 * p + s1 * torque_loss1
        t2 = x2 * d2 * p + s2 * torque_loss2
        return t1, t2, torque_loss1, torque_loss2, flow_loss1, flow_loss2

    @jit
    def mesh_losses(
        t1,
        t2,
        w1,
        w2,
        a1,
        a2,
        absorb1,
        absorb2,
        eta_link1,
        eta_link2,
        eta_planet1,
        eta_planet2,
        engine_speed,
    ):
        """The engine's load torque T_E = sum_i a_i phi_i T_i psi_i (Eq. 22 generalised) [N m]
        and the split gears' and the planetary's losses [W], from the unit torques T_i [N m],
        speeds w_i [rad/s] and power directions: ``(engine_torque, loss_split1, loss_split2,
        loss_planet)``."""
        power1 = t1 * w1
        power2 = t2 * w2
        loss_split1 = where(absorb1, power1 * (1.0 / eta_link1 - 1.0), -power1 * (1.0 - eta_link1))
        loss_split2 = where(absorb2, power2 * (1.0 / eta_link2 - 1.0), -power2 * (1.0 - eta_link2))
        share1 = a1 * where(absorb1, 1.0 / eta_link1, eta_link1) * t1
        share2 = a2 * where(absorb2, 1.0 / eta_link2, eta_link2) * t2
        engine_share1 = share1 * where(share1 > 0.0, 1.0 / eta_planet1, eta_planet1)
        engine_share2 = share2 * where(share2 > 0.0, 1.0 / eta_planet2, eta_planet2)
        engine_torque = engine_share1 + engine_share2
        # The planetary's loss at the engine shaft: the engine gives more, or receives less,
        # than the lossless share: T_E - sum(share) either way. [W]
        loss_planet = (engine_share1 - share1 + engine_share2 - share2) * engine_speed
        return engine_torque, loss_split1, loss_split2, loss_planet

    @jit
    def gearbox_losses(gear_shaft, shaft_speed, total_ratio, eta_gear, eta_axle):
        """The wheel torque T_W = i_g i_axle T eta_g eta_axle (Eqs. 20, 22; divided where the
        wheels drive) [N m] for the torque entering the gearbox ``gear_shaft`` [N m] at
        ``shaft_speed`` [rad/s], and the gearbox's and axle's losses [W]:
        ``(delivered_wheel_torque, loss_gearbox, loss_axle)``."""
        shaft_power = gear_shaft * shaft_speed
        loss_gearbox = where(
            gear_shaft >= 0.0, shaft_power * (1.0 - eta_gear), -shaft_power * (1.0 / eta_gear - 1.0)
        )
        loss_axle = where(
            gear_shaft >= 0.0,
            shaft_power * eta_gear * (1.0 - eta_axle),
            -shaft_power / eta_gear * (1.0 / eta_axle - 1.0),
        )
        delivered_wheel_torque = where(
            gear_shaft >= 0.0,
            gear_shaft * total_ratio * eta_gear * eta_axle,
            gear_shaft * total_ratio / (eta_gear * eta_axle),
        )
        return delivered_wheel_torque, loss_gearbox, loss_axle

    return unit_torques, mesh_losses, gearbox_losses


def _make_point_state(where, jit, local_losses, shaft_demand, balance_coefficients):
    """``point_state``: what every candidate of a point shares (the demand, the unit speeds,
    the local losses, the balance coefficients)."""

    @jit
    def point_state(
        wheel_torque,
        wheel_speed,
        total_ratio,
        engine_speed,
        a1,
        b1,
        a2,
        b2,
        loss1,
        loss2,
        eta_link1,
        eta_link2,
        eta_planet1,
        eta_planet2,
        eta_gear,
        eta_axle,
        shaft_spin,
        dp_guess,
        x1_guess,
        x2_guess,
    ):
        """The output shaft's speed [rad/s] and demand (:func:`shaft_demand`), the units'
        speeds w_i = a_i w_E + b_i w_O [rad/s] and their signs, whether one runs beyond a
        mechanical point, the local loss coefficients of each (``local_losses``, Eq. 19) and
        the balance coefficients (Eq. 22, :func:`balance_coefficients`), as ``solve_point``
        takes its arguments: ``(shaft_speed, demand_shaft_torque, braking,
        brake_shaft_torque, w1, w2, s1, s2, beyond, l1, l2, coefficients)``."""
        shaft_speed = total_ratio * wheel_speed  # gearbox input (output of the transmission)
        demand_shaft_torque, braking, brake_shaft_torque = shaft_demand(
            wheel_torque, total_ratio, eta_gear, eta_axle, shaft_spin
        )
        w1 = a1 * engine_speed + b1 * shaft_speed
        w2 = a2 * engine_speed + b2 * shaft_speed
        s1 = where(w1 < 0.0, -1.0, 1.0)
        s2 = where(w2 < 0.0, -1.0, 1.0)
        beyond = ((a1 * w1 < 0.0) & (b1 != 0.0)) | ((a2 * w2 < 0.0) & (b2 != 0.0))
        l1 = local_losses(loss1, s1 * w1, dp_guess, x1_guess)
        l2 = local_losses(loss2, s2 * w2, dp_guess, x2_guess)
        coefficients = balance_coefficients(
            a1, b1, a2, b2, s1, s2, eta_link1, eta_link2, eta_planet1, eta_planet2
        )
        return (
            shaft_speed,
            demand_shaft_torque,
            braking,
            brake_shaft_torque,
            w1,
            w2,
            s1,
            s2,
            beyond,
            l1,
            l2,
            coefficients,
        )

    return point_state


# A compiled kernel's flat scalar argument lists, kept packed by hand: one argument a line
# would take it past 130 lines, and a split is 2-6 times slower in numba (measured).
# fmt: off
def _make_solve_point(jit, r):
    """``solve_point`` composed of the relations of ``r`` (:func:`make_point_relations`)."""
    point_state, setting_for_demand = r.point_state, r.setting_for_demand
    unit_torques, mesh_losses, gearbox_losses = r.unit_torques, r.mesh_losses, r.gearbox_losses

    @jit
    def solve_point(wheel_torque, wheel_speed, total_ratio, engine_speed, a1, b1, a2, b2,
                    d1, d2, loss1, loss2, eta_link1, eta_link2, eta_planet1, eta_planet2,
                    eta_gear, eta_axle, engine_drag, shaft_spin, dp_guess, x1_guess, x2_guess):
        """Operating point for a wheel demand (HST Eqs. 20-21, PST Eqs. 6, 22-23, generalised).

        Parameters
        ----------
        wheel_torque, wheel_speed : torque the wheels demand [N m] (negative: braking) and wheel
            speed [rad/s].
        total_ratio : gearbox ratio times axle ratio, i_g i_axle. [-]
        engine_speed : engine speed. [rad/s]
        a1, b1, a2, b2 : the units' speed coefficients, w_i = a_i w_E + b_i w_O. [-]
        d1, d2 : unit displacements per radian. [m^3/rad]
        loss1, loss2 : each unit's loss-model parameters, as ``local_losses`` takes them.
        eta_link1, eta_link2 : efficiency of each unit's fixed gear (1: on its shaft). [-]
        eta_planet1, eta_planet2 : planetary efficiency charged on each unit's engine share
            (1: the unit is not on a planetary). [-]
        eta_gear, eta_axle : gearbox and axle efficiencies. [-]
        engine_drag : the torque the engine absorbs when driven, T_f of Eq. (14). [N m]
        shaft_spin : torque the output shaft needs to change the speed of the rotating parts
            (J_OO dw_O/dt, :meth:`pstopt.domain.DesignBatch.reflected_inertias`), on top of the
            wheels' through the gearbox (it passes no gearbox or axle mesh). [N m]
        dp_guess, x1_guess, x2_guess : the point the losses are linearised about (polynomial
            model only). [Pa], [-], [-]

        Returns
        -------
        tuple
            dp [Pa], beta1, beta2 (signed swash fractions; a unit pumps where beta w > 0) [-],
            unit speeds w1, w2 (signed) [rad/s], unit shaft torques T1 (into Unit 1) and T2
            (out of Unit 2) [N m], engine load torque [N m] (negative: the engine absorbs), the
            wheel torque delivered (the demand; in braking what the engine's drag allows; the
            least output torque where that is larger; without ``shaft_spin``) [N m], the losses
            as powers [W] (unit 1 torque, unit 1 flow, unit 2 torque, unit 2 flow, gearbox,
            axle, split gear 1, split gear 2, planetary), a validity flag (a displacement setting follows the demand) and
            a flag that a unit runs beyond a mechanical point (its speed reversed from its
            standstill direction: the paper PST's ring running backwards).
        """
        (shaft_speed, demand_shaft_torque, braking, brake_shaft_torque, w1, w2, s1, s2, beyond,
         l1, l2, coefficients) = point_state(
            wheel_torque, wheel_speed, total_ratio, engine_speed, a1, b1, a2, b2, loss1, loss2,
            eta_link1, eta_link2, eta_planet1, eta_planet2, eta_gear, eta_axle, shaft_spin,
            dp_guess, x1_guess, x2_guess)
        p, x1, x2, absorb1, absorb2, delivered_shaft, valid = setting_for_demand(
            demand_shaft_torque, braking, brake_shaft_torque, engine_drag, coefficients,
            d1, d2, w1, w2, s1, s2, l1, l2)

        # Torques and losses at the solution.
        t1, t2, torque_loss1, torque_loss2, flow_loss1, flow_loss2 = unit_torques(
            p, x1, x2, d1, d2, s1, s2, l1, l2)
        engine_torque, loss_split1, loss_split2, loss_planet = mesh_losses(
            t1, t2, w1, w2, a1, a2, absorb1, absorb2, eta_link1, eta_link2, eta_planet1,
            eta_planet2, engine_speed)
        gear_shaft = delivered_shaft - shaft_spin   # what enters the gearbox
        delivered_wheel_torque, loss_gearbox, loss_axle = gearbox_losses(
            gear_shaft, shaft_speed, total_ratio, eta_gear, eta_axle)
        return (p, x1, x2, w1, w2, t1, -t2, engine_torque, delivered_wheel_torque,
                torque_loss1 * s1 * w1, flow_loss1 * p, torque_loss2 * s2 * w2, flow_loss2 * p,
                loss_gearbox, loss_axle, loss_split1, loss_split2, loss_planet,
                valid, beyond)

    return solve_point
# fmt: on


def make_point_relations(where, sqrt, local_losses, jit=lambda f: f, branching=False, inline=None):
    """The closed form's relations and ``solve_point`` composed of them, built from
    element-wise ``where(cond, a, b)`` and ``sqrt``, as a namespace.

    ``local_losses(params, speed, dp_guess, x_guess)`` gives a unit's bilinear loss coefficients
    ``(t0, tp, tx, txp, q0, qp, qx, qxp)`` at a shaft speed (magnitude): exact for the Wilson
    model (the guesses are ignored), a linearisation about the guess for the paper's Eq. (19)
    polynomial (solve again from the new point until dp settles). ``jit`` compiles each inner
    function (numba's ``njit`` for the kernel, identity for numpy). ``branching`` (scalar use
    only) skips the braking solves at points that do not brake; the answer is the same.
    ``inline`` (default ``jit``) compiles every relation but ``solve_balance`` and
    ``solve_point``: numba's ``inline="always"`` puts them in their callers' bodies (the
    candidates and their screening in ``solve_balance``, the drive relations, the setting and
    the losses in ``solve_point``), and a second copy of ``solve_balance`` for the driving
    demand in ``solve_point`` (every point solves it: the call cost some 15 ns a point), while
    ``solve_point`` and the braking solves stay calls (inlining every balance makes the
    kernel take over ten minutes to compile).
    """
    inline = jit if inline is None else inline
    r = SimpleNamespace()
    r.quadratic_mode, r.torque, r.torque_span = _make_unit_relations(where, sqrt, inline)
    r.candidate = _make_candidate(where, inline, r.quadratic_mode)
    r.may_hold, r.unit_may_hold, r.predicted = _make_screening(inline, r.torque_span)
    r.solve_balance = _make_balance_solver(
        where, jit, branching, r.candidate, r.torque, r.may_hold, r.unit_may_hold, r.predicted
    )
    r.shaft_demand, r.balance_coefficients, r.least_output_torque = _make_drive_relations(
        where, inline
    )
    # the driving demand's balance inlined where ``inline`` inlines (a call costs some 15 ns a
    # point: its arguments and its tuple); the braking solves stay calls
    drive_balance = (
        r.solve_balance
        if inline is jit
        else _make_balance_solver(
            where,
            inline,
            branching,
            r.candidate,
            r.torque,
            r.may_hold,
            r.unit_may_hold,
            r.predicted,
        )
    )
    r.braking_point, r.setting_for_demand = _make_setting(
        where, inline, branching, r.solve_balance, r.torque, r.least_output_torque, drive_balance
    )
    r.unit_torques, r.mesh_losses, r.gearbox_losses = _make_loss_relations(where, inline)
    r.point_state = _make_point_state(
        where, inline, local_losses, r.shaft_demand, r.balance_coefficients
    )
    r.solve_point = _make_solve_point(jit, r)
    return r


def make_point_solver(where, sqrt, local_losses, jit=lambda f: f, branching=False, inline=None):
    """``solve_point`` of :func:`make_point_relations` (the same arguments)."""
    return make_point_relations(where, sqrt, local_losses, jit, branching, inline).solve_point


#: Names of the loss powers returned by ``solve_point``, in order. [W]
LOSS_NAMES = (
    "unit1_torque",
    "unit1_flow",
    "unit2_torque",
    "unit2_flow",
    "gearbox",
    "axle",
    "split_gear_1",
    "split_gear_2",
    "planetary",
)
