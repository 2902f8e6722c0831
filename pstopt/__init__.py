"""pstopt: design-space optimisation of HST and power-split transmissions for wheel loaders.

Layers (dependencies point one way): ``pstopt.catalog`` (data files, validation) <-
``pstopt.sizing`` (the paper's Eqs. 1-11, MILP selection) <- ``pstopt.simulate`` (drive-cycle
models) <- ``pstopt.studies`` (search, CLI). ``pstopt.reports`` reads result files. The shared
domain objects live in :mod:`pstopt.domain`, unit conversions in :mod:`pstopt.units`.
"""

__version__ = "0.1.0"
