"""nhtrack: position-tracking control of nonholonomic vehicles.

The flagship case is the planar AUV of Sections 3-6 of the paper: the
constrained model (6), its reduction to the chained form (24)-(25) and the
hierarchical geometric controller (27)-(36).

Examples
--------
>>> from nhtrack import *
>>> res = simulate(ConstrainedPlant(), GeometricController(), CircleReference(),
...                [0, 0, 0, 0, 0], 10.0)
>>> res.status.name
'OK'
"""
from .control import (CallableReference, CircleReference, GeometricController,
                      LemniscateReference, NoTerminal, PointReference, TerminalHold)
from .errors import (ConfigError, InvalidReferenceError, NhtrackError, ParameterError,
                     SimulationError)
from .params import DEFAULT_GAINS, AUVParams, Gains, PlantOptions
from .sim import (ConstrainedPlant, DAEPlant, IdasIntegrator, ReducedPlant, ScipyIntegrator, SimResult,
                  ShapedPlant, Status, UnconstrainedPlant, simulate)

__version__ = "0.1.0"

__all__ = ["AUVParams", "Gains", "DEFAULT_GAINS", "GeometricController", "NoTerminal",
           "TerminalHold", "PointReference", "CircleReference", "LemniscateReference",
           "CallableReference", "ReducedPlant", "ConstrainedPlant", "UnconstrainedPlant", "ShapedPlant", "PlantOptions", "DAEPlant", "IdasIntegrator", "ScipyIntegrator", "simulate",
           "SimResult", "Status", "NhtrackError", "ParameterError", "ConfigError",
           "InvalidReferenceError", "SimulationError", "__version__"]
