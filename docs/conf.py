"""Sphinx configuration of the chainode documentation.

Build: ``python -m sphinx -W -b html docs docs/_build/html`` (``-W``: warnings are errors;
the test suite runs this build in ``tests/test_docs.py``).
"""

import builtins
import importlib
import shutil
import sys
from pathlib import Path

import chainode

sys.path.insert(0, str(Path(__file__).resolve().parent / "_ext"))

project = "chainode"
author = "The chainode developers"
copyright = "2026, the chainode developers"
release = chainode.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "numpydoc",
    "mathml_math",          # formulas as MathML written at build time: no CDN, no JavaScript, no LaTeX
]
html_math_renderer = "mathml"

autosummary_generate = True
autosummary_imported_members = False

autodoc_typehints = "none"
autodoc_default_options = {"member-order": "bysource"}
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

templates_path = ["_templates"]     # autosummary/class.rst: a target for every class member
exclude_patterns = ["_build"]
html_theme = "pydata_sphinx_theme"
html_static_path = ["_static"]
html_css_files = ["chainode.css"]       # figures at the full width of the page
html_title = "chainode"
# The left sidebar lists a page's sub-pages: only the API reference has any; elsewhere it is an
# empty column that narrows the page (and its figures).
html_sidebars = {page.stem: [] for page in Path(__file__).resolve().parent.glob("*.rst") if page.stem != "api"}
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
}

# Every cross-reference into chainode must resolve (the test suite builds with -n -W).
# Targets outside chainode have no inventory offline (no intersphinx): they are listed here.
nitpicky = True
_EXTERNAL = ("xarray", "numpy", "np", "scipy", "matplotlib", "pathlib", "concurrent", "ctypes", "sksundae",
             "dask", "distributed", "os", "typing", "collections", "tqdm", "netCDF4", "numba", "tomllib",
             "logging", "argparse", "dataclasses", "enum", "datetime")
nitpick_ignore_regex = [(r"py:.*", rf"({'|'.join(_EXTERNAL)})(\..*)?"),
                        (r"py:.*", rf"({'|'.join(n for n in dir(builtins) if not n.startswith('_'))})")]


def _clean_generated(app) -> None:
    """Remove the API pages of the last build before autosummary writes them again.

    Pages of names that are no longer listed in ``api.rst`` would otherwise linger (and
    warn that no toctree includes them).
    """
    shutil.rmtree(Path(app.srcdir) / "generated", ignore_errors=True)


def _object(dotted: str):
    """The Python object a dotted name inside chainode refers to, or None."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for attr in parts[i:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return None
        return obj
    return None


def _resolve_public(app, env, node, contnode):
    """Resolve a reference to a chainode name documented under another (its public) name.

    Docstrings inside a submodule name things the way users import them: ``:func:`to_dataset```
    in ``chainode.dataset`` means ``chainode.to_dataset``, ``:func:`chainode.solvers.api.resolve_atol```
    the page of ``chainode.solvers.resolve_atol`` (the same function), ``:func:`default_bead``` the
    one documented ``chainode.plotting.default_bead``. A dotted name resolves only to the same Python
    object; a short one only when exactly one documented chainode object has that name. Anything
    else stays unresolved (and fails the nitpicky build of the test suite).
    """
    if node.get("refdomain") != "py":
        return None
    from sphinx.util.nodes import make_refnode

    target = node["reftarget"].lstrip("~.")
    objects = env.get_domain("py").objects
    found = None
    if f"chainode.{target}" in objects:
        found = f"chainode.{target}"
    elif target.startswith("chainode."):
        obj = _object(target)
        last = target.rsplit(".", 1)[-1]
        same = [n for n in objects if n.endswith(f".{last}") and obj is not None and _object(n) is obj]
        found = same[0] if same else None
    else:
        named = [n for n in objects if n.startswith("chainode.") and n.endswith(f".{target}")]
        found = named[0] if len(named) == 1 else None
    if found is None:
        return None
    entry = objects[found]
    return make_refnode(app.builder, node["refdoc"], entry.docname, entry.node_id, contnode, found)


def setup(app):
    app.connect("builder-inited", _clean_generated, priority=100)   # before autosummary (500)
    app.connect("missing-reference", _resolve_public)
    return {"parallel_read_safe": True}
