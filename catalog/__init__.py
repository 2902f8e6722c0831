"""The catalogue: hydraulic units, engines, loss models, vehicles, cycles and reference designs.

Data files live beside this module (CSV and TOML); a user's own catalogue is a folder with the
same layout. Everything is validated on load; bad input raises :class:`pstopt.errors.InputError`
listing every problem by file, line and column.

    >>> from pstopt.catalog import load_catalog
    >>> cat = load_catalog()                 # the embedded default catalogue
    >>> cat.units.loc["S90-075", "displacement_cc"]
    75.0
    >>> cat.vehicle("paper-10t").axle_ratio
    4.25
"""

from pstopt.catalog.loader import Catalog, DEFAULT_CATALOG_DIR, load_catalog

__all__ = ["Catalog", "DEFAULT_CATALOG_DIR", "load_catalog"]
