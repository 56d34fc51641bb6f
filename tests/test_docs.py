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


@pytest.mark.skipif(importlib.util.find_spec("sphinx") is None, reason="sphinx is not installed (the docs extra)")
def test_sphinx_build_has_no_warnings(tmp_path):
    out = tmp_path / "html"
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(DOCS),
                           str(out), "-d", str(tmp_path / "doctrees")],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    for page in DOCS.glob("*.rst"):                      # every page is built (and, by -W, in a toctree)
        assert (out / f"{page.stem}.html").exists(), page.name
    assert (out / "generated" / "chainode.solve.html").exists()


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
