"""Buildable planetaries as tables: the tooth sets of a topology sorted by the ratio they give.

:func:`tooth_table` lists the distinct planetary ratios i_o [-] a topology can build from the
tooth sets of the planetary rules (:func:`pstopt.sizing.planetary.tooth_sets`): i_o = z_R/z_S
for ``sun-on-s``, z_S/z_R for ``ring-on-s`` (Eq. 6). A decoded design's planetary is an entry
of its topology's table; :func:`teeth_at` and :func:`teeth_of_ratio` give its tooth columns.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pstopt.catalog.schemas import TEETH_KEYS
from pstopt.sizing.planetary import tooth_sets

#: The tooth counts z_S, z_P, z_R [-] of the planetary of each planetary ratio variable (NaN
#: in a design without that planetary); both planetaries take their sets from the design's
#: topology table (:func:`tooth_table`).
TEETH_COLUMNS = TEETH_KEYS  # the design files' keys (:data:`pstopt.catalog.schemas.TEETH_KEYS`)
ALL_TEETH = tuple(c for cols in TEETH_COLUMNS.values() for c in cols)


@dataclass(frozen=True)
class ToothTable:
    """Buildable tooth sets of one topology, sorted by the planetary ratio they give."""

    planetary_ratio: np.ndarray  # i_o [-], increasing, unique
    sun: np.ndarray  # z_S [-]
    planet: np.ndarray  # z_P [-]
    ring: np.ndarray  # z_R [-]


def tooth_table(rules: dict, topology: str) -> ToothTable:
    """The distinct buildable planetary ratios of a topology, fewest ring teeth on ties."""
    sets = tooth_sets(rules)
    triples = np.unique(np.column_stack([sets.sun, sets.planet, sets.ring]), axis=0)
    sun, planet, ring = triples.T
    i_o = ring / sun if topology == "sun-on-s" else sun / ring
    order = np.lexsort((ring, i_o))
    i_o, sun, planet, ring = i_o[order], sun[order], planet[order], ring[order]
    keep = np.r_[True, np.diff(i_o) > 1e-12]
    return ToothTable(i_o[keep], sun[keep], planet[keep], ring[keep])


def teeth_at(teeth: dict, topologies, topology, k, ratio: str) -> dict:
    """The tooth columns of the planetary of ``ratio`` (:data:`TEETH_COLUMNS`): per design,
    the set at index ``k`` of its topology's table (``teeth``: topology name to :class:`ToothTable`), whose ratio is the
    design's i_o of that planetary; NaN where the table is empty. Every planetary's teeth are
    taken this way."""
    names = TEETH_COLUMNS[ratio]
    out = {col: np.full(len(topology), np.nan) for col in names}
    k = np.asarray(k, int)
    for t, name in enumerate(topologies):
        mine = topology == t
        table = teeth[name]
        if not len(table.planetary_ratio) or not mine.any():
            continue
        at = np.clip(k[mine], 0, len(table.planetary_ratio) - 1)
        for col, arr in zip(names, (table.sun, table.planet, table.ring)):
            out[col][mine] = arr[at]
    return out


def teeth_of_ratio(teeth: dict, topology, values, ratio: str) -> dict:
    """The tooth columns of the planetary of ``ratio`` for designs of topologies ``topology``
    (names, shape (n,)) whose i_o of it is ``values``: the set :func:`teeth_at` gives for
    the table entry equal to the value (as every decoded i_o is), NaN where none is. For
    designs stored without those columns (a store written before they were)."""
    names = list(teeth)
    topology = np.asarray(topology, dtype=object)
    values = np.asarray(values, float)
    which, k = np.full(len(values), -1), np.zeros(len(values), int)
    found = np.zeros(len(values), bool)
    for t, name in enumerate(names):
        mine = topology == name
        ratios = teeth[name].planetary_ratio
        if not mine.any() or not len(ratios):
            continue
        at = np.clip(np.searchsorted(ratios, values[mine]), 0, len(ratios) - 1)
        which[mine], k[mine], found[mine] = t, at, ratios[at] == values[mine]
    out = teeth_at(teeth, names, which, k, ratio)
    return {col: np.where(found, v, np.nan) for col, v in out.items()}
