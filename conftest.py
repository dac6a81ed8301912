"""Doctest collection: modules whose examples need an optional extra are skipped when it is absent."""
import importlib.util

collect_ignore = []
if importlib.util.find_spec("pyarrow") is None:        # nhtrack[study]
    collect_ignore.append("src/nhtrack/studies/runner.py")
