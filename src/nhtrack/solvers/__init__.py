"""Integrators: the compiled engine (one RK stepper, methods as data), SciPy and IDAS, and ``simulate``.

Import the entry points from :mod:`nhtrack` or from the submodules; this
package's namespace stays light so that :mod:`nhtrack.status` loads alone.
"""
