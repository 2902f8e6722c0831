"""The catalogue: hydraulic units, engines, loss models, vehicles, cycles (and their segments
files), reference designs, dynamic-model parameter sets and planetary rules.

The shipped data files (CSV and TOML) live in ``catalog/data/`` (:data:`DEFAULT_CATALOG_DIR`),
apart from the loader's modules; a user's own catalogue is a folder with the same layout, or a
workspace's overlay that adds to or replaces shipped items by name (:mod:`pstopt.catalog.workspace`). Everything is validated on load (:mod:`pstopt.catalog.validate`, the rules in
:mod:`pstopt.catalog.schemas`); bad input raises :class:`pstopt.errors.InputError` listing every
problem by file, line and column. ``pstopt catalog check DIR`` reports them. Items are asked
for by name or by path (:func:`pstopt.catalog.loader.resolve`).

    >>> from pstopt.catalog import load_catalog
    >>> cat = load_catalog()                 # the embedded default catalogue
    >>> float(cat.units.loc["S90-075", "displacement_cc"])
    75.0
    >>> cat.vehicle("paper-10t").axle_ratio
    4.25
    >>> cat.dynamic("default").time_step_s
    0.001
"""

#: The vehicle and engine of a study or design that names none: the paper's 10 t wheel loader
#: (Table 1) and its 90 kW engine (catalogue names; kept here, light, for the command line).
DEFAULT_VEHICLE = "paper-10t"
DEFAULT_ENGINE = "jd-4045-90kw"
#: The vehicle the paper sizes and simulates: the paper check and the paper's baseline designs
#: concern only it.
PAPER_VEHICLE = "paper-10t"

__all__ = ["Catalog", "DEFAULT_CATALOG_DIR", "load_catalog"]


def __getattr__(name: str):
    """Import the loader (pandas, pandera) on first use, so that ``pstopt --help`` stays quick."""
    if name in __all__:
        from pstopt.catalog import loader

        return getattr(loader, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
