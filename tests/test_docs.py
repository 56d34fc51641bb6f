"""The documentation: the Sphinx build passes with warnings as errors, and the reference pages cover the package."""

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

import chainode as cn
from chainode.cli import build_parser
from chainode.run_config import SECTIONS

DOCS = Path(__file__).resolve().parent.parent / "docs"


def _public_members():
    """(class name, member name) for every public method and property of an exported class."""
    import inspect

    out = []
    for name in cn.__all__:
        obj = getattr(cn, name)
        if not inspect.isclass(obj) or issubclass(obj, BaseException):
            continue
        for member, value in vars(obj).items():
            if member.startswith("_"):
                continue
            if isinstance(value, (property, classmethod, staticmethod)) or inspect.isfunction(value):
                out.append((name, member))
    return out


@pytest.mark.skipif(importlib.util.find_spec("sphinx") is None, reason="sphinx is not installed (the docs extra)")
def test_sphinx_build_has_no_warnings(tmp_path):
    """One nitpicky (-n) build with warnings as errors: every reference into chainode resolves.

    The same build checks that every public method and property of an exported class has an
    anchor, that the math is MathML in the page (no MathJax, nothing from the network) and
    that the stylesheet widening the figures is linked.
    """
    out = tmp_path / "html"
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-n", "-W", "--keep-going", "-q", "-b", "html", str(DOCS),
                           str(out), "-d", str(tmp_path / "doctrees")],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "reference target not found" not in proc.stderr
    for page in DOCS.glob("*.rst"):                      # every page is built (and, by -W, in a toctree)
        assert (out / f"{page.stem}.html").exists(), page.name
    assert (out / "generated" / "chainode.solve.html").exists()
    members = _public_members()
    assert ("Chain", "container") in members and ("Trajectory", "arrival_time") in members
    pages = {c: (out / "generated" / f"chainode.{c}.html").read_text(encoding="utf-8") for c, _ in members}
    missing = [f"{c}.{m}" for c, m in members if f'id="chainode.{c}.{m}"' not in pages[c]]
    assert not missing, f"no anchor for {missing}"
    physics = (out / "physics.html").read_text(encoding="utf-8")
    assert physics.count("<math") > 10 and "\\tfrac" not in physics      # rendered, not raw LaTeX
    for page in out.rglob("*.html"):
        text = page.read_text(encoding="utf-8").lower()
        assert "mathjax" not in text and "cdn.jsdelivr" not in text, page.name
    assert "chainode.css" in physics and (out / "_static" / "chainode.css").exists()


def test_docs_config_is_nitpicky_about_chainode():
    """No ignore pattern of the docs configuration may hide a missing chainode target."""
    import re as _re
    import runpy

    conf = runpy.run_path(str(DOCS / "conf.py"))
    assert conf["nitpicky"] is True and conf["html_math_renderer"] == "mathml"
    for kind, target in [("py:func", "chainode.solve"), ("py:meth", "chainode.Chain.container"),
                         ("py:class", "Chain"), ("py:func", "open_sweep")]:
        assert not any(_re.fullmatch(k, kind) and _re.fullmatch(t, target) for k, t in conf["nitpick_ignore_regex"])
    assert any(_re.fullmatch(t, "xarray.Dataset") for _, t in conf["nitpick_ignore_regex"])


def _api_names():
    text = (DOCS / "api.rst").read_text(encoding="utf-8")
    listed = set(re.findall(r"^   ([A-Za-z_][A-Za-z0-9_]*)\s*$", text, flags=re.M))     # autosummary entries
    listed |= set(re.findall(r"^\.\. data:: ([A-Za-z_][A-Za-z0-9_]*)\s*$", text, flags=re.M))
    return listed


def test_api_reference_lists_every_public_name():
    missing = sorted(set(cn.__all__) - _api_names())
    assert not missing, f"docs/api.rst does not list {missing}"
    unknown = sorted(n for n in _api_names() if not hasattr(cn, n))
    assert not unknown, f"docs/api.rst lists names chainode does not export: {unknown}"


def test_cli_page_covers_every_command_and_config_key():
    text = (DOCS / "cli.rst").read_text(encoding="utf-8")
    parser = build_parser()
    commands = next(a for a in parser._actions if a.dest == "command").choices
    for name in commands:
        assert f"``chainode {name}" in text, f"docs/cli.rst has no section on 'chainode {name}'"
    for section, keys in SECTIONS.items():
        assert f"``[{section}]``" in text
        for key in keys:
            assert f"``{key}``" in text, f"docs/cli.rst does not describe [{section}] {key}"
