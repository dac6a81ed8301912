"""Gains of the hierarchical controller, Eqs. (28), (33), (36)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..structs import struct
from ..validate import parse_floats, positive

__all__ = ["Gains", "GainsHot", "DEFAULT_GAINS"]

#: the gains as the hot law reads them: K1 (28) entry by entry, k2 (33), k3 and k4 (36)
GainsHot = struct("GainsHot", ("k11", "k12", "k21", "k22", "k2", "k3", "k4"))


@dataclass(frozen=True)
class Gains:
    """Gains of the hierarchical controller, Eqs. (28), (33), (36).

    Parameters
    ----------
    k1 : float or 2x2 array_like
        Outer-loop gain K1 of (28)/(30). A scalar means ``k1 * I``. A matrix must
        have a positive-definite symmetric part, so that ``|e1|`` decreases
        monotonically under (28).
    k2 : float
        Surge-speed gain of (33)-(34).
    k3, k4 : float
        Heading gains of (35)-(36).

    Notes
    -----
    The paper gives no gains (docs/paper-notes.md §10). The default (1, 5, 25, 10) respects the
    hierarchy: the heading loop linearised at theta = 0 is
    ``theta'' + (1 + k4) theta' + (k3 + k4) theta = 0`` with poles -5.5 +- 2.18i,
    and the speed loop has pole -k2 = -5, both five times faster than the outer
    loop, whose pole is -k1 = -1.

    Examples
    --------
    >>> g = Gains()
    >>> g.inner_rate(), g.outer_rate()
    (5.0, 1.0)
    >>> Gains(k2=-1)
    Traceback (most recent call last):
    ...
    nhtrack.errors.ParameterError: Gains.k2 must be > 0 (got -1.0); pass a positive gain
    """

    k1: Any = 1.0
    k2: float = 5.0
    k3: float = 25.0
    k4: float = 10.0
    _K1: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for f in ("k2", "k3", "k4"):
            object.__setattr__(self, f, positive("Gains", f, getattr(self, f), "pass a positive gain"))
        K1 = self._parse_k1(self.k1)
        K1.setflags(write=False)
        object.__setattr__(self, "_K1", K1)
        if np.ndim(self.k1) == 0:
            object.__setattr__(self, "k1", float(self.k1))
        else:
            object.__setattr__(self, "k1", tuple(map(tuple, K1.tolist())))

    @staticmethod
    def _parse_k1(k1: Any) -> np.ndarray:
        flat = np.ravel(np.asarray(k1, dtype=object))
        if any(isinstance(x, (str, bytes, bool, np.bool_)) for x in flat):
            raise ParameterError(f"Gains.k1 must be a number or a 2x2 matrix of numbers (got {k1!r})")
        try:
            a = np.asarray(k1, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(f"Gains.k1 must be a number or a 2x2 matrix (got {k1!r})") from None
        if a.ndim == 0:
            a = float(a) * np.eye(2)
        if a.shape != (2, 2):
            raise ParameterError(f"Gains.k1 must be a scalar or 2x2 (got shape {a.shape})")
        if not np.all(np.isfinite(a)):
            raise ParameterError("Gains.k1 must be finite; pass finite entries")
        with np.errstate(all="ignore"):                   # huge gains: their sum overflows to inf, no warning
            lowest = np.linalg.eigvalsh(0.5 * (a + a.T)).min()
        if lowest <= 0:
            raise ParameterError(
                "Gains.k1 must be positive definite (its symmetric part has an eigenvalue <= 0); "
                "pass k1 > 0 or a positive-definite matrix"
            )
        return a

    @property
    def K1(self) -> np.ndarray:
        """K1 as a read-only 2x2 array."""
        return self._K1

    def outer_rate(self) -> float:
        """Slowest decay rate of (28): smallest real part of eig(K1)."""
        return float(np.linalg.eigvals(self._K1).real.min())

    def inner_rate(self) -> float:
        """Slowest decay rate of the inner loops, linearised at theta = 0."""
        heading = np.roots([1.0, 1.0 + self.k4, self.k3 + self.k4]).real.min()
        return float(min(self.k2, -heading))

    def hot(self) -> GainsHot:
        """The gains as the hot law reads them (:data:`GainsHot`)."""
        K = self._K1
        return GainsHot(float(K[0, 0]), float(K[0, 1]), float(K[1, 0]), float(K[1, 1]), self.k2, self.k3, self.k4)

    @classmethod
    def parse(cls, text: str) -> Gains:
        """Parse ``"k1,k2,k3,k4"`` (the CLI form)."""
        return cls(*parse_floats(text, 4, "--gains"))


#: the default gains ``Gains()``, (1, 5, 25, 10) (the paper gives none: docs/paper-notes.md §10)
DEFAULT_GAINS = Gains()
