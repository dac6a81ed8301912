"""The exported C law as an FMI 2.0 co-simulation FMU, built from its sources, and driven through fmpy.

:func:`write_fmu` writes ``LAW.fmu``: ``modelDescription.xml``, the library's
sources with an FMI wrapper (``sources/``; the FMI headers come from fmpy,
the optional extra ``nhtrack[fmu]``), and the shared object compiled with the
machine's compiler (``binaries/linux64``).

The FMU's variables: the parameters (every number of ``params``, by its C
path, ``law.gains.k11`` ..., ``sample_time``) and the Boolean parameter
``use_reference_input``; the inputs, the measurement (``m.q1`` ...) and the
reference (``r.y1`` ... ``r.y2_ddd``, read when ``use_reference_input``);
the outputs, the commanded inputs and the diagnostics (by name), the law's
states (``xc[i]``, ``cs[i]``, read-only) and the Integer ``status`` (0 OK; the
C library's codes). ``fmi2ExitInitializationMode`` starts the law from the
measurement inputs set in initialization mode (its observers start there).
``fmi2DoStep`` needs a communication step equal to the sample time. The law samples once per communication point, at the first
read of an output after the inputs are set (or at ``fmi2DoStep``), so a
master that sets the measurement, reads the command and steps the plant
gets the zero-order hold of :class:`~nhtrack.solvers.sampled.SampledLaw`.
"""
from __future__ import annotations

import hashlib
import math
import os
import re
import shutil
import tempfile
import uuid
import weakref
import zipfile
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from .. import __version__
from ..errors import OutputError, ParameterError
from .binding import compile_shared
from .library import REFERENCE_NAMES, CLaw

__all__ = ["write_fmu", "FMULaw", "fmi_headers", "variables"]

_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")


def fmi_headers() -> Path:
    """The folder of fmpy's FMI 2.0 headers (``pip install 'nhtrack[fmu]'``)."""
    try:
        import fmpy
    except ImportError:
        raise ParameterError("an FMU needs fmpy (its FMI headers, and to check it): pip install 'nhtrack[fmu]'") \
            from None
    folder = Path(fmpy.__file__).parent / "c-code"
    if not all((folder / h).is_file() for h in _HEADERS):
        raise ParameterError(f"fmpy's FMI 2.0 headers are missing from {folder}; reinstall fmpy")
    return folder


def variables(lib: CLaw) -> list[dict[str, Any]]:
    """The FMU's Real variables in value-reference order: name, causality, C lvalue (of the component ``c``),
    start value."""
    out: list[dict[str, Any]] = []
    for path, value in lib.params_field().leaves():
        out.append({"name": path, "causality": "parameter", "c": f"c->p.{path}", "start": value})
    for f in lib.measurement_field().children:
        out.append({"name": f"m.{f.name}", "causality": "input", "c": f"c->m.{f.name}", "start": 0.0})
    for name in REFERENCE_NAMES:
        out.append({"name": f"r.{name}", "causality": "input", "c": f"c->r.{name}", "start": 0.0})
    for f in lib.output_field().children:
        out.append({"name": f.name, "causality": "output", "c": f"c->out.{f.name}", "law": True})
    s = lib.sizes
    for i in range(s["NC"]):
        out.append({"name": f"xc[{i}]", "causality": "output", "c": f"c->s.xc[{i}]"})
    for i in range(s["NCS"]):
        out.append({"name": f"cs[{i}]", "causality": "output", "c": f"c->s.cs[{i}]"})
    return out


def _xs_double(value: float) -> str:
    """A float as XML Schema's ``xs:double`` writes it (``INF``, ``-INF``, ``NaN``)."""
    v = float(value)
    if math.isnan(v):
        return "NaN"
    if math.isinf(v):
        return "INF" if v > 0 else "-INF"
    return repr(v)


def _model_description(lib: CLaw, guid: str) -> str:
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": lib.prefix, "guid": guid, "generationTool": f"nhtrack {__version__}",
        "description": f"the {lib.name} law of nhtrack, sampled every {lib.sample_time:g} s",
        "variableNamingConvention": "structured", "numberOfEventIndicators": "0"})
    ET.SubElement(root, "CoSimulation", {"modelIdentifier": lib.prefix,
                                         "canHandleVariableCommunicationStepSize": "false",
                                         "canBeInstantiatedOnlyOncePerProcess": "false",
                                         "canGetAndSetFMUstate": "false", "canSerializeFMUstate": "false"})
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0.0", "stepSize": repr(lib.sample_time)})
    mv = ET.SubElement(root, "ModelVariables")
    outputs = []
    reals = variables(lib)
    for vr, v in enumerate(reals):
        attrs = {"name": v["name"], "valueReference": str(vr), "causality": v["causality"]}
        if v["causality"] == "parameter":
            attrs.update(variability="fixed", initial="exact")
        elif v["causality"] == "output":
            attrs.update(variability="discrete", initial="calculated")
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        if v["causality"] == "output":
            ET.SubElement(sv, "Real")
            outputs.append(len(mv))
        else:
            ET.SubElement(sv, "Real", {"start": _xs_double(v["start"])})
    sv = ET.SubElement(mv, "ScalarVariable", {"name": "use_reference_input", "valueReference": "0",
                                              "causality": "parameter", "variability": "fixed", "initial": "exact",
                                              "description": "read the reference from the inputs r.*"})
    ET.SubElement(sv, "Boolean", {"start": "false" if lib.reference is not None else "true"})
    sv = ET.SubElement(mv, "ScalarVariable", {"name": "status", "valueReference": "0", "causality": "output",
                                              "variability": "discrete", "initial": "calculated",
                                              "description": "the last step's status (0 OK)"})
    ET.SubElement(sv, "Integer")
    outputs.append(len(mv))
    ms = ET.SubElement(root, "ModelStructure")
    o, iu = ET.SubElement(ms, "Outputs"), ET.SubElement(ms, "InitialUnknowns")
    for index in outputs:
        ET.SubElement(o, "Unknown", {"index": str(index)})
        ET.SubElement(iu, "Unknown", {"index": str(index)})
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"

#: the FMI 2.0 functions the FMU has but does not support: (name, parameters, what they return)
_STUBS = (
    ("fmi2GetFMUstate", "fmi2Component comp, fmi2FMUstate *state", "fmi2Error"),
    ("fmi2SetFMUstate", "fmi2Component comp, fmi2FMUstate state", "fmi2Error"),
    ("fmi2FreeFMUstate", "fmi2Component comp, fmi2FMUstate *state", "fmi2Error"),
    ("fmi2SerializedFMUstateSize", "fmi2Component comp, fmi2FMUstate state, size_t *size", "fmi2Error"),
    ("fmi2SerializeFMUstate", "fmi2Component comp, fmi2FMUstate state, fmi2Byte bytes[], size_t size", "fmi2Error"),
    ("fmi2DeSerializeFMUstate", "fmi2Component comp, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state",
     "fmi2Error"),
    ("fmi2GetDirectionalDerivative", "fmi2Component comp, const fmi2ValueReference u[], size_t nu, "
     "const fmi2ValueReference z[], size_t nz, const fmi2Real du[], fmi2Real dz[]", "fmi2Error"),
    ("fmi2SetRealInputDerivatives", "fmi2Component comp, const fmi2ValueReference vr[], size_t n, "
     "const fmi2Integer order[], const fmi2Real value[]", "fmi2Error"),
    ("fmi2GetRealOutputDerivatives", "fmi2Component comp, const fmi2ValueReference vr[], size_t n, "
     "const fmi2Integer order[], fmi2Real value[]", "fmi2Error"),
    ("fmi2CancelStep", "fmi2Component comp", "fmi2Error"),
    *((f"fmi2Get{kind}Status", f"fmi2Component comp, const fmi2StatusKind s, {ctype} *value", "fmi2Discard")
      for kind, ctype in (("", "fmi2Status"), ("Real", "fmi2Real"), ("Integer", "fmi2Integer"),
                          ("Boolean", "fmi2Boolean"), ("String", "fmi2String"))),
)


def _stubs() -> str:
    """The C of :data:`_STUBS`: each ignores its arguments and returns its status."""
    out = []
    for name, params, result in _STUBS:
        names = [re.sub(r"\W", "", p.split()[-1].split("[")[0]) for p in params.split(",")]
        unused = " ".join(f"UNUSED({n});" for n in names)
        out.append(f"fmi2Status {name}({params})\n{{\n    {unused}\n    return {result};\n}}")
    return "\n\n".join(out)


def _wrapper(lib: CLaw) -> str:
    reals = variables(lib)
    get_cases = "\n".join(f"    case {vr}: return &{v['c']};" for vr, v in enumerate(reals))
    n_params = sum(v["causality"] == "parameter" for v in reals)
    n_inputs = sum(v["causality"] == "input" for v in reals)
    law_outputs = [vr for vr, v in enumerate(reals) if v.get("law")]
    text = _WRAPPER.replace("@P@", lib.prefix).replace("@CASES@", get_cases).replace("@STUBS@", _stubs())
    text = text.replace("@NREAL@", str(len(reals))).replace("@NPARAM@", str(n_params))
    text = text.replace("@NINPUT@", str(n_inputs)).replace("@FIRST_LAW@", str(law_outputs[0]))
    text = text.replace("@LAST_LAW@", str(law_outputs[-1])).replace("@HASREF@", str(int(lib.reference is not None)))
    return text


def _is_fmu(path: Path) -> bool:
    try:
        with zipfile.ZipFile(path) as z:
            return "modelDescription.xml" in z.namelist()
    except (OSError, zipfile.BadZipFile):
        return False


def write_fmu(lib: CLaw, out: str | Path) -> Path:
    """Build the FMU of ``lib`` at ``out`` (a ``.fmu`` file, replaced atomically); its path."""
    target = Path(out)
    if target.suffix != ".fmu":
        raise ParameterError(f"--out {str(target)!r}: an FMU's file name ends in .fmu")
    if target.exists() and not target.is_file():
        raise ParameterError(f"--out {str(target)!r} exists and is not a file")
    if target.exists() and not _is_fmu(target):
        raise ParameterError(f"--out {str(target)!r} exists and is not an FMU (no modelDescription.xml in it): give "
                             "a new file name")
    if not target.parent.is_dir():
        raise ParameterError(f"--out {str(target)!r}: the folder {str(target.parent)!r} does not exist")
    headers = fmi_headers()
    files = dict(lib.files())
    files["fmu.c"] = _wrapper(lib)
    guid = "{" + str(uuid.UUID(hashlib.sha1("".join(files.values()).encode()).hexdigest()[:32])) + "}"
    with tempfile.TemporaryDirectory(prefix="nhtrack-fmu-") as tmp:
        root = Path(tmp)
        src = root / "sources"
        src.mkdir()
        for name in (f"{lib.prefix}.c", f"{lib.prefix}.h", "fmu.c", "README.md"):
            (src / name).write_text(files[name])
        for h in _HEADERS:
            shutil.copy(headers / h, src / h)
        (root / "modelDescription.xml").write_text(_model_description(lib, guid))
        binaries = root / "binaries" / "linux64"
        binaries.mkdir(parents=True)
        compile_shared([src / f"{lib.prefix}.c", src / "fmu.c"], binaries / f"{lib.prefix}.so", "double",
                       include=[src], flags="-std=c99 -O2 -Wall -Wextra")
        staged = target.parent / f".{target.name}.{os.getpid()}.tmp"
        try:
            with zipfile.ZipFile(staged, "w", zipfile.ZIP_DEFLATED) as z:
                for path in sorted(root.rglob("*")):
                    if path.is_file():
                        z.write(path, path.relative_to(root).as_posix())
            os.replace(staged, target)
        except OSError as exc:
            staged.unlink(missing_ok=True)
            raise OutputError(f"cannot write {str(target)!r}: {exc.strerror or exc}") from None
    return target


class FMULaw:
    """An exported FMU driven through fmpy as a sampled law (:mod:`nhtrack.solvers.sampled`): software in the
    loop through the FMI interface."""

    def __init__(self, path: str | Path, lib: CLaw) -> None:
        try:
            from fmpy import extract, read_model_description
            from fmpy.fmi2 import FMU2Slave
        except ImportError:
            raise ParameterError("driving an FMU needs fmpy: pip install 'nhtrack[fmu]'") from None
        self.lib = lib
        self.md = read_model_description(str(path))
        self.unzipped = extract(str(path))
        weakref.finalize(self, shutil.rmtree, self.unzipped, True)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipped,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="nhtrack")
        self.fmu.instantiate()
        self.has_reference = lib.reference is not None
        names = [f.name for f in lib.measurement_field().children]
        self._m = [self.vr[f"m.{n}"] for n in names]
        self._r = [self.vr[f"r.{n}"] for n in REFERENCE_NAMES]
        outs = [f.name for f in lib.output_field().children]
        self._u, self._diag = [self.vr[n] for n in outs[:lib.sizes["NU"]]], [self.vr[n] for n in outs[lib.sizes["NU"]:]]
        self._xc = [self.vr[f"xc[{i}]"] for i in range(lib.sizes["NC"])]
        self._cs = [self.vr[f"cs[{i}]"] for i in range(lib.sizes["NCS"])]
        self.t = 0.0

    def start(self, t0: float = 0.0, m0: Any = None) -> None:
        self.fmu.setupExperiment(startTime=float(t0))
        self.fmu.enterInitializationMode()
        if m0 is not None:
            self.fmu.setReal(self._m, [float(v) for v in m0])
        self.fmu.exitInitializationMode()
        self.t = float(t0)

    @property
    def xc(self) -> tuple:
        return tuple(self.fmu.getReal(self._xc)) if self._xc else ()

    @property
    def cs(self) -> tuple:
        return tuple(self.fmu.getReal(self._cs)) if self._cs else ()

    def step(self, m: Any, r: Any = None) -> tuple[int, tuple, tuple]:
        self.fmu.setReal(self._m, [float(v) for v in m])
        if r is not None:
            self.fmu.setReal(self._r, [float(v) for v in r])
        u = tuple(self.fmu.getReal(self._u))
        diag = tuple(self.fmu.getReal(self._diag)) if self._diag else ()
        status = int(self.fmu.getInteger([self.vr["status"]])[0])
        if status:
            return status, (), ()
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=self.lib.sample_time)
        self.t += self.lib.sample_time
        return 0, u, diag

    def close(self) -> None:
        """End the instance (its extracted folder goes when this object does)."""
        self.fmu.terminate()
        self.fmu.freeInstance()


_WRAPPER = r"""/* fmu.c: the FMI 2.0 co-simulation interface of @P@ (generated by nhtrack; do not edit). */
#include <string.h>

#include "fmi2Functions.h"
#include "@P@.h"

#define UNUSED(x) (void)(x)

typedef struct {
    @P@_params p;
    @P@_state s;
    @P@_measurement m;
    @P@_reference r;
    @P@_output out;
    fmi2Boolean use_reference;
    fmi2Integer status;
    int sampled;                  /* the law has sampled at this communication point */
    int initialised;
    fmi2CallbackFunctions cb;
    fmi2String name;
} Component;

static void say(Component *c, fmi2Status st, const char *msg)
{
    if (c && c->cb.logger) {
        c->cb.logger(c->cb.componentEnvironment, c->name, st, st == fmi2OK ? "info" : "error", msg);
    }
}

static nhtrack_real *real_at(Component *c, fmi2ValueReference vr)
{
    switch (vr) {
@CASES@
    default: return 0;
    }
}

static fmi2Status sample(Component *c)
{
    int st;
    if (c->sampled) {
        return fmi2OK;
    }
    st = @P@_step(&c->s, &c->p, &c->m, (c->use_reference || !@HASREF@) ? &c->r : 0, &c->out);
    c->status = st;
    c->sampled = 1;
    if (st != NHTRACK_OK) {
        say(c, fmi2Error, "the law's step failed: see the output status (4: a non-finite input, 5: no value)");
        return fmi2Error;
    }
    return fmi2OK;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean on, size_t n, const fmi2String cats[])
{
    UNUSED(comp); UNUSED(on); UNUSED(n); UNUSED(cats);
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging)
{
    Component *c;
    UNUSED(guid); UNUSED(location); UNUSED(visible); UNUSED(logging);
    if (type != fmi2CoSimulation || !cb || !cb->allocateMemory || !cb->freeMemory) {
        return 0;
    }
    c = (Component *)cb->allocateMemory(1, sizeof(Component));
    if (!c) {
        return 0;
    }
    memset(c, 0, sizeof(Component));
    c->cb = *cb;
    c->name = name;
    @P@_default_params(&c->p);
    c->use_reference = @HASREF@ ? fmi2False : fmi2True;
    return c;
}

void fmi2FreeInstance(fmi2Component comp)
{
    Component *c = (Component *)comp;
    if (c) {
        c->cb.freeMemory(c);
    }
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDefined, fmi2Real stop)
{
    Component *c = (Component *)comp;
    UNUSED(tolDefined); UNUSED(tol); UNUSED(stopDefined); UNUSED(stop);
    if (!c) {
        return fmi2Error;
    }
    c->s.t0 = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) { return comp ? fmi2OK : fmi2Error; }

fmi2Status fmi2ExitInitializationMode(fmi2Component comp)
{
    Component *c = (Component *)comp;
    if (!c) {
        return fmi2Error;
    }
    if (@P@_init(&c->s, &c->p, &c->m, c->s.t0) != NHTRACK_OK) {
        say(c, fmi2Error, "init failed: a parameter is NaN, the sample time is not positive, or m is not finite");
        return fmi2Error;
    }
    c->initialised = 1;
    c->sampled = 0;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) { return comp ? fmi2OK : fmi2Error; }

fmi2Status fmi2Reset(fmi2Component comp)
{
    Component *c = (Component *)comp;
    if (!c) {
        return fmi2Error;
    }
    memset(&c->s, 0, sizeof(c->s));
    c->initialised = 0;
    c->sampled = 0;
    c->status = 0;
    @P@_default_params(&c->p);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Real value[])
{
    Component *c = (Component *)comp;
    size_t i;
    if (!c) {
        return fmi2Error;
    }
    for (i = 0; i < n; ++i) {
        nhtrack_real *at = real_at(c, vr[i]);
        if (!at) {
            return fmi2Error;
        }
        if (c->initialised && vr[i] >= @FIRST_LAW@ && vr[i] <= @LAST_LAW@ && sample(c) != fmi2OK) {
            return fmi2Error;
        }
        value[i] = (fmi2Real)*at;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2Real value[])
{
    Component *c = (Component *)comp;
    size_t i;
    if (!c) {
        return fmi2Error;
    }
    for (i = 0; i < n; ++i) {
        nhtrack_real *at = real_at(c, vr[i]);
        if (!at || vr[i] >= @NPARAM@ + @NINPUT@ || (vr[i] < @NPARAM@ && c->initialised)) {
            say(c, fmi2Error, "fmi2SetReal: not an input (or a parameter after initialization)");
            return fmi2Error;
        }
        *at = (nhtrack_real)value[i];
        if (vr[i] >= @NPARAM@) {
            c->sampled = 0;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Integer value[])
{
    Component *c = (Component *)comp;
    size_t i;
    if (!c) {
        return fmi2Error;
    }
    for (i = 0; i < n; ++i) {
        if (vr[i] != 0) {
            return fmi2Error;
        }
        if (c->initialised) {
            sample(c);
        }
        value[i] = c->status;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[])
{
    UNUSED(comp); UNUSED(vr); UNUSED(value);
    return n ? fmi2Error : fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[])
{
    Component *c = (Component *)comp;
    size_t i;
    if (!c) {
        return fmi2Error;
    }
    for (i = 0; i < n; ++i) {
        if (vr[i] != 0) {
            return fmi2Error;
        }
        value[i] = c->use_reference;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[])
{
    Component *c = (Component *)comp;
    size_t i;
    if (!c || c->initialised) {
        return fmi2Error;
    }
    for (i = 0; i < n; ++i) {
        if (vr[i] != 0 || (!@HASREF@ && !value[i])) {
            return fmi2Error;
        }
        c->use_reference = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2String value[])
{
    UNUSED(comp); UNUSED(vr); UNUSED(value);
    return n ? fmi2Error : fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2String value[])
{
    UNUSED(comp); UNUSED(vr); UNUSED(value);
    return n ? fmi2Error : fmi2OK;
}

@STUBS@

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    Component *c = (Component *)comp;
    double dt, now;
    UNUSED(noSetPrior);
    if (!c || !c->initialised) {
        return fmi2Error;
    }
    dt = (double)c->p.sample_time;
    now = (double)c->s.t0 + (double)c->s.k * dt;
    if (h < dt * (1.0 - 1e-9) || h > dt * (1.0 + 1e-9)) {
        say(c, fmi2Error, "fmi2DoStep: the communication step must equal the sample time");
        return fmi2Error;
    }
    if (c->sampled ? (t < now - dt * (1.0 + 1e-6) || t > now - dt * (1.0 - 1e-6))
                   : (t < now - dt * 1e-6 || t > now + dt * 1e-6)) {
        say(c, fmi2Error, "fmi2DoStep: the communication point is not the law's next sample");
        return fmi2Error;
    }
    if (sample(c) != fmi2OK) {
        return fmi2Error;
    }
    c->sampled = 0;
    return fmi2OK;
}
"""
