"""The planar AUV of the paper: parameters (42)-(43), its hot math, its plants and its model for the controller."""
from .params import AUVParams, load_params_toml
from .plants import AUVModel, ConstrainedPlant, DAEPlant, ReducedPlant, UnconstrainedPlant

__all__ = ["AUVParams", "load_params_toml", "AUVModel", "ReducedPlant", "ConstrainedPlant", "UnconstrainedPlant",
           "DAEPlant"]
