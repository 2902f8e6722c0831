"""The forward (time-domain) model of the paper's Section 4, vectorised over designs: the verifier
of the quasi-static scores.

* :mod:`.layout` -- the columns of the arrays the loops work on (design constants, shared
  parameters, inputs per step, states, accumulators, outputs), each written once;
* :mod:`.model` -- the physics of one time step and of the events between steps (Eqs. 12-24);
* :mod:`.loops` -- the time loops: the numpy reference and the compiled kernel;
* :mod:`.inputs` -- :class:`DynamicScenario`, the cycle per time step, designs and parameters
  as arrays, the initial state;
* :mod:`.run` -- :func:`run_dynamic`, :func:`simulate_dynamic`, :func:`trace_dynamic`;
* :mod:`.results` -- result rows, reasons, traces.
"""

from pstopt.domain import DynamicParams
from pstopt.simulate.dynamic.inputs import (
    MAX_DYNAMIC_STEPS,
    DynamicScenario,
    StepInputs,
    step_inputs,
    time_step_problem,
)
from pstopt.simulate.dynamic.layout import REASONS
from pstopt.simulate.dynamic.loops import PEAK_EFFICIENCY_MIN_POWER_W
from pstopt.simulate.dynamic.results import TRACE_EFFICIENCY_MIN_POWER_W, DynamicRun
from pstopt.simulate.dynamic.run import WHERE_INERTIAS, run_dynamic, simulate_dynamic, trace_dynamic

# (also importable from here, as before the split: REASONS, StepInputs, step_inputs and the
# two efficiency thresholds)
__all__ = [
    "DynamicScenario",
    "run_dynamic",
    "simulate_dynamic",
    "trace_dynamic",
    "DynamicRun",
    "DynamicParams",
    "time_step_problem",
    "MAX_DYNAMIC_STEPS",
]


def __getattr__(name):
    """``UnitInertias`` and ``unit_inertias`` are gone: say where the inertias are."""
    if name in ("UnitInertias", "unit_inertias"):
        raise ImportError(f"pstopt.simulate.dynamic.{name} was removed: {WHERE_INERTIAS}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
