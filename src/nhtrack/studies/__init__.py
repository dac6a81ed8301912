"""Robustness and Monte-Carlo studies on the batch engine: specs, runner, metrics."""
from .metrics import fit_exponential_rate, settling_time

__all__ = ["fit_exponential_rate", "settling_time"]
