"""Robustness and Monte-Carlo studies on the batch engine: specs, runner, metrics."""
from ..metrics import fit_exponential_rate, settling_time
from .runner import StudyConflictError, StudyResult, load_study, run_study, save_study_figures
from .spec import StudySpec, load_spec

__all__ = ["fit_exponential_rate", "settling_time", "StudySpec", "load_spec", "run_study", "load_study",
           "save_study_figures", "StudyResult", "StudyConflictError"]
