"""The exported C law, compiled and called from Python through ``ctypes``: tests, software in the loop, users.

:class:`CompiledLaw` writes a :class:`~nhtrack.export.library.CLaw`'s files,
compiles them with the machine's C compiler (``$CC``, else ``gcc`` or ``cc``)
with the library's warning flags, and loads the shared object. It is a
sampled law (:mod:`nhtrack.solvers.sampled`): ``SampledIntegrator(law=...)``
runs it in the loop in place of the Python law.
"""
from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any


from ..errors import ParameterError
from .layout import ctypes_type
from .library import CLaw
from .templates import CFLAGS

__all__ = ["CompiledLaw", "compiler", "compile_shared", "REALS"]

#: the scalar types the library builds with, and their ctypes
REALS = {"double": ctypes.c_double, "float": ctypes.c_float}


def compiler() -> str:
    """The C compiler: ``$CC``, else ``gcc``, else ``cc``; a one-line error if there is none (or ``$CC``
    names none)."""
    cc = os.environ.get("CC", "").strip()
    if cc:
        if not shutil.which(cc.split()[0]):
            raise ParameterError(f"CC={cc!r} is not a program on this machine: set CC to a C compiler, or unset it")
        return cc
    for name in ("gcc", "cc"):
        if shutil.which(name):
            return name
    raise ParameterError("no C compiler found: install gcc (Debian: apt-get install gcc) or set CC")


def compile_shared(sources: Sequence[Path], out: Path, real: str = "double", include: Sequence[Path] = (),
                   flags: str = CFLAGS, shared: bool = True) -> Path:
    """Compile ``sources`` into the shared object ``out`` (``shared=False``: a program) with
    ``-DNHTRACK_REAL=real``; a one-line error with the compiler's first lines."""
    if real not in REALS:
        raise ParameterError(f"real must be one of {', '.join(REALS)} (got {real!r})")
    cmd = [*compiler().split(), *flags.split(), f"-DNHTRACK_REAL={real}", *(("-fPIC", "-shared") if shared else ()),
           *(f"-I{p}" for p in include), *map(str, sources), "-o", str(out), "-lm"]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode:
        first = " | ".join(line.replace(f"{sources[0].parent}/", "") for line in done.stderr.strip().splitlines()[:3])
        raise ParameterError(f"the C compiler {cmd[0]!r} failed on {sources[0].name} (exit {done.returncode})"
                             f"{': ' + first if first else ''}")
    return out


class CompiledLaw:
    """``lib`` compiled (in ``folder``, a fresh temporary one if None) and loaded, with its default
    parameters in :attr:`params` (a ``ctypes`` structure: change a field to tune the C law)."""

    def __init__(self, lib: CLaw, folder: str | Path | None = None, real: str = "double") -> None:
        if not isinstance(lib, CLaw):
            raise ParameterError(f"CompiledLaw needs a CLaw (got {type(lib).__name__})")
        self.lib, self.real = lib, real
        self._tmp = None if folder is not None else tempfile.TemporaryDirectory(prefix="nhtrack-c-")
        self.folder = Path(folder if folder is not None else self._tmp.name)
        self.folder.mkdir(parents=True, exist_ok=True)
        for name, text in lib.files().items():
            (self.folder / name).write_text(text)
        so = compile_shared([self.folder / f"{lib.prefix}.c"], self.folder / f"lib{lib.prefix}_{real}.so", real)
        self.dll = ctypes.CDLL(str(so))
        self._bind()

    def _bind(self) -> None:
        lib, c_real = self.lib, REALS[self.real]
        self.Params = ctypes_type(lib.params_field(), c_real)
        self.Measurement = ctypes_type(lib.measurement_field(), c_real)
        self.Output = ctypes_type(lib.output_field(), c_real)
        self.Reference = ctypes_type(lib.reference_field(), c_real)
        s = lib.sizes
        self.State = type("C_state", (ctypes.Structure,), {"_fields_": [
            ("t0", c_real), ("k", ctypes.c_ulong), ("xc", c_real * max(s["NC"], 1)),
            ("cs", c_real * max(s["NCS"], 1)), ("guard", c_real), ("ready", ctypes.c_int)]})
        self.params, self.state = self.Params(), self.State()
        self._fn("default_params", None, ctypes.POINTER(self.Params))(ctypes.byref(self.params))
        ptr = ctypes.POINTER
        arr = ptr(c_real)
        self._init = self._fn("init", ctypes.c_int, ptr(self.State), ptr(self.Params), ptr(self.Measurement), c_real)
        self._step = self._fn("step", ctypes.c_int, ptr(self.State), ptr(self.Params), ptr(self.Measurement),
                              ptr(self.Reference), ptr(self.Output))
        self._law = self._fn("law", ctypes.c_int, c_real, arr, arr, arr, arr, ptr(self.Params), arr, arr, arr)
        self._guard = self._fn("guard", c_real, c_real, arr, arr, arr, ptr(self.Params))
        self._jump = self._fn("jump", None, c_real, arr, arr, arr, ptr(self.Params), arr)
        self._ref = self._fn("reference_values", ctypes.c_int, c_real, ptr(self.Params), arr)

    def _fn(self, name: str, restype: Any, *argtypes: Any) -> Any:
        f = getattr(self.dll, f"{self.lib.prefix}_{name}")
        f.restype, f.argtypes = restype, list(argtypes)
        return f

    def _array(self, values: Sequence[float], n: int) -> Any:
        out = (REALS[self.real] * max(n, 1))()
        for i, v in enumerate(values):
            out[i] = float(v)
        return out

    # -- the sampled law --------------------------------------------------------------------------------
    @property
    def has_reference(self) -> bool:
        return self.lib.reference is not None

    @property
    def xc(self) -> tuple:
        return tuple(self.state.xc[:self.lib.sizes["NC"]])

    @property
    def cs(self) -> tuple:
        return tuple(self.state.cs[:self.lib.sizes["NCS"]])

    def start(self, t0: float = 0.0, m0: Sequence[float] | None = None) -> None:
        m = None if m0 is None else ctypes.byref(self.Measurement(*map(float, m0)))
        status = self._init(ctypes.byref(self.state), ctypes.byref(self.params), m, float(t0))
        if status:
            raise ParameterError(f"{self.lib.prefix}_init failed with status {status} (3: a parameter is NaN or "
                                 "the sample time is not positive; 4: a non-finite first measurement)")

    def step(self, m: Sequence[float], r: Sequence[float] | None = None) -> tuple[int, tuple, tuple]:
        out = self.Output()
        ref = None if r is None else ctypes.byref(self.Reference(*map(float, r)))
        status = self._step(ctypes.byref(self.state), ctypes.byref(self.params),
                            ctypes.byref(self.Measurement(*map(float, m))), ref, ctypes.byref(out))
        if status:
            return status, (), ()
        values = tuple(getattr(out, f[0]) for f in self.Output._fields_)
        nu = self.lib.sizes["NU"]
        return status, values[:nu], values[nu:]

    # -- the law at one instant ---------------------------------------------------------------------------
    def law(self, t: float, m: Sequence[float], r: Sequence[float], xc: Sequence[float] = (),
            cs: Sequence[float] = ()) -> tuple[tuple, tuple, tuple]:
        s = self.lib.sizes
        u, dxc, diag = self._array((), s["NU"]), self._array((), s["NC"]), self._array((), s["ND"])
        self._law(float(t), self._array(m, s["NM"]), self._array(r, 8), self._array(xc, s["NC"]),
                  self._array(cs, s["NCS"]), ctypes.byref(self.params), u, dxc, diag)
        return tuple(u[:s["NU"]]), tuple(dxc[:s["NC"]]), tuple(diag[:s["ND"]])

    def guard(self, t: float, m: Sequence[float], r: Sequence[float], cs: Sequence[float]) -> float:
        s = self.lib.sizes
        return float(self._guard(float(t), self._array(m, s["NM"]), self._array(r, 8), self._array(cs, s["NCS"]),
                                 ctypes.byref(self.params)))

    def jump(self, t: float, m: Sequence[float], r: Sequence[float], cs: Sequence[float]) -> tuple:
        s = self.lib.sizes
        out = self._array((), s["NCS"])
        self._jump(float(t), self._array(m, s["NM"]), self._array(r, 8), self._array(cs, s["NCS"]),
                   ctypes.byref(self.params), out)
        return tuple(out[:s["NCS"]])

    def reference(self, t: float) -> tuple:
        out = self._array((), 8)
        if self._ref(float(t), ctypes.byref(self.params), out):
            raise ParameterError(f"{self.lib.prefix} has no built-in reference")
        return tuple(out)
