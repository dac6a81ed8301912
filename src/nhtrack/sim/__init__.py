"""Plants, the reference integrator and ``simulate``."""
from .plants import PLANTS, ConstrainedPlant, ReducedPlant
from .result import CSV_COLUMNS, SimResult, Status
from .simulate import ScipyIntegrator, output_grid, simulate

__all__ = ["PLANTS", "ConstrainedPlant", "ReducedPlant", "CSV_COLUMNS", "SimResult", "Status",
           "ScipyIntegrator", "output_grid", "simulate"]
