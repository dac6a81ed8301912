"""The C library's data: named structs of ``nhtrack_real`` described once, printed as C and as ctypes.

A :class:`Field` describes a parameter struct (a component's ``hot_params()``,
nested NamedTuples of floats and float tuples), a measurement or an output.
The same description gives the C ``typedef``, the ``ctypes.Structure`` of the
binding, the symbols a traced function reads with their C access paths, and
the default values.

Examples
--------
>>> from nhtrack.structs import struct
>>> P = struct("P", ("a", "b"), {"b": 2})
>>> f = describe(P(1.0, (2.0, 3.0)), "params")
>>> print(typedefs(f, "nh_demo"))
typedef struct {
    nhtrack_real a;
    nhtrack_real b[2];
} nh_demo_params;
>>> [n for n, _ in f.leaves()]
['a', 'b[0]', 'b[1]']
"""
from __future__ import annotations

import ctypes
import keyword
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..errors import ParameterError
from .trace import Input

__all__ = ["Field", "describe", "flat", "typedefs", "ctypes_type", "symbols", "c_name", "C_KEYWORDS"]

C_KEYWORDS = frozenset("""auto break case char const continue default do double else enum extern float for goto if
inline int long register restrict return short signed sizeof static struct switch typedef union unsigned void
volatile while _Bool _Complex _Imaginary""".split())
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


#: the longest C name a library gives a part (its files and functions carry it)
MAX_NAME = 48


def c_name(name: str, what: str, strict: bool = False) -> str:
    """``name`` as a C identifier (other characters become ``_``; a keyword gets a trailing ``_``);
    ``strict``: a name the user chose must be one already."""
    text = str(name)
    if not re.search(r"[A-Za-z0-9]", text) or len(text) > MAX_NAME or (strict and not _IDENT.match(text)):
        raise ParameterError(f"{what} {name!r} cannot be a C name: give at most {MAX_NAME} letters, digits and _, "
                             "not starting with a digit")
    out = re.sub(r"[^A-Za-z0-9_]", "_", str(name))
    if not out or out[0].isdigit():
        out = "_" + out
    if out in C_KEYWORDS or keyword.iskeyword(out) or out.startswith("__"):
        out += "_"
    if not _IDENT.match(out):
        raise ParameterError(f"{what} {name!r} cannot be a C name")
    return out


@dataclass(frozen=True)
class Field:
    """A C member: ``nhtrack_real NAME`` (``length == 0``), ``nhtrack_real NAME[length]``, or a struct."""

    name: str
    value: Any = 0.0
    length: int = 0
    children: tuple["Field", ...] = field(default=())

    @property
    def is_struct(self) -> bool:
        return bool(self.children)

    def leaves(self, prefix: str = "") -> Iterator[tuple[str, float]]:
        """``(C path, default value)`` of every number, in memory order."""
        for child in self.children:
            path = f"{prefix}{child.name}"
            if child.is_struct:
                yield from child.leaves(path + ".")
            elif child.length:
                for i, v in enumerate(child.value):
                    yield f"{path}[{i}]", float(v)
            else:
                yield path, float(child.value)


def describe(value: Any, name: str) -> Field:
    """The :class:`Field` of a struct value (a NamedTuple of floats, float tuples and NamedTuples)."""
    if hasattr(value, "_fields"):
        kids = tuple(describe(v, c_name(f, "the struct field")) for f, v in zip(value._fields, value))
        if not kids:
            kids = (Field("unused", 0.0),)                # C has no empty struct
        return Field(name, None, 0, kids)
    if isinstance(value, tuple):
        return Field(name, tuple(float(v) for v in value), max(len(value), 1) if value else 1)
    try:
        return Field(name, float(value))
    except (TypeError, ValueError):
        raise ParameterError(f"the parameter {name!r} is a {type(value).__name__}, not a number: only structs "
                             "of numbers (and tuples of them) can be C parameters") from None


def flat(name: str, members: Sequence[str]) -> Field:
    """A struct of named numbers (a measurement, an output)."""
    return Field(name, None, 0, tuple(Field(c_name(m, f"the {name} name"), 0.0) for m in members))


def typedefs(f: Field, prefix: str) -> str:
    """The C typedefs of ``f`` and its nested structs (inner first), named ``PREFIX_PATH``."""
    out: list[str] = []
    _typedef(f, f"{prefix}_{f.name}", out)
    return "\n\n".join(out)


def _typedef(f: Field, tname: str, out: list[str]) -> None:
    lines = ["typedef struct {"]
    for child in f.children:
        if child.is_struct:
            sub = f"{tname}_{child.name}"
            _typedef(child, sub, out)
            lines.append(f"    {sub} {child.name};")
        elif child.length:
            lines.append(f"    nhtrack_real {child.name}[{child.length}];")
        else:
            lines.append(f"    nhtrack_real {child.name};")
    lines.append(f"}} {tname};")
    out.append("\n".join(lines))


def ctypes_type(f: Field, real: Any = ctypes.c_double) -> type:
    """The ``ctypes.Structure`` of ``f`` (the same layout as its typedef)."""
    members = []
    for child in f.children:
        if child.is_struct:
            members.append((child.name, ctypes_type(child, real)))
        elif child.length:
            members.append((child.name, real * child.length))
        else:
            members.append((child.name, real))
    return type(f"C_{f.name}", (ctypes.Structure,), {"_fields_": members})


def symbols(value: Any, f: Field, access: str) -> tuple[Any, dict[Any, str]]:
    """``value`` with every number an :class:`~nhtrack.export.trace.Input`, and each symbol's C expression
    (``access`` is the struct's: ``p->law``)."""
    names: dict[Any, str] = {}
    return _symbols(value, f, access, names), names


def _symbols(value: Any, f: Field, access: str, names: dict[Any, str]) -> Any:
    if hasattr(value, "_fields"):
        parts = [_symbols(v, child, f"{access}.{child.name}", names) for v, child in zip(value, f.children)]
        return type(value)(*parts)
    if isinstance(value, tuple):
        out = []
        for i in range(len(value)):
            s = Input(f"{access}[{i}]".replace("->", "_").replace(".", "_").replace("[", "_").replace("]", ""),
                      real=True)
            names[s] = f"{access}[{i}]"
            out.append(s)
        return tuple(out)
    s = Input(access.replace("->", "_").replace(".", "_"), real=True)
    names[s] = access
    return s
