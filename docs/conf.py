"""Sphinx configuration of the chainode documentation.

Build: ``python -m sphinx -W -b html docs docs/_build/html`` (``-W``: warnings are errors;
the test suite runs this build in ``tests/test_docs.py``).
"""

import shutil
from pathlib import Path

import chainode

project = "chainode"
author = "The chainode developers"
copyright = "2026, the chainode developers"
release = chainode.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
]

autosummary_generate = True
autosummary_imported_members = False

autodoc_typehints = "none"
autodoc_default_options = {"member-order": "bysource"}
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

templates_path = []
exclude_patterns = ["_build"]
html_theme = "pydata_sphinx_theme"
html_static_path = ["_static"]
html_title = "chainode"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
}
nitpicky = False


def _clean_generated(app) -> None:
    """Remove the API pages of the last build before autosummary writes them again.

    Pages of names that are no longer listed in ``api.rst`` would otherwise linger (and
    warn that no toctree includes them).
    """
    shutil.rmtree(Path(app.srcdir) / "generated", ignore_errors=True)


def setup(app):
    app.connect("builder-inited", _clean_generated, priority=100)   # before autosummary (500)
    return {"parallel_read_safe": True}
