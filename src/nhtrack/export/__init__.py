"""A law leaves Python: C99 generated from its hot functions, an FMI 2.0 FMU, a ctypes binding (docs/export.md).

:class:`~nhtrack.export.library.CLaw` is the library of a controller and its
reference; :func:`~nhtrack.export.write.write_library` writes, builds and
checks it (``nhtrack export-c``); :func:`~nhtrack.export.fmu.write_fmu` builds
its FMU (``nhtrack export-fmu``); :class:`~nhtrack.export.binding.CompiledLaw`
loads it into Python, a sampled law for :class:`nhtrack.SampledIntegrator`
(software in the loop).
"""
from .binding import CompiledLaw
from .fmu import FMULaw, write_fmu
from .library import CLaw
from .write import write_library

__all__ = ["CLaw", "CompiledLaw", "write_library", "write_fmu", "FMULaw"]
