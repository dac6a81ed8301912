"""Metrics, and robustness / Monte-Carlo studies on the batch engine."""
from .metrics import fit_exponential_rate, settling_time
from .spec import StudySpec, design, load_spec
from .study import StudyConflictError, StudyResult, load_study, run_study, save_study_figures

__all__ = ["fit_exponential_rate", "settling_time", "StudySpec", "design", "load_spec", "run_study",
           "load_study", "save_study_figures", "StudyResult", "StudyConflictError"]
