"""The shaft coefficients of the tooth-set candidates the general decoder judges, kept per space.

:class:`ShaftTables` solves :func:`pstopt.sizing.general.coefficient_table` once per distinct
candidate list and value of the other planetary's ratio, and hands back the rows; the compiled
split-ratio norms (:func:`pstopt.sizing.general.fits`) read them.
"""

from __future__ import annotations

import numpy as np

from pstopt.sizing import general

#: Shaft coefficient systems solved at once when a table of :class:`ShaftTables` grows
#: (bounded memory: each is an 8 x 8 system for two planetaries).
SHAFT_SOLVE_BLOCK = 16384


class ShaftTables:
    """Both units' shaft coefficients (:func:`pstopt.sizing.general.coefficient_table`) of the
    tooth-set candidates the general decoder judges, solved once per space.

    Every planetary ratio the decoder tries is an entry of a topology's tooth table (or a
    look-ahead sample of one), so the same candidate lists come back call after call; a table
    is kept per architecture and candidate list (its values, exactly), with one row per value
    of the other planetary's ratio (a compound's first i_o, fixed per design; one row when
    there is none), added as new values come. Bounded by the tooth tables: at most one row
    per entry of a table (a compound: about 1 200 x 1 200 x 32 bytes, 45 MB, per topology;
    110 MiB allocated for both of the architectures study's, measured, growth margin included).
    The coefficients are those of :func:`~pstopt.sizing.general.unit_shaft_coefficients` for
    the same ratios, bit for bit (one linear solve per distinct set of ratios). Not pickled.
    """

    def __init__(self):
        self.tables = {}

    def __getstate__(self):
        return {"tables": {}}

    def rows(self, arch_name: str, norms, candidates: dict, fixed: str | None = None, values=None):
        """``(coefficients, row)``: coefficients of shape (rows, K, layouts, 4) for the
        candidates (``candidates``: ratio name to values, shape (K,)) with ratio ``fixed`` at
        each of ``values`` (shape (P,)), and the row of each value (shape (P,); without
        ``fixed``: one row, row 0)."""
        key = (
            arch_name,
            fixed,
            tuple((k, np.asarray(v, float).tobytes()) for k, v in sorted(candidates.items())),
        )
        table = self.tables.get(key)
        if fixed is None:
            if table is None:
                coef = general.coefficient_table(norms, candidates)
                table = self.tables[key] = coef.reshape((1, -1) + coef.shape[-2:])
            return table, np.zeros(0 if values is None else len(values), int)
        if table is None:
            k = len(next(iter(candidates.values())))
            table = self.tables[key] = {
                "values": np.zeros(0),
                "slots": np.zeros(0, int),
                "rows": np.empty((0, k, len(norms.layouts), 4)),
                "count": 0,
            }
        wanted, inverse = np.unique(np.asarray(values, float), return_inverse=True)
        pos = np.searchsorted(table["values"], wanted)
        known = (
            table["values"][np.minimum(pos, len(table["values"]) - 1)] == wanted
            if len(table["values"])
            else np.zeros(len(wanted), bool)
        )
        new = wanted[~known]
        if len(new):
            k = table["rows"].shape[1]
            block = max(1, SHAFT_SOLVE_BLOCK // max(k, 1))
            coef = np.concatenate(
                [
                    general.coefficient_table(
                        norms,
                        {
                            fixed: new[i : i + block, None],
                            **{
                                name: np.asarray(c, float)[None, :]
                                for name, c in candidates.items()
                            },
                        },
                    )
                    for i in range(0, len(new), block)
                ]
            )  # blocks of systems, not designs
            count = table["count"]
            if count + len(new) > len(table["rows"]):  # grow by half at least
                grown = np.empty(
                    (max(count + len(new), len(table["rows"]) * 3 // 2),) + table["rows"].shape[1:]
                )
                grown[:count] = table["rows"][:count]
                table["rows"] = grown
            table["rows"][count : count + len(new)] = coef
            table["count"] = count + len(new)
            allv = np.concatenate([table["values"], new])
            slots = np.concatenate([table["slots"], count + np.arange(len(new))])
            order = np.argsort(allv, kind="stable")
            table["values"], table["slots"] = allv[order], slots[order]
            pos = np.searchsorted(table["values"], wanted)
        return table["rows"][: table["count"]], table["slots"][pos][inverse.ravel()]
