"""Frozen, validated parameter, gain and option objects.

The numbers come from Section 6 of the paper (Eqs. (42)-(43)). Where the paper
is silent or misprinted, the choice made here is documented on the field (see
also ``README.md``, section *Where we depart from the paper*).
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from .errors import ConfigError, ParameterError

__all__ = [
    "AUVParams",
    "Gains",
    "DEFAULT_GAINS",
    "PlantOptions",
    "DEFAULT_OPTIONS",
    "load_params_toml",
    "parse_floats",
]

DragSign = Literal["physical", "printed"]
SwayCoriolis = Literal["printed", "standard"]

# Layout of the packed parameter vector consumed by the hot math (model/auv.py).
# The last five are reciprocals, so that the hot math multiplies instead of dividing.
(P_M11, P_M22, P_M33, P_A1, P_A2, P_A3, P_DU, P_DV, P_DR, P_CSW,
 P_IM11, P_IM22, P_IM33, P_IA1, P_IA3) = range(15)
N_PACKED_PARAMS = 15

# Layout of the packed gain vector consumed by control/geometric.py.
G_K11, G_K12, G_K21, G_K22, G_K2, G_K3, G_K4 = range(7)
N_PACKED_GAINS = 7


def _finite(cls: str, name: str, value: Any) -> float:
    """``value`` as a finite float; strings and booleans are refused (``"3.5"`` and ``true`` are typos)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(
            f"{cls}.{name} must be a real number (got {value!r}); pass a float"
        )
    x = float(value)
    if not math.isfinite(x):
        raise ParameterError(f"{cls}.{name} must be finite (got {x}); pass a finite float")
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
        Yaw moment of inertia [kg m^2]. The paper does not give it (NOTES 7).
        ``None`` selects the slender-rod value ``m l^2 / 12`` (0.0633 for the
        paper's m and l).
    X_udot, Y_vdot, N_rdot : float
        Added-mass derivatives. Paper: -0.3852, -2.5166, -0.0091.
    D_u, D_v, D_r : float
        Linear drag derivatives as printed in the paper: -0.18, -19.9, -1.8.
    drag_sign : {"physical", "printed"}
        How the drag derivatives enter Eq. (42) (NOTES 8). ``"printed"`` uses
        (42) literally, so the negative derivatives give *negative* damping.
        ``"physical"`` (default) uses ``|D|`` so that drag opposes motion. The
        default is physical because the paper's closed-loop figures do not
        depend on the reading (the feedback (22) cancels f exactly), while every
        mismatched-model or open-loop run does, and there only the physical
        reading describes a real vehicle.
    sway_coriolis : {"printed", "standard"}
        Sign of the Coriolis term in the sway row f2 of (42) (NOTES 9).
        ``"printed"`` (default, faithful) is ``+m11 u r``; ``"standard"`` is the
        3-DOF marine-craft form ``-m11 u r``. Under the constraint it only
        changes the reaction force lambda.

    Examples
    --------
    >>> p = AUVParams()
    >>> round(p.m11, 4), round(p.alpha3, 4)
    (3.4252, 3.4514)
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
            object.__setattr__(self, f, _finite(c, f, getattr(self, f)))
        if self.Izz is None:
            object.__setattr__(self, "Izz", self.m * self.l**2 / 12.0)
        object.__setattr__(self, "Izz", _finite(c, "Izz", self.Izz))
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

    def to_array(self) -> np.ndarray:
        """Pack into the float vector read by the hot math (layout ``P_*``)."""
        du, dv, dr = self.damping()
        csw = 1.0 if self.sway_coriolis == "printed" else -1.0
        return np.array([self.m11, self.m22, self.m33, self.alpha1, self.alpha2, self.alpha3,
                         du, dv, dr, csw, 1.0 / self.m11, 1.0 / self.m22, 1.0 / self.m33,
                         1.0 / self.alpha1, 1.0 / self.alpha3], dtype=float)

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
            out[k] = getattr(self, k) * (1.0 + _finite("perturbation", k, r))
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


def load_params_toml(path: str | Path) -> AUVParams:
    """Read :class:`AUVParams` from a TOML file.

    The keys are the field names of :class:`AUVParams`, at top level or in a
    table ``[auv]``.
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"params file {str(p)!r} not found; pass an existing TOML file") from None
    except (OSError, UnicodeDecodeError) as exc:
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else type(exc).__name__
        raise ConfigError(f"params file {str(p)!r} cannot be read ({why}); pass a TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"params file {str(p)!r} is not valid TOML: {exc}") from None
    if "auv" in data:
        extra = set(data) - {"auv"}
        if extra:
            raise ConfigError(f"{p}: unexpected top-level key {sorted(extra)[0]!r} beside [auv]")
        data = data["auv"]
        if not isinstance(data, dict):
            raise ConfigError(f"{p}: 'auv' must be a table")
    return AUVParams.from_mapping(data, source=str(p))


def parse_floats(text: str, n: int, name: str) -> tuple[float, ...]:
    """Parse ``"a,b,c"`` into ``n`` finite floats, naming ``name`` on error.

    Examples
    --------
    >>> parse_floats("1, 5,25,10", 4, "--gains")
    (1.0, 5.0, 25.0, 10.0)
    """
    parts = [s.strip() for s in str(text).split(",")]
    if len(parts) != n:
        raise ParameterError(f"{name} needs {n} comma-separated numbers (got {len(parts)}: {text!r})")
    out = []
    for s in parts:
        try:
            x = float(s)
        except ValueError:
            raise ParameterError(f"{name}: {s!r} is not a number") from None
        if not math.isfinite(x):
            raise ParameterError(f"{name}: {s!r} is not finite")
        out.append(x)
    return tuple(out)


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
    The paper gives no gains (NOTES 10). The default (1, 5, 25, 10) respects the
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
            v = _finite("Gains", f, getattr(self, f))
            if v <= 0:
                raise ParameterError(f"Gains.{f} must be > 0 (got {v}); pass a positive gain")
            object.__setattr__(self, f, v)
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
        if np.linalg.eigvalsh(0.5 * (a + a.T)).min() <= 0:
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

    def to_array(self) -> np.ndarray:
        """Pack as ``[K11, K12, K21, K22, k2, k3, k4]`` (layout ``G_*``)."""
        K = self._K1
        return np.array([K[0, 0], K[0, 1], K[1, 0], K[1, 1], self.k2, self.k3, self.k4])

    @classmethod
    def parse(cls, text: str) -> Gains:
        """Parse ``"k1,k2,k3,k4"`` (the CLI form)."""
        return cls(*parse_floats(text, 4, "--gains"))


DEFAULT_GAINS = Gains()


# Layout of the packed plant-option vector consumed by the compiled engine (sim/engine.py).
(O_UMAX, O_DMAX, O_TAU, O_CX, O_CY, O_NQ, O_NTH, O_NV, O_NR, O_NDT, O_SEED) = range(11)
N_PACKED_OPTIONS = 11
#: seeds are carried exactly in a float64 slot of the packed options
MAX_SEED = 2**53 - 1


@dataclass(frozen=True)
class PlantOptions:
    """What separates a real vehicle from the ideal plant: limits, lag, noise, current.

    Parameters
    ----------
    u_max : float
        Thrust limit ``u1 <= u_max`` [N] of (8); ``inf`` (default) for none.
    delta_max : float
        Thruster deflection limit ``|u2| <= delta_max`` [rad], in (0, pi]; pi for none.
    tau : float
        Time constant [s] of a first-order actuator lag on the applied ``ubar``
        (``ubar_a' = (sat(ubar) - ubar_a) / tau``, starting at rest); 0 for none.
    current : (float, float)
        Constant, irrotational ocean current in the inertial frame [m/s]. The
        plant's velocity states are then relative to the water.
    noise_q, noise_theta, noise_v, noise_r : float
        Standard deviations of the measurement noise on the position [m], the
        heading [rad], the body speeds ``eta1, eta2`` [m/s] and the yaw rate
        [rad/s]. The controller sees ``x + n(t)`` (its terminal switch too);
        metrics use the true state.
    noise_dt : float
        Knot spacing [s] of the noise: i.i.d. Gaussian knots every ``noise_dt``,
        linear in between, so that the closed loop stays an ODE.
    seed : int
        Seed of the noise, in ``[0, 2**53)``. The same seed gives the same noise.

    Examples
    --------
    >>> PlantOptions(u_max=20.0).to_array()[:3].tolist()
    [20.0, 3.141592653589793, 0.0]
    >>> PlantOptions(tau=-1)
    Traceback (most recent call last):
    ...
    nhtrack.errors.ParameterError: PlantOptions.tau must be >= 0 (got -1.0); 0 means no actuator lag
    """

    u_max: float = math.inf
    delta_max: float = math.pi
    tau: float = 0.0
    current: tuple[float, float] = (0.0, 0.0)
    noise_q: float = 0.0
    noise_theta: float = 0.0
    noise_v: float = 0.0
    noise_r: float = 0.0
    noise_dt: float = 0.01
    seed: int = 0

    def __post_init__(self) -> None:
        c = "PlantOptions"
        u = math.nan if isinstance(self.u_max, (bool, np.bool_)) or not isinstance(
            self.u_max, (int, float, np.integer, np.floating)) else float(self.u_max)
        if not (u > 0):
            raise ParameterError(f"{c}.u_max must be > 0 (got {self.u_max!r}); use inf for no thrust limit")
        object.__setattr__(self, "u_max", u)
        d = _finite(c, "delta_max", self.delta_max)
        if not (0 < d <= math.pi):
            raise ParameterError(f"{c}.delta_max must be in (0, pi] (got {d}); pi means no deflection limit")
        object.__setattr__(self, "delta_max", d)
        for f, why in (("tau", "0 means no actuator lag"), ("noise_q", "0 means no noise"),
                       ("noise_theta", "0 means no noise"), ("noise_v", "0 means no noise"),
                       ("noise_r", "0 means no noise")):
            v = _finite(c, f, getattr(self, f))
            if v < 0:
                raise ParameterError(f"{c}.{f} must be >= 0 (got {v}); {why}")
            object.__setattr__(self, f, v)
        ndt = _finite(c, "noise_dt", self.noise_dt)
        if ndt <= 0:
            raise ParameterError(f"{c}.noise_dt must be > 0 (got {ndt}); pass the noise knot spacing in s")
        object.__setattr__(self, "noise_dt", ndt)
        try:
            cur = tuple(_finite(c, "current", x) for x in self.current)
        except (TypeError, ParameterError):
            cur = ()
        if len(cur) != 2:
            raise ParameterError(f"{c}.current must be two finite numbers (got {self.current!r}); pass (cx, cy)")
        object.__setattr__(self, "current", cur)
        s = self.seed
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or not (0 <= int(s) <= MAX_SEED):
            raise ParameterError(f"{c}.seed must be an integer in [0, 2**53) (got {s!r})")
        object.__setattr__(self, "seed", int(s))

    @property
    def has_noise(self) -> bool:
        return self.noise_q + self.noise_theta + self.noise_v + self.noise_r > 0

    def to_array(self) -> np.ndarray:
        """Pack in the layout ``O_*`` of the engine."""
        return np.array([self.u_max, self.delta_max, self.tau, self.current[0], self.current[1], self.noise_q,
                         self.noise_theta, self.noise_v, self.noise_r, self.noise_dt, float(self.seed)])

    def replace(self, **changes: Any) -> PlantOptions:
        return dataclasses.replace(self, **changes)


DEFAULT_OPTIONS = PlantOptions()
