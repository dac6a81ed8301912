"""Reference trajectories with three derivatives: closed-form families, splines, user formulas and callables."""
from .expression import ExpressionReference, differentiate
from .families import (CircleReference, LemniscateReference, PointReference, Reference, SplineReference,
                       SquareReference, ref_circle, ref_lemniscate, ref_point, ref_spline, ref_square)
from .user import CallableReference, NumbaReference, as_reference

__all__ = ["ExpressionReference", "differentiate", "Reference", "PointReference", "CircleReference", "LemniscateReference", "SquareReference", "SplineReference",
           "NumbaReference", "CallableReference", "as_reference", "ref_point", "ref_circle", "ref_lemniscate",
           "ref_spline", "ref_square"]
