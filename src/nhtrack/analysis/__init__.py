"""Lyapunov functions, metrics and (later) sweeps and robustness studies."""
from .metrics import fit_exponential_rate, settling_time

__all__ = ["fit_exponential_rate", "settling_time"]
