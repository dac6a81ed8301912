"""Sphinx configuration of nhtrack's documentation site: the API reference from the numpydoc docstrings,
and the Markdown notes of docs/ (MyST).

Build (warnings are errors): ``python -m sphinx -W --keep-going -b html docs docs/_build/html``
"""
from __future__ import annotations

import importlib
import inspect
import re
import sys
from pathlib import Path

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.ext import autosummary
from sphinx.util.docutils import SphinxDirective

# the source tree first, so that a checkout builds its own docstrings even beside another installed nhtrack
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

import nhtrack  # noqa: E402
import numpy as np  # noqa: E402

project = "nhtrack"
author = "the nhtrack authors"
copyright = "the nhtrack authors"
release = nhtrack.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build"]
templates_path: list[str] = []

# --- autodoc: the members each module exports (its __all__), in source order -------------------------------------
# undoc-members: a protocol's declared attributes and a dataclass's fields have no docstring of their own
# (a module's constant is listed once it has a ``#:`` comment)
autodoc_default_options = {"members": True, "undoc-members": True, "member-order": "bysource",
                           "show-inheritance": True}
autodoc_typehints = "signature"
add_module_names = False  # each module has its own section: signatures name the object alone
autodoc_preserve_defaults = True
autosummary_generate = False  # the summary tables link to the module pages; no stub pages
# a summary is a docstring's first sentence: "Eqs. (28), (33)" does not end one
if hasattr(autosummary, "WELL_KNOWN_ABBREVIATIONS"):
    autosummary.WELL_KNOWN_ABBREVIATIONS = (*autosummary.WELL_KNOWN_ABBREVIATIONS, " Eq.", " Eqs.")

# --- numpydoc ------------------------------------------------------------------------------------------------------
numpydoc_show_class_members = False  # autodoc's :members: lists them, once
numpydoc_class_members_toctree = False
numpydoc_validation_checks: set[str] = set()

# --- MyST (the Markdown notes and the README) ----------------------------------------------------------------------
myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath"]

# --- HTML ----------------------------------------------------------------------------------------------------------
try:
    import furo  # noqa: F401
    html_theme = "furo"
except ImportError:  # the builtin theme, should furo be missing
    html_theme = "alabaster"
html_title = f"nhtrack {release}"


def canonical_name(module, name: str) -> str:
    """Where ``module.name`` is defined and so documented: ``pkg.sub.Class`` for a re-exported class or function,
    the module whose source assigns it for a constant; ``module.name`` itself if neither is found."""
    obj = getattr(module, name)
    where, qual = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
    if isinstance(where, str) and qual and (inspect.isclass(obj) or inspect.isroutine(obj)):
        try:
            if getattr(importlib.import_module(where), qual, None) is obj:
                return f"{where}.{qual}"
        except ImportError:
            pass
    assigned = re.compile(rf"^{re.escape(name)}\s*[:=]", re.M)
    for modname, mod in sorted(sys.modules.items()):
        if modname.startswith("nhtrack.") and mod is not None and vars(mod).get(name) is obj:
            try:
                if assigned.search(inspect.getsource(mod)):
                    return f"{modname}.{name}"
            except (OSError, TypeError):
                continue
    return f"{module.__name__}.{name}"


class PublicNames(SphinxDirective):
    """``.. public-names:: nhtrack.control``: a summary table of the module's ``__all__`` (dunder names aside),
    each name linked to where it is documented. The table follows ``__all__`` as it is, so it never goes stale."""

    required_arguments = 1

    def run(self):
        module = importlib.import_module(self.arguments[0])
        lines = [".. autosummary::", ""]
        lines += [f"   ~{canonical_name(module, n)}" for n in module.__all__ if not n.startswith("__")]
        content = StringList(lines, source=self.get_source_info()[0])

        holder = nodes.container()
        # full names, resolved from no current module (an automodule above would prefix them)
        current = self.env.ref_context.pop("py:module", None)
        try:
            self.state.nested_parse(content, self.content_offset, holder)
        finally:
            if current is not None:
                self.env.ref_context["py:module"] = current
        return holder.children


def resolve_reexport(app, env, node, contnode):
    """A ``py`` reference to a re-exported name (``nhtrack.AUVParams``, ``nhtrack.control.Gains``) resolves to
    the object where it is defined and documented."""
    if node.get("refdomain") != "py":
        return None
    target = node.get("reftarget", "")
    parent, _, name = target.rpartition(".")
    if not parent.startswith("nhtrack") or not name:
        return None
    try:
        module = importlib.import_module(parent)
    except ImportError:
        return None
    if not hasattr(module, name):
        return None
    real = canonical_name(module, name)
    if real == target:
        return None
    return env.get_domain("py").resolve_xref(env, node["refdoc"], app.builder, node["reftype"], real, node, contnode)


def protocol_signature(app, what, name, obj, options, signature, return_annotation):
    """A protocol class is not instantiated: no ``(*args, **kwargs)`` signature for it."""
    if what == "class" and getattr(obj, "_is_protocol", False):
        return "", return_annotation
    return None


def skip_struct_layout(app, what, name, obj, skip, options):
    """A struct class's generated ``dtype`` and ``unpack`` (:func:`nhtrack.structs.struct`) are its compiled
    layout, the same on every struct: not listed."""
    if what == "class" and ((name == "dtype" and isinstance(obj, np.dtype))
                            or (name == "unpack" and inspect.isfunction(obj) and not obj.__doc__)):
        return True
    return None


def setup(app):
    app.add_directive("public-names", PublicNames)
    app.connect("missing-reference", resolve_reexport)
    app.connect("autodoc-process-signature", protocol_signature)
    app.connect("autodoc-skip-member", skip_struct_layout)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
