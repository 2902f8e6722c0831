"""An architecture's kinematics: every shaft speed linear in the engine and output speeds.

A layout (:class:`pstopt.domain.Layout`) ties the positions of its planetary gear sets to the
engine shaft, the output shaft (the gearbox input) or each other, and hangs each hydraulic unit
on one shaft, directly or through a fixed gear. With the engine speed n_E and the output speed
n_O given, the Willis equation of each planetary (Eq. 6 in the paper's form,
``n_s + i_o n_r = (1 + i_o) n_c``) and the ties are a square linear system; its solution gives
every unit's speed as

    n_1 = a_1 n_E + b_1 n_O,     n_2 = a_2 n_E + b_2 n_O                          [rad/s]

and, by virtual work (no mesh losses), the torques the units' shafts take, T_1 and T_2
(positive: the shaft drives the unit), load the engine with ``T_E = a_1 T_1 + a_2 T_2`` and
deliver ``T_O = -(b_1 T_1 + b_2 T_2)`` to the output. The HST is the layout without planetary
(``a = (1, 0)``, ``b = (0, 1)``); the paper's output-coupled PST has
``a_1 = (1 + i_o)/(i_o i_1)``, ``b_1 = -1/(i_o i_1)``, ``a_2 = 0``, ``b_2 = i_2`` (Eqs. 6, 22-23).

Pure numpy; the ratios may be arrays (one entry per design) and the coefficients broadcast.
"""

from __future__ import annotations

import numpy as np

from pstopt.domain import Layout, UnitLink

#: The Willis positions of a planetary: n_s + i_o n_r = (1 + i_o) n_c.
POSITIONS = ("s", "r", "c")
#: Planetary tables of a layout file, and the ratio variable each one's i_o is.
PLANETARY_RATIO = {"planetary": "planetary_ratio", "planetary_2": "planetary_ratio_2"}
#: Ratio values used to check a layout's kinematics (generic: no accidental singularity).
GENERIC_RATIOS = {
    "planetary_ratio": 2.37,
    "planetary_ratio_2": 3.11,
    "split_ratio_1": 1.29,
    "split_ratio_2": 0.83,
}


def shafts(layout: Layout) -> tuple[str, ...]:
    """Every shaft of a layout: engine, output and each planetary position (``planetary.r``)."""
    return ("engine", "output") + tuple(
        f"{p}.{x}" for p, _ in layout.planetaries for x in POSITIONS
    )


def shaft_speeds(layout: Layout, ratios: dict) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Each shaft's speed as (coefficient of n_E, coefficient of n_O). [-]

    Raises ``numpy.linalg.LinAlgError`` where the system is singular (a free or a locked
    degree of freedom: see :func:`check_layout`).
    """
    names = shafts(layout)
    index = {s: k for k, s in enumerate(names)}
    shape = np.broadcast(*[np.asarray(v, float) for v in ratios.values()]).shape if ratios else ()
    m = len(names)
    equations = 2 + sum(len(ties) + 1 for _, ties in layout.planetaries)
    if equations != m:
        raise np.linalg.LinAlgError(f"{equations} equations for {m} shafts")
    # the system (..., m, m) filled in place: each entry 0 + its coefficient, one row each
    a = np.zeros(shape + (m, m))
    rhs = np.zeros((m, 2))
    a[..., 0, 0] += 1.0  # n_engine = n_E
    rhs[0] = (1.0, 0.0)
    a[..., 1, 1] += 1.0  # n_output = n_O
    rhs[1] = (0.0, 1.0)
    eq = 2
    for name, ties in layout.planetaries:
        i_o = np.asarray(ratios[PLANETARY_RATIO[name]], float)
        for position, shaft in ties.items():
            a[..., eq, index[f"{name}.{position}"]] += 1.0
            a[..., eq, index[shaft]] += -1.0
            eq += 1
        a[..., eq, index[f"{name}.s"]] += 1.0
        a[..., eq, index[f"{name}.r"]] += i_o
        a[..., eq, index[f"{name}.c"]] += -(1.0 + i_o)
        eq += 1
    b = np.broadcast_to(rhs, a.shape[:-2] + (m, 2))
    x = np.linalg.solve(a, b)  # (..., m, 2)
    return {s: (x[..., k, 0], x[..., k, 1]) for s, k in index.items()}


def link_speed(link: UnitLink, shaft: tuple, ratios: dict) -> tuple[np.ndarray, np.ndarray]:
    """A unit's speed coefficients from its shaft's: times or divided by its gear ratio."""
    if link.ratio is None:
        return shaft
    r = np.asarray(ratios[link.ratio], float)
    return (shaft[0] * r, shaft[1] * r) if link.multiply else (shaft[0] / r, shaft[1] / r)


def unit_speed_coefficients(layout: Layout, ratios: dict) -> tuple[np.ndarray, ...]:
    """``(a1, b1, a2, b2)``: n_i = a_i n_E + b_i n_O for both units. [-]"""
    speeds = shaft_speeds(layout, ratios)
    a1, b1 = link_speed(layout.unit1, speeds[layout.unit1.shaft], ratios)
    a2, b2 = link_speed(layout.unit2, speeds[layout.unit2.shaft], ratios)
    return a1, b1, a2, b2


def on_planetary(link: UnitLink) -> bool:
    """Whether a unit hangs on a planetary position (its torque reaches the engine through it)."""
    return "." in link.shaft


def check_layout(layout: Layout) -> list[tuple[str, str]]:
    """What is wrong with a layout's kinematics, as (key, what) pairs; empty when it is sound.

    A planetary with two positions on one shaft (locked), a position neither tied nor carrying
    a unit (a free degree of freedom), a unit on an unknown shaft, a system that fixes the
    output speed to the engine's, or units that cannot vary the ratio (both speeds proportional
    to one combination of n_E and n_O).
    """
    problems = []
    names = set(shafts(layout))
    used = {layout.unit1.shaft, layout.unit2.shaft}
    for key, link in (("unit1", layout.unit1), ("unit2", layout.unit2)):
        if link.shaft not in names:
            problems.append(
                (key, f"no shaft {link.shaft!r} in this layout; shafts: {', '.join(sorted(names))}")
            )
    for name, ties in layout.planetaries:
        seen = {}
        for position, shaft in ties.items():
            if shaft not in names or shaft.startswith(f"{name}."):
                problems.append((f"{name}.{position}", f"no shaft {shaft!r} to tie to"))
            elif shaft in seen:
                problems.append(
                    (
                        f"{name}.{position}",
                        f"shaft {shaft!r} is used twice (also by "
                        f"position {seen[shaft]}): the planetary would be locked",
                    )
                )
            seen.setdefault(shaft, position)
        for position in POSITIONS:
            full = f"{name}.{position}"
            if position not in ties and full not in used:
                problems.append(
                    (
                        name,
                        f"position {position} is neither tied to a shaft nor "
                        "carries a unit: a free degree of freedom",
                    )
                )
    if problems:
        return problems
    ratios = {k: v for k, v in GENERIC_RATIOS.items()}
    try:
        a1, b1, a2, b2 = unit_speed_coefficients(layout, ratios)
    except np.linalg.LinAlgError:
        return [
            (
                "planetary",
                "the ties leave a free degree of freedom or fix the output speed to the engine's",
            )
        ]
    if abs(float(a1 * b2 - a2 * b1)) < 1e-9 * (abs(float(a1 * b2)) + abs(float(a2 * b1)) + 1e-300):
        problems.append(("unit1", "the units' speeds move together: they cannot vary the ratio"))
    return problems


def batch_kinematics(architectures, ratios: dict, n_gears: int):
    """Kinematic arrays of a batch of designs, per design and gearbox range.

    Parameters
    ----------
    architectures : sequence of Architecture
        Each design's architecture (:class:`pstopt.domain.Architecture`).
    ratios : dict of str to array, shape (n,)
        The ratio variables (NaN where a design's architecture does not use one).
    n_gears : int
        Gearbox ranges G.

    Returns
    -------
    (coefficients, link_gear, planetaries, members, carries, modes)
        ``(n, G, 4)`` speed coefficients a1, b1, a2, b2; ``(n, G, 2)`` whether each unit sits
        behind its split gear; ``(n, G, 2)`` how many planetaries each unit's engine share
        passes (0: none); ``(n, G, 4)`` the speed coefficients (a, b) of the planetary member
        each unit hangs on (Unit 1's, then Unit 2's; zero where none); ``(n, G, 2)`` whether
        that member spins with its own inertia (a unit on a planetary position; Unit 2 not
        when it shares Unit 1's member, which is counted once); ``(n, G)`` the index of the
        first range with the same layout (a change between ranges is a mode change).
    """
    n = len(architectures)
    coefficients = np.zeros((n, n_gears, 4))
    link_gear = np.zeros((n, n_gears, 2), bool)
    planetaries = np.zeros((n, n_gears, 2), np.int64)
    members = np.zeros((n, n_gears, 4))
    carries = np.zeros((n, n_gears, 2), bool)
    modes = np.zeros((n, n_gears), np.int64)
    groups: dict[str, list[int]] = {}
    by_name = {}
    for k, arch in enumerate(architectures):  # grouping designs by architecture, not solving
        groups.setdefault(arch.name, []).append(k)
        by_name[arch.name] = arch
    for name, rows in groups.items():
        arch, rows = by_name[name], np.asarray(rows)
        layouts = [arch.layout(gear) for gear in range(n_gears)]
        for gear in range(n_gears):
            layout = layouts[gear]
            modes[rows, gear] = layouts.index(layout)
            used = {PLANETARY_RATIO[p] for p, _ in layout.planetaries}
            used |= {link.ratio for link in (layout.unit1, layout.unit2) if link.ratio}
            values = {v: np.asarray(ratios[v], float)[rows] for v in used}
            speeds = shaft_speeds(layout, values)
            a1, b1 = link_speed(layout.unit1, speeds[layout.unit1.shaft], values)
            a2, b2 = link_speed(layout.unit2, speeds[layout.unit2.shaft], values)
            coefficients[rows, gear] = np.stack(np.broadcast_arrays(a1, b1, a2, b2), axis=-1)
            count = len(layout.planetaries)
            for u, link in enumerate((layout.unit1, layout.unit2)):
                link_gear[rows, gear, u] = link.ratio is not None
                planetaries[rows, gear, u] = count if on_planetary(link) else 0
                shared = u == 1 and link.shaft == layout.unit1.shaft
                if on_planetary(link) and not shared:
                    am, bm = speeds[link.shaft]
                    members[rows, gear, 2 * u] = am
                    members[rows, gear, 2 * u + 1] = bm
                    carries[rows, gear, u] = True
    return coefficients, link_gear, planetaries, members, carries, modes


_SHORT = {"split_ratio_1": "i1", "split_ratio_2": "i2"}


def _gear(link: UnitLink) -> str:
    return "" if link.ratio is None else ("*" if link.multiply else "/") + _SHORT[link.ratio]


def schematic(layout: Layout) -> str:
    """A one-line picture of a layout: ``planetary(s=output, r=U1/i1, c=engine); U2=output*i2``
    (a unit on a shaft: ``U=shaft``; ``*i``/``/i``: its speed is the shaft's times/over i)."""
    units = {"U1": layout.unit1, "U2": layout.unit2}
    parts = []
    for name, ties in layout.planetaries:
        cells = []
        for position in POSITIONS:
            riders = [
                u + _gear(link) for u, link in units.items() if link.shaft == f"{name}.{position}"
            ]
            cells.append(f"{position}={ties.get(position) or '+'.join(riders)}")
        parts.append(f"{name}({', '.join(cells)})")
    parts += [
        f"{u}={link.shaft}{_gear(link)}" for u, link in units.items() if not on_planetary(link)
    ]
    return "; ".join(parts)
