"""Metrics, and robustness / Monte-Carlo studies on the batch engine.

The study machinery (:mod:`.spec`, :mod:`.study`) is imported on first use, so
that reading a metric does not load the study runner.
"""
from importlib import import_module
from typing import Any

from .metrics import fit_exponential_rate, settling_time

__all__ = ["fit_exponential_rate", "settling_time", "StudySpec", "design", "load_spec", "run_study",
           "load_study", "save_study_figures", "StudyResult", "StudyConflictError"]

_LAZY = {"StudySpec": ".spec", "design": ".spec", "load_spec": ".spec", "run_study": ".study",
         "load_study": ".study", "save_study_figures": ".study", "StudyResult": ".study",
         "StudyConflictError": ".study"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
