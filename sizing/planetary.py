"""Planetary realisability: can a planetary ratio i_o be built as a simple planetary gear set?

With the paper's Willis form, Eq. (6), ``n_S + i_o n_R - (1 + i_o) n_C = 0``, a simple
planetary (sun, planets on a carrier, ring) with the sun on the S shaft has i_o = z_R / z_S,
and since z_R = z_S + 2 z_P that is always above 1. Dividing Eq. (6) by i_o shows that swapping
the shafts of sun and ring (ring on the S shaft, sun on the R shaft) gives i_o = z_S / z_R, so an
i_o below 1 needs z_R / z_S = 1 / i_o.

The tooth sets are enumerated at once with numpy under the rules of ``catalog/data/planetary.toml``:
integer teeth of at least ``min_teeth``, coaxial z_R = z_S + 2 z_P <= ``max_ring_teeth``, the
assembly condition (z_S + z_R) / N integer for N equally spaced planets, planet adjacency
(z_S + z_P) sin(pi / N) > z_P + ``tip_clearance_teeth`` and the practical range
``min_ratio <= z_R / z_S <= max_ratio``. A ratio is buildable when a tooth set reaches it within
``ratio_tolerance`` (relative; :data:`DEFAULT_RATIO_TOLERANCE` when the rules do not set it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pstopt.catalog.schemas import PLANETARY_RULE_KEYS
from pstopt.errors import InputError, Problem


#: Relative error of i_o within which a tooth set counts as reaching it (assumed: 1 %).
DEFAULT_RATIO_TOLERANCE = 0.01


def check_rules(rules: dict, source: str = "planetary.toml") -> dict:
    """The planetary rules, or an :class:`InputError` naming every missing key."""
    missing = [k for k in PLANETARY_RULE_KEYS if k not in rules]
    if missing:
        raise InputError([Problem(source, None, k, "missing planetary rule") for k in missing])
    return rules


@dataclass(frozen=True)
class ToothSets:
    """Buildable simple planetary sets as a structure of arrays (one entry per set and N)."""

    sun: np.ndarray  # z_S [-]
    planet: np.ndarray  # z_P [-]
    ring: np.ndarray  # z_R [-]
    planets: np.ndarray  # number of planets N [-]

    @property
    def ring_over_sun(self) -> np.ndarray:
        """Basic ratio z_R / z_S. [-]"""
        return self.ring / self.sun


def tooth_sets(rules: dict) -> ToothSets:
    """Every simple planetary tooth set allowed by the rules (vectorised enumeration).

    Parameters
    ----------
    rules : dict
        Planetary rules (``Catalog.planetary_rules``), keys as in
        :data:`pstopt.catalog.schemas.PLANETARY_RULE_KEYS`.

    Returns
    -------
    ToothSets
        All (z_S, z_P, z_R, N) meeting the coaxial, assembly, adjacency and range conditions.
    """
    rules = check_rules(rules)
    z_min, z_ring_max = int(rules["min_teeth"]), int(rules["max_ring_teeth"])
    sun, planet, count = np.meshgrid(
        np.arange(z_min, z_ring_max + 1),
        np.arange(z_min, z_ring_max // 2 + 1),
        np.asarray(rules["planet_counts"], dtype=int),
        indexing="ij",
    )
    sun, planet, count = sun.ravel(), planet.ravel(), count.ravel()
    ring = sun + 2 * planet
    basic = ring / sun
    ok = (
        (ring <= z_ring_max)
        & ((sun + ring) % count == 0)
        & ((sun + planet) * np.sin(np.pi / count) > planet + rules["tip_clearance_teeth"])
        & (basic >= rules["min_ratio"])
        & (basic <= rules["max_ratio"])
    )
    return ToothSets(sun[ok], planet[ok], ring[ok], count[ok])


@dataclass(frozen=True)
class ToothSet:
    """One buildable tooth set and the planetary ratio it gives in an arrangement."""

    sun: int
    planet: int
    ring: int
    planets: tuple[int, ...]  # the planet counts N that assemble
    planetary_ratio: float  # achieved i_o [-]
    error: float  # achieved minus wanted i_o [-]

    @property
    def relative_error(self) -> float:
        return self.error / (self.planetary_ratio - self.error)


@dataclass(frozen=True)
class Arrangement:
    """Realisability of i_o with one assignment of sun and ring to the S and R shafts."""

    name: str
    swapped: bool  # True: ring on the S shaft, sun on the R shaft
    required_ring_over_sun: float  # z_R / z_S this arrangement needs [-]
    buildable: bool
    reason: str
    nearest: tuple[ToothSet, ...]  # nearest buildable tooth sets, best first


@dataclass(frozen=True)
class PlanetaryCheck:
    """Both arrangements for one planetary ratio i_o."""

    planetary_ratio: float
    arrangements: tuple[Arrangement, Arrangement]

    @property
    def buildable(self) -> bool:
        return any(a.buildable for a in self.arrangements)


def _nearest(sets: ToothSets, achieved: np.ndarray, target: float, count: int):
    """The ``count`` distinct (z_S, z_P, z_R) closest to ``target``, fewest teeth first on ties."""
    error = achieved - target
    order = np.lexsort((sets.ring, np.abs(error)))
    picked: dict[tuple[int, int, int], list[int]] = {}
    for k in order:  # walks the sorted sets only until ``count`` distinct ones are found
        key = (int(sets.sun[k]), int(sets.planet[k]), int(sets.ring[k]))
        if key not in picked and len(picked) == count:
            break
        picked.setdefault(key, []).append(k)
    return tuple(
        ToothSet(
            *key,
            planets=tuple(sorted(int(sets.planets[k]) for k in ks)),
            planetary_ratio=float(achieved[ks[0]]),
            error=float(error[ks[0]]),
        )
        for key, ks in picked.items()
    )


def check_planetary_ratio(planetary_ratio: float, rules: dict, *, count: int = 5) -> PlanetaryCheck:
    """Whether a planetary ratio i_o of Eq. (6) can be built, and the nearest tooth sets.

    Parameters
    ----------
    planetary_ratio : float
        Planetary ratio i_o of the Willis form, Eq. (6). [-]
    rules : dict
        Planetary rules (``Catalog.planetary_rules``).
    count : int, default 5
        Number of nearest tooth sets to report per arrangement.

    Returns
    -------
    PlanetaryCheck
        The arrangement "sun on the S shaft" (i_o = z_R / z_S) and the swapped one
        (i_o = z_S / z_R), each with its verdict and nearest tooth sets.
    """
    rules = check_rules(rules)
    sets = tooth_sets(rules)
    i_o = float(planetary_ratio)
    arrangements = []
    for swapped, name in (
        (False, "sun on the S shaft, ring on the R shaft"),
        (True, "sun and ring swapped: ring on the S shaft, sun on the R shaft"),
    ):
        required = 1.0 / i_o if swapped else i_o
        if required <= 1.0:
            arrangements.append(
                Arrangement(
                    name,
                    swapped,
                    required,
                    False,
                    f"needs z_R/z_S = {required:.4g}, but a simple planetary has "
                    "z_R/z_S = 1 + 2 z_P/z_S > 1",
                    (),
                )
            )
            continue
        achieved = sets.sun / sets.ring if swapped else sets.ring_over_sun
        nearest = _nearest(sets, achieved, i_o, count)
        tolerance = rules.get("ratio_tolerance", DEFAULT_RATIO_TOLERANCE)
        ok = bool(nearest) and abs(nearest[0].relative_error) <= tolerance
        if not nearest:
            reason = f"needs z_R/z_S = {required:.4g}; no tooth set meets the rules"
        elif ok:
            reason = (
                f"needs z_R/z_S = {required:.4g}; buildable within {tolerance:.1%}, "
                f"best {nearest[0].sun}/{nearest[0].planet}/{nearest[0].ring} "
                f"gives i_o = {nearest[0].planetary_ratio:.4f}"
            )
        else:
            reason = (
                f"needs z_R/z_S = {required:.4g}; the nearest tooth set misses it by "
                f"{nearest[0].relative_error:+.1%} (range {rules['min_ratio']:g} to "
                f"{rules['max_ratio']:g}, at most {rules['max_ring_teeth']} ring teeth)"
            )
        arrangements.append(Arrangement(name, swapped, required, ok, reason, nearest))
    return PlanetaryCheck(i_o, tuple(arrangements))
