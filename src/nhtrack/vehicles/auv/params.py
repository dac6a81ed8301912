"""Physical parameters of the planar AUV of Section 6 of the paper, Eqs. (42)-(43).

Where the paper is silent or misprinted, the choice made here is documented on
the field and in ``docs/paper-notes.md`` (Izz §7, drag signs §8, the sway
Coriolis sign §9).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from ...errors import ConfigError, ParameterError
from ...fileio import read_toml
from ...structs import struct
from ...validate import finite

__all__ = ["AUVParams", "AUVHot", "load_params_toml", "read_params_file"]

DragSign = Literal["physical", "printed"]
SwayCoriolis = Literal["printed", "standard"]

#: The AUV's parameters as the hot math reads them: ``m11 = m - X_udot``, ``m22``, ``m33 = Izz - N_rdot``,
#: ``alpha1..3`` of (43), the drag coefficients ``d_u, d_v, d_r`` (``-d eta / m`` in (42)), the sway
#: Coriolis sign ``c_sw`` and the reciprocals the hot math multiplies by instead of dividing.
AUVHot = struct("AUVHot", ("m11", "m22", "m33", "alpha1", "alpha2", "alpha3", "d_u", "d_v", "d_r", "c_sw",
                           "inv_m11", "inv_m22", "inv_m33", "inv_alpha1", "inv_alpha3"))


#: the largest magnitude of a vehicle parameter in SI units (kg, m, kg m^2, N s/m): beyond it the model's
#: products overflow long before a run could mean anything
MAX_MAGNITUDE = 1e9


def _bounded(owner: str, name: str, value) -> float:
    """A finite parameter of magnitude at most :data:`MAX_MAGNITUDE`."""
    x = finite(owner, name, value)
    if abs(x) > MAX_MAGNITUDE:
        raise ParameterError(f"{owner}.{name} = {x:g} is beyond +-{MAX_MAGNITUDE:g} (SI units); pass the vehicle's "
                             "value")
    return x


@dataclass(frozen=True)
class AUVParams:
    """Physical parameters of the planar AUV of Section 6, Eqs. (42)-(43).

    Parameters
    ----------
    m : float
        Mass [kg]. Paper: 3.04.
    l : float
        Vehicle length [m]; the lateral thrust acts at l/2 from the centre of
        mass, Eq. (43). Paper: 0.5.
    Izz : float or None
        Yaw moment of inertia [kg m^2]. The paper does not give it (docs/paper-notes.md §7).
        ``None`` selects the slender-rod value ``m l^2 / 12`` (0.0633 for the
        paper's m and l).
    X_udot, Y_vdot, N_rdot : float
        Added-mass derivatives. Paper: -0.3852, -2.5166, -0.0091.
    D_u, D_v, D_r : float
        Linear drag derivatives as printed in the paper: -0.18, -19.9, -1.8.
    drag_sign : {"physical", "printed"}
        How the drag derivatives enter Eq. (42) (docs/paper-notes.md §8). ``"printed"`` uses
        (42) literally, so the negative derivatives give *negative* damping.
        ``"physical"`` (default) uses ``|D|`` so that drag opposes motion. The
        default is physical because the paper's closed-loop figures do not
        depend on the reading (the feedback (22) cancels f exactly), while every
        mismatched-model or open-loop run does, and there only the physical
        reading describes a real vehicle.
    sway_coriolis : {"printed", "standard"}
        Sign of the Coriolis term in the sway row f2 of (42) (docs/paper-notes.md §9).
        ``"printed"`` (default, faithful) is ``+m11 u r``; ``"standard"`` is the
        3-DOF marine-craft form ``-m11 u r``. Under the constraint it only
        changes the reaction force lambda.

    Examples
    --------
    >>> p = AUVParams()
    >>> round(p.m11, 4), round(p.alpha3, 4), round(p.hot().d_r, 2)
    (3.4252, 3.4514, 1.8)
    >>> AUVParams(l=0.0)
    Traceback (most recent call last):
    ...
    nhtrack.errors.ParameterError: AUVParams.l must be > 0 (got 0.0); the lateral thrust arm l/2 sets alpha3
    """

    m: float = 3.04
    l: float = 0.5
    Izz: float | None = None
    X_udot: float = -0.3852
    Y_vdot: float = -2.5166
    N_rdot: float = -0.0091
    D_u: float = -0.18
    D_v: float = -19.9
    D_r: float = -1.8
    drag_sign: DragSign = "physical"
    sway_coriolis: SwayCoriolis = "printed"

    def __post_init__(self) -> None:
        c = "AUVParams"
        for f in ("m", "l", "X_udot", "Y_vdot", "N_rdot", "D_u", "D_v", "D_r"):
            object.__setattr__(self, f, _bounded(c, f, getattr(self, f)))
        if self.Izz is None:
            izz = self.m * self.l * self.l / 12.0          # (l**2 would raise on overflow; this gives inf)
            if not math.isfinite(izz):
                raise ParameterError(f"AUVParams.l = {self.l:g} with m = {self.m:g} gives no finite slender-rod "
                                     "Izz = m l^2 / 12; give Izz, or a vehicle of a physical size")
            object.__setattr__(self, "Izz", izz)
        object.__setattr__(self, "Izz", _bounded(c, "Izz", self.Izz))
        if self.m <= 0:
            raise ParameterError(f"{c}.m must be > 0 (got {self.m}); pass the vehicle mass in kg")
        if self.l <= 0:
            raise ParameterError(
                f"{c}.l must be > 0 (got {self.l}); the lateral thrust arm l/2 sets alpha3"
            )
        if self.Izz <= 0:
            raise ParameterError(f"{c}.Izz must be > 0 (got {self.Izz}); pass the yaw inertia in kg m^2, "
                                 "or leave it unset for the slender-rod value m l^2 / 12")
        for name, added, inertia in (("X_udot", self.X_udot, "m"), ("Y_vdot", self.Y_vdot, "m"),
                                     ("N_rdot", self.N_rdot, "Izz")):
            total = getattr(self, inertia)
            if total <= added:
                raise ParameterError(
                    f"{c}.{inertia} must exceed {name} (got {inertia}={total}, {name}={added}); "
                    f"the effective inertia {inertia} - {name} must be positive"
                )
        if self.drag_sign not in ("physical", "printed"):
            raise ParameterError(
                f"{c}.drag_sign must be 'physical' or 'printed' (got {self.drag_sign!r})"
            )
        if self.sway_coriolis not in ("printed", "standard"):
            raise ParameterError(
                f"{c}.sway_coriolis must be 'printed' or 'standard' (got {self.sway_coriolis!r})"
            )

    # --- derived quantities, Eq. (43) -------------------------------------------------
    @property
    def m11(self) -> float:
        """Surge inertia ``m - X_udot``."""
        return self.m - self.X_udot

    @property
    def m22(self) -> float:
        """Sway inertia ``m - Y_vdot``."""
        return self.m - self.Y_vdot

    @property
    def m33(self) -> float:
        """Yaw inertia ``Izz - N_rdot``."""
        return self.Izz - self.N_rdot  # type: ignore[operator]

    @property
    def alpha1(self) -> float:
        """Eq. (43): ``1 / (m - X_udot)``."""
        return 1.0 / self.m11

    @property
    def alpha2(self) -> float:
        """Eq. (43): ``1 / (m - Y_vdot)``."""
        return 1.0 / self.m22

    @property
    def alpha3(self) -> float:
        """Eq. (43): ``(l/2) / (Izz - N_rdot)``."""
        return 0.5 * self.l / self.m33

    def damping(self) -> tuple[float, float, float]:
        """Coefficients ``d`` with which drag enters (42) as ``-d * eta_i / m_ii``."""
        d = (self.D_u, self.D_v, self.D_r)
        return tuple(abs(x) for x in d) if self.drag_sign == "physical" else d  # type: ignore[return-value]

    def hot(self) -> AUVHot:
        """The parameters as the hot math reads them (:data:`AUVHot`): inertias, alphas, drags, reciprocals."""
        du, dv, dr = self.damping()
        csw = 1.0 if self.sway_coriolis == "printed" else -1.0
        return AUVHot(self.m11, self.m22, self.m33, self.alpha1, self.alpha2, self.alpha3, du, dv, dr, csw,
                      1.0 / self.m11, 1.0 / self.m22, 1.0 / self.m33, 1.0 / self.alpha1, 1.0 / self.alpha3)

    # --- construction helpers ---------------------------------------------------------
    def replace(self, **changes: Any) -> AUVParams:
        """Return a copy with ``changes`` applied (validated again)."""
        return dataclasses.replace(self, **changes)

    def perturbed(self, rel: Mapping[str, float]) -> AUVParams:
        """Return a copy whose numeric fields are scaled by ``1 + rel[name]``.

        Examples
        --------
        >>> round(AUVParams().perturbed({"m": 0.1}).m, 12)
        3.344
        """
        numeric = {f.name for f in dataclasses.fields(self) if f.name not in
                   ("drag_sign", "sway_coriolis")}
        out = {}
        for k, r in rel.items():
            if k not in numeric:
                raise ParameterError(f"AUVParams has no numeric field {k!r}; "
                                     f"choose one of {sorted(numeric)}")
            out[k] = getattr(self, k) * (1.0 + finite("perturbation", k, r))
        return self.replace(**out)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, source: str = "mapping") -> AUVParams:
        """Build from a mapping, rejecting unknown keys by name."""
        names = {f.name for f in dataclasses.fields(cls)}
        for k in data:
            if k not in names:
                raise ConfigError(f"{source}: unknown AUV parameter {k!r}; "
                                  f"valid keys are {', '.join(sorted(names))}")
        return cls(**dict(data))

    @classmethod
    def from_toml(cls, path: str | Path) -> AUVParams:
        """Load from a TOML file: keys at top level or in an ``[auv]`` table."""
        return load_params_toml(path)


def params_from_table(data: Mapping[str, Any], source: str) -> tuple[AUVParams, dict[str, Any]]:
    """The :class:`AUVParams` and ``[controller]`` table of a parameter file's contents (see
    :func:`read_params_file`); ``source`` names the file in errors."""
    data = dict(data)
    controller = data.pop("controller", {})
    if not isinstance(controller, dict):
        raise ConfigError(f"{source}: 'controller' must be a table ([controller]) of the controller's options")
    if "auv" in data:
        extra = set(data) - {"auv"}
        if extra:
            raise ConfigError(f"{source}: unexpected top-level key {sorted(extra)[0]!r} beside [auv] and [controller]")
        data = data["auv"]
        if not isinstance(data, dict):
            raise ConfigError(f"{source}: 'auv' must be a table")
    return AUVParams.from_mapping(data, source=source), controller


def params_table(params: AUVParams, controller: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The contents of a parameter file that :func:`params_from_table` reads back to ``params`` (and the
    ``[controller]`` table): every field of :class:`AUVParams`."""
    out: dict[str, Any] = {f.name: getattr(params, f.name) for f in dataclasses.fields(params)}
    if controller:
        out["controller"] = dict(controller)
    return out


def load_params_toml(path: str | Path) -> AUVParams:
    """Read :class:`AUVParams` from a TOML file (its ``[controller]`` table, if any, is ignored here).

    The keys are the field names of :class:`AUVParams`, at top level or in a
    table ``[auv]``.
    """
    return read_params_file(path)[0]


def read_params_file(path: str | Path, what: str = "params file") -> tuple[AUVParams, dict[str, Any]]:
    """Read a parameter file: the :class:`AUVParams` (top level or ``[auv]``) and the ``[controller]`` table.

    The ``[controller]`` table holds the controller's own options (its gains,
    ``[controller.observer]``, ``[controller.adaptation]``); it is ``{}``
    when absent. The registry checks its keys against the controller chosen. ``what`` names the file in
    errors (the CLI's option: ``--plant-params``).
    """
    p = Path(path)
    data = read_toml(p, what)
    return params_from_table(data, str(p))
