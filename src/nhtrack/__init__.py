"""nhtrack: position-tracking control of nonholonomic vehicles.

The flagship case is the planar AUV of Sections 3-6 of the paper: the
constrained model (6), its reduction to the chained form (24)-(25) and the
hierarchical geometric controller (27)-(36). Any plant, controller and
reference that implement :mod:`nhtrack.protocols` compose into one closed loop
(:func:`compose`) that runs on the SciPy path, the compiled engine (single runs
and batches) and IDAS.

Examples
--------
>>> from nhtrack import *
>>> res = simulate(ConstrainedPlant(), GeometricController(), CircleReference(),
...                [0, 0, 0, 0, 0], 10.0)
>>> res.status.name
'OK'
"""
from .control import DEFAULT_GAINS, Gains, GeometricController, NoTerminal, TerminalHold
from .control.baselines import BacksteppingController, DFLController, KanayamaController, SamsonController
from .control.nmpc import NMPCController
from .errors import ConfigError, InvalidReferenceError, NhtrackError, ParameterError, SimulationError
from .loop.compose import ClosedLoop, compose
from .loop.currents import ExpressionCurrent, FunctionCurrent
from .loop.options import PlantOptions
from .references import (CallableReference, CircleReference, ExpressionReference, LemniscateReference, NumbaReference,
                         PointReference, SplineReference, SquareReference, differentiate)
from .registry import CONTROLLERS, PLANTS, REFERENCES, register_controller, register_plant, register_reference
from .results import BatchResult, SimResult, Status
from .solvers.compiled import EngineOptions, Runner, simulate_batch, simulate_fast
from .solvers.dae import IdasIntegrator
from .solvers.scipy_ivp import ScipyIntegrator, SimulationInterrupted
from .solvers.sampled import SampledIntegrator, SampledLaw
from .solvers.simulate import run, simulate
from .vehicles.auv import AUVParams, ConstrainedPlant, DAEPlant, ReducedPlant, UnconstrainedPlant

__version__ = "0.8.0"

__all__ = ["AUVParams", "Gains", "DEFAULT_GAINS", "GeometricController", "NoTerminal", "TerminalHold",
           "KanayamaController", "SamsonController", "DFLController", "BacksteppingController", "NMPCController",
           "PointReference", "CircleReference", "LemniscateReference", "SquareReference", "SplineReference", "CallableReference",
           "NumbaReference", "ExpressionReference", "differentiate", "ReducedPlant", "ConstrainedPlant", "UnconstrainedPlant", "DAEPlant", "PlantOptions",
           "ExpressionCurrent", "FunctionCurrent", "compose", "ClosedLoop", "simulate", "run", "simulate_fast", "simulate_batch", "EngineOptions", "Runner",
           "ScipyIntegrator", "IdasIntegrator", "SampledIntegrator", "SampledLaw", "SimResult", "BatchResult", "Status", "SimulationInterrupted",
           "CONTROLLERS", "PLANTS", "REFERENCES", "register_controller", "register_plant", "register_reference",
           "NhtrackError", "ParameterError", "ConfigError", "InvalidReferenceError", "SimulationError",
           "__version__"]
