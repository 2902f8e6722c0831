"""Sizing layer: the paper's Section 3 (Eqs. 1-11) over a whole catalogue, and unit selection.

Modules, in the order of the procedure:

- :mod:`~pstopt.sizing.loads`: load scenarios of Table 2, wheel torque of Eq. (1).
- :mod:`~pstopt.sizing.norms`: the sizing norms, Eqs. (2)-(11), as pure vectorised functions (SI).
- :mod:`~pstopt.sizing.intervals`: the norms bound to a vehicle: efficiency products and the
  feasible ratio intervals, arrays in and out (one source for the tables and the study space).
- :mod:`~pstopt.sizing.tables`: the norms over catalogue units (Tables 3, 5, 6), feasibility and
  the reason a unit is ruled out.
- :mod:`~pstopt.sizing.planetary`: whether a planetary ratio i_o can be built (tooth counts).
- :mod:`~pstopt.sizing.general`: the norms of any architecture (speed and torque of every unit
  over the envelope), numpy and compiled (:func:`~pstopt.sizing.general.fits`).
- :mod:`~pstopt.sizing.teeth`: the buildable tooth sets of a topology as a table, by i_o.
- :mod:`~pstopt.sizing.shafts`: the shaft coefficients of tooth-set candidates, kept per space.
- :mod:`~pstopt.sizing.decode`: a design from search coordinates, every variable placed inside
  its norm interval (the paper's decoders, Eqs. 3-11, and the general one).
- :mod:`~pstopt.sizing.select`: the MILP choosing Unit 1 and Unit 2 (cvxpy, HiGHS).
- :mod:`~pstopt.sizing.procedure`: HST then PST, end to end.
- :mod:`~pstopt.sizing.paper_check`: the paper's printed values against the equations.
- :mod:`~pstopt.sizing.summary`: what ``pstopt size`` shows, as plain data (the command is
  :mod:`pstopt.cli.size`).
"""
