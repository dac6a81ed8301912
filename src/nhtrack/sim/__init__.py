"""Plants, the reference integrator, the DAE path and ``simulate``."""
from .actuated import ShapedPlant
from .dae import DAEPlant, IdasIntegrator, SymbolicDAEPlant
from .plants import ConstrainedPlant, ReducedPlant, SymbolicConstrainedPlant, SymbolicPlant, UnconstrainedPlant
from .result import CSV_COLUMNS, SimResult, Status
from .simulate import ScipyIntegrator, output_grid, simulate

#: CLI names of the AUV plants
PLANTS: dict[str, type] = {"reduced": ReducedPlant, "constrained": ConstrainedPlant, "dae": DAEPlant,
                           "unconstrained": UnconstrainedPlant}

__all__ = ["PLANTS", "ShapedPlant", "ConstrainedPlant", "ReducedPlant", "UnconstrainedPlant", "SymbolicPlant", "SymbolicConstrainedPlant",
           "DAEPlant", "SymbolicDAEPlant", "IdasIntegrator", "CSV_COLUMNS", "SimResult", "Status",
           "ScipyIntegrator", "output_grid", "simulate"]
