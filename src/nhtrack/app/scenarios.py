"""Scenarios: a registered reference that builds with no fields, from rest, over its registered horizon.

There is no table of scenarios apart from the references: ``register_reference(name, factory, t_final=...)``
makes ``name`` a scenario of ``--scenario``, ``compare --scenarios`` and study files when ``factory()``
needs no field. The paper's (Section 6) are the point (5, -5) and the circle (5 cos t, 5 sin t), from
q(0) = 0, v(0) = 0 over 20 s; the lemniscate and the rounded square run 40 s.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..protocols import Reference
from ..registry import REFERENCES

__all__ = ["Scenario", "get_scenario", "scenario_names"]


@dataclass(frozen=True)
class Scenario:
    """A reference with a start and a horizon."""

    name: str
    reference: Reference
    t_final: float = 20.0
    #: the start; None: the plant at rest (every state 0, the paper's q(0) = 0, v(0) = 0)
    x0: tuple[float, ...] | None = None

    def start(self, n: int) -> np.ndarray:
        """The start ``(q, v)`` of a plant with ``n`` coordinates and speeds."""
        return np.zeros(n) if self.x0 is None else np.asarray(self.x0, dtype=float)


def scenario_names() -> list[str]:
    """The registered references that are scenarios (they build with no field), sorted."""
    return sorted(n for n in REFERENCES if REFERENCES.builds_bare(n))


def get_scenario(name: str) -> Scenario:
    """The scenario ``name``; an unknown name, or a reference that needs fields, is a one-line
    :class:`~nhtrack.errors.ParameterError`.

    Examples
    --------
    >>> get_scenario("circle").reference.radius
    5.0
    >>> get_scenario("square").t_final
    40.0
    """
    entry = REFERENCES.entry(name)
    if not REFERENCES.builds_bare(name):
        raise ParameterError(f"the reference {name!r} needs fields, so it is not a scenario; scenarios: "
                             f"{', '.join(scenario_names())}")
    return Scenario(name, REFERENCES.create(name), entry.t_final)
