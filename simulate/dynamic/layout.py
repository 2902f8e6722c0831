"""The array layouts of the dynamic model, each written once.

The time loops work on plain float arrays so that the same physics runs as numpy and compiled
by numba. Each array's columns are named in one table below; the table gives the index of
every column as an attribute (``S.WE`` is the state's engine-speed column), the column count
(``len(S)``) and, through :func:`pack`, the packing of values given by name. The model, the
numpy reference, the compiled kernel and the result tables all read these tables (numba freezes
them as constants at compile time).

The arrays, with the designs as rows (the numpy reference works on their transposes):

* ``D`` design constants, ``(n, len(D))``; ``K`` each design's kinematics per gearbox range,
  ``(n, gears, len(K))``; ``P`` shared parameters, ``(len(P),)``;
* ``U`` inputs per time step, the same for every design, ``(steps, len(U))``; the engine set
  speed, which may differ between designs, is a schedule per design and cycle interval
  ``(n, intervals)`` read at each step through :class:`.inputs.ScheduleSteps`;
* ``S`` states, ``(n, len(S))``; ``A`` accumulators (energies, maxima, first times of the
  reasons), ``(n, len(A))``; ``O`` one step's outputs (traces), ``(len(O),)`` per design.
"""

from __future__ import annotations

from collections import namedtuple
from collections.abc import Mapping

import numpy as np

from pstopt.simulate.pointsolve import LOSS_NAMES


def columns(kind: str, table: str):
    """The column indices of a table of lines ``NAME[, NAME...]  description``, in order.

    Returns a named tuple whose field ``NAME`` holds ``NAME``'s index (0, 1, ...); its class's
    docstring is the table.
    """
    names = []
    for line in table.strip().splitlines():
        head, _, _ = line.strip().partition("  ")
        names += [name.strip() for name in head.split(",")]
    cls = namedtuple(kind, names)
    cls.__doc__ = f"Columns of the {kind} array (index = position):\n{table}"
    return cls(*range(len(names)))


def pack(
    layout, values: Mapping, *, rows: int | None = None, fill: float | None = None
) -> np.ndarray:
    """A float array whose last axis follows ``layout``, from values given by column name.

    Each value is a scalar or one entry per row (``rows`` rows; none: a 1-D array). Every
    column must be given unless ``fill`` is (the others then hold it); an unknown name is an
    error.
    """
    names = layout._fields
    unknown = sorted(set(values) - set(names))
    missing = [name for name in names if name not in values] if fill is None else []
    if unknown or missing:
        raise KeyError(f"{type(layout).__name__}: unknown columns {unknown}, missing {missing}")
    shape = (len(names),) if rows is None else (rows, len(names))
    out = np.full(shape, np.nan if fill is None else fill)
    for name, value in values.items():
        out[..., getattr(layout, name)] = value
    return out


#: Wilson loss terms per unit, in the order :func:`pstopt.simulate.losses.wilson_terms` returns
#: them: viscous [N m s], Coulomb [N m/Pa] and hydrodynamic [N m s^2] torque; laminar
#: [m^3/(s Pa)] and compressibility [m^3/(rad Pa)] leakage.
WILSON_TERMS = ("CV", "CF", "CH", "CS", "CB")

D = columns(
    "Design",
    """
    D1     Unit 1 displacement d_1 [m^3/rad]
    D2     Unit 2 displacement d_2 [m^3/rad]
    CV1, CF1, CH1, CS1, CB1  Unit 1's Wilson loss terms (WILSON_TERMS)
    CV2, CF2, CH2, CS2, CB2  Unit 2's Wilson terms
    J1     Unit 1 rotating-group inertia [kg m^2]
    J2     Unit 2 rotating-group inertia [kg m^2]
    WDES   highest set speed of the design's schedule (paper: its own speed), the service brakes' overspeed reference [rad/s]
    MAX1   Unit 1 maximum speed [rad/s]
    MAX2   Unit 2 maximum speed [rad/s]
""",
)

K = columns(
    "Kinematics",
    """
    KA1, KB1  Unit 1 speed n_1 = KA1 n_E + KB1 n_O (pstopt.kinematics) [-]
    KA2, KB2  Unit 2 speed n_2 = KA2 n_E + KB2 n_O [-]
    MA1, MB1  speed of the planetary member Unit 1 hangs on (0 if none) [-]
    MA2, MB2  ... Unit 2's [-]
    JM1    inertia of Unit 1's planetary member with its side of the split gear (0 if none) [kg m^2]
    JM2    ... Unit 2's (0 if none, or the member is Unit 1's) [kg m^2]
    ETL1   efficiency of Unit 1's fixed gear (split gear 1; 1 if on its shaft) [-]
    ETL2   ... Unit 2's [-]
    ETP1   planetary efficiency charged on Unit 1's engine share (1 if not on a planetary) [-]
    ETP2   ... Unit 2's [-]
    X2SIDE  sign of Unit 2's displacement command at standstill (its over-centre side is the other) [-]
    MODE   the layout's index within the design's architecture (a change is a mode change) [-]
""",
)

P = columns(
    "Shared",
    """
    JE     engine inertia (engine file), before its output torque T_L [kg m^2]
    JIN    engine shaft: input shaft, the planetary members tied to it [kg m^2]
    JS     output shaft: gearbox input, the planetary members tied to it [kg m^2]
    JW     wheels and axle [kg m^2]
    R      rolling radius r [m]
    G      gravity [m/s^2]
    KF     engine friction, Eq. (14), T_f = KF omega_E [N m s/rad]
    CURVE_BRAKE  1 if the engine file's curve is brake torque (combustion = curve + friction)
    EKP    engine PID proportional gain [1/(rad/s)]
    EKI    engine PID integral gain [1/rad]
    EKD    engine PID derivative gain [s/rad]
    ETD    derivative filter time constant [s]
    EAW    back-calculation anti-windup time constant [s]
    SKP    speed controller proportional gain [-]
    SKI    speed controller integral gain [1/s]
    B2MAX  largest over-centre (pumping) displacement of Unit 2 [-]
    AS0    anti-stall: engine speed droop below its set speed where the output speed command starts to fall [-]
    AS1    anti-stall: droop where it has fallen to its floor [-]
    AS2    anti-stall: the floor, this fraction below the vehicle's speed [-]
    HOLD   brake force holding the vehicle at rest / (m g) [-]
    BMAX   largest brake force / (m g) [-]
    BFB    brake deceleration per speed excess [1/s]
    BDB    speed excess before braking [m/s]
    VSTOP  speed below which a zero command holds the vehicle [m/s]
    CA     line A capacitance V_A / K [m^3/Pa]
    CB     line B capacitance V_B / K [m^3/Pa]
    PR     relief setting p_r, Eq. (17) [Pa]
    KR     relief flow coefficient K_r [m^3/(s Pa)]
    PC     charge pressure p_c, Eq. (18) [Pa]
    KC     charge flow coefficient K_c [m^3/(s Pa)]
    WEPS   speed below which the sign of friction is smoothed [rad/s]
    EOS0   engine overspeed where the service brakes start [-]
    EOS1   engine overspeed where they are full [-]
    RELMAX  longest relief opening [s]
    TRKERR  speed error that counts as not following [m/s]
    TRKTIME  ... for this long [s]
    DROOP  speed droop at full throttle counted as overload [-]
    OVLTIME  ... when it lasts longer than this [s]
    ETA_G  gearbox mesh efficiency [-]
    ETA_A  axle mesh efficiency [-]
    IDLE   engine low idle [rad/s]
    DT     time step [s]
    FUEL   fuel per unit of combustion work on the Willans line [kg/J]
    MAP    1: the engine's fuel map gives the fuel (from speed and brake torque), 0: FUEL [-]
    F1     exp(-dt / t_1), Unit 1 swash plate lag over one step [-]
    F2     exp(-dt / t_2), Unit 2 swash plate lag [-]
    FTD    exp(-dt / derivative filter time constant) [-]
    FTE    exp(-dt / t_E), throttle lag [-]
""",
)

U = columns(
    "Inputs",
    """
    VC     commanded speed along the direction of travel [m/s]
    VLEAD  commanded speed lead_s ahead, not below zero [m/s]
    SIN    sine of the slope along the direction of travel [-]
    COS    cosine of the slope [-]
    R      rolling resistance coefficient [-]
    PULL   pull force [N]
    MASS   vehicle mass with cargo [kg]
    STILL  1 where the command is at rest and not accelerating
    FREE   1 while the gearbox is open for a shift
    DIR    direction of travel, +1 forward, -1 reverse
    PWORK  power the engine delivers to the work hydraulics [W]
""",
)

S = columns(
    "State",
    """
    WE     engine speed omega_E [rad/s]
    V      vehicle speed along the direction of travel [m/s]
    PA     line A pressure [Pa]
    PB     line B pressure [Pa]
    B1     Unit 1 displacement fraction beta_1 [-]
    B2     Unit 2 displacement fraction beta_2 [-]
    THR    throttle [-]
    IE     engine PID integrator [-]
    WF     filtered engine speed (PID derivative) [rad/s]
    XI     speed controller integrator [m/s]
    ABS1   1 if Unit 1 absorbed power (shaft power T_1 n_1 >= 0) in the last step, else 0
    ABS2   1 if Unit 2 absorbed power (> 0) in the last step, else 0
    SUP1   1 if the engine supplied Unit 1's share through the planetary in the last step
    SUP2   ... Unit 2's share
    EG     gearbox-and-axle efficiency factor [-]
    TREL   time the relief valve has been open [s]
    TTRK   time the speed error has been above the limit [s]
    TOVL   time the engine has been overloaded (full throttle, drooped) [s]
    ALIVE  1 while the design runs, 0 once it has ended
    FDRIVE  last step's wheel force T_W / r [N]
    SLIP   gearbox input speed above G v / r (during a shift) [rad/s]
""",
)

#: Reasons a design is infeasible, in the order of the accumulators' first-time columns.
#: The first three end a design's simulation (its state freezes; ``completed`` is False).
REASONS = (
    "engine_stalled",
    "relief_valve_open",
    "cannot_follow_cycle",
    "unit1_overspeed",
    "unit2_overspeed",
    "engine_overloaded",
)

A = columns(
    "Accumulators",
    """
    EPOS   engine output work (transmission and work hydraulics), positive part [J]
    ENEG   engine output work, negative part (absorbed) [J]
    WORK   work delivered to the work hydraulics [J]
    WPOS   wheel work net of the service brakes, positive part [J]
    WNEG   ... negative part [J]
    BRAKE  service brake work [J]
    FUEL   fuel [kg]
    L_U1T  Unit 1 torque loss [J]
    L_U1F  Unit 1 flow loss [J]
    L_U2T  Unit 2 torque loss [J]
    L_U2F  Unit 2 flow loss [J]
    L_GB   gearbox mesh loss [J]
    L_AX   axle mesh loss [J]
    L_S1   split gear 1 mesh loss [J]
    L_S2   split gear 2 mesh loss [J]
    L_PL   planetary mesh loss [J]
    L_REL  relief valve loss [J]
    L_CHG  charge/check valve loss [J]
    CHSUP  work of the charge supply at p_c [J]
    ROAD   work against rolling resistance, pull and grade [J]
    SHIFT  kinetic energy destroyed by the clutch at shifts [J]
    MISMATCH  explicit unit torque against the implicit flow (the scheme's O(dt) error) [J]
    TRK2   integral of the squared speed error [m^2/s]
    TRKMAX  largest speed error [m/s]
    MAXDP  largest |dp| [Pa]
    MAXW1  largest Unit 1 speed [rad/s]
    MAXW2  largest Unit 2 speed [rad/s]
    MAXLOAD  largest engine load (torque over the full-load curve) [-]
    MINWE  smallest engine speed [rad/s]
    RELT   time with the relief valve open [s]
    ASTIME  time the anti-stall limiter cut the output speed command [s]
    LUGTIME  time the engine lugged: full throttle, more than DROOP below its set speed [s]
    ASMIN  smallest anti-stall factor (1: never cut) [-]
    TIME   time simulated [s]
    MINP   smallest line pressure [Pa]
    RINGREV  time beyond a mechanical point (a unit on a planetary reversed, as pointsolve) [s]
    F_STALL, F_RELIEF, F_TRACK, F_OVS1, F_OVS2, F_DROOP  first time of each of REASONS [s], -1 never
""",
)
#: The first of the reasons' first-time columns (``A_FIRST + k`` is ``REASONS[k]``'s).
A_FIRST = A.F_STALL
assert len(A) - A_FIRST == len(REASONS)

#: The accumulator of each loss of :data:`pstopt.simulate.pointsolve.LOSS_NAMES`.
LOSS_COLUMNS = dict(
    zip(
        LOSS_NAMES,
        (A.L_U1T, A.L_U1F, A.L_U2T, A.L_U2F, A.L_GB, A.L_AX, A.L_S1, A.L_S2, A.L_PL),
        strict=True,
    )
)

O = columns(
    "Outputs",
    """
    V      vehicle speed, signed as the cycle's [m/s]
    B1     Unit 1 displacement fraction [-]
    B2     Unit 2 displacement fraction [-]
    DP     p_A - p_B [Pa]
    WE     engine speed [rad/s]
    PE     engine output power T_L omega_E [W]
    PW     wheel power net of the service brakes [W]
    T2     torque Unit 2 delivers to its gear [N m]
    THR    throttle [-]
    PBRAKE  service brake power [W]
    PA     line A pressure [Pa]
    PB     line B pressure [Pa]
    T1     torque driving Unit 1's shaft [N m]
    TE     engine brake torque, combustion less friction [N m]
    FUEL   fuel rate [kg/s]
    PWORK  power to the work hydraulics [W]
    WSET   engine set speed (the PID's setpoint) [rad/s]
    W1     Unit 1 speed, signed [rad/s]
    W2     Unit 2 speed, signed [rad/s]
    SPIN   power into the transmission's rotating parts, the wheels left out (the loops write its integral per interval into the trace, the change of their kinetic energy [J], as the other columns' integrals) [W]
""",
)
