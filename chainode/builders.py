"""Where a sweep's custom scene builder comes from: a sweep configuration is code.

A sweep's ``builder`` names a function that turns a point's parameters into a
:class:`~chainode.Scene`; the workers call it for every point. Naming a function in a
configuration runs that code, so the configuration is a program: run a sweep
configuration only if you would run it as a script. To keep what runs visible, a
builder is looked up in one of three ways, and in no other:

``"name"`` (no colon)
    A builder an installed package registered under the entry-point group
    :data:`ENTRY_POINT_GROUP` (``chainode.builders``), e.g. in its ``pyproject.toml``::

        [project.entry-points."chainode.builders"]
        my_chain = "mypackage.scenes:build"

``"path/to/file.py:function"``
    A Python file named explicitly (absolute, or relative to the working directory of
    the sweep), loaded from that path.

``"package.module:function"``
    A module importable from the installed packages. The working directory is *not*
    searched (``python -m chainode`` would put it on ``sys.path``, so a stray module
    lying there would run); for a file there, name it as a path (``"./file.py:f"``).

Examples
--------
>>> from chainode.builders import load_builder
>>> load_builder("chainode.sweeps:scene_from_params").__name__
'scene_from_params'
>>> load_builder("no_such_builder")                    # doctest: +ELLIPSIS
Traceback (most recent call last):
...
chainode.errors.InputError: builder: no builder 'no_such_builder' is registered ...
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from collections.abc import Callable
from importlib.metadata import entry_points
from pathlib import Path

from .errors import InputError

__all__ = ["ENTRY_POINT_GROUP", "check_builder", "load_builder"]

#: The entry-point group under which packages register scene builders.
ENTRY_POINT_GROUP = "chainode.builders"


def check_builder(ref: object) -> str:
    """``ref`` if it has one of the three forms (nothing is imported), else an InputError."""
    if not isinstance(ref, str) or not ref.strip() or ref.count(":") > 1 or ref.startswith(":") \
            or ref.endswith(":"):
        raise InputError(f"builder: expected a registered builder name, 'path/to/file.py:function' or "
                         f"'package.module:function', got {ref!r}")
    return ref


def _is_file_ref(target: str) -> bool:
    return target.endswith(".py") or "/" in target or os.sep in target


def _from_file(target: str, name: str, ref: str) -> Callable:
    path = Path(target).expanduser()
    if not path.is_file():
        raise InputError(f"builder: no such file {str(path)!r} (from {ref!r}; a relative path is taken from the "
                         f"working directory {os.getcwd()!r})")
    module_name = f"_chainode_builder_{abs(hash(str(path.resolve())))}"
    module = sys.modules.get(module_name)
    if module is None:
        spec = importlib.util.spec_from_file_location(module_name, path)
        if spec is None or spec.loader is None:
            raise InputError(f"builder: {str(path)!r} cannot be loaded as a Python file")
        module = importlib.util.module_from_spec(spec)
        sys.modules[module_name] = module
        try:
            spec.loader.exec_module(module)
        except Exception as e:
            del sys.modules[module_name]
            raise InputError(f"builder: loading {str(path)!r} raised {type(e).__name__}: {e}") from None
    return _attribute(module, name, ref)


def _attribute(module, name: str, ref: str) -> Callable:
    fn = getattr(module, name, None)
    if not callable(fn):
        raise InputError(f"builder: {ref!r}: the module has no function {name!r}")
    return fn


def _from_module(target: str, name: str, ref: str) -> Callable:
    if target in sys.modules:  # already imported: nothing new runs
        return _attribute(sys.modules[target], name, ref)
    cwd = os.path.realpath(os.getcwd())
    saved = list(sys.path)
    sys.path[:] = [p for p in sys.path if p not in ("", ".") and os.path.realpath(p) != cwd]
    try:
        module = importlib.import_module(target)
    except ImportError as e:
        local = Path(cwd, *target.split(".")).with_suffix(".py")
        hint = (f"; {str(local)!r} in the working directory is not searched: name it as a file "
                f"(builder = './{local.name}:{name}')") if local.is_file() else ""
        raise InputError(f"builder: cannot import {target!r} ({e}){hint}") from None
    except Exception as e:
        raise InputError(f"builder: importing {target!r} raised {type(e).__name__}: {e}") from None
    finally:
        sys.path[:] = saved
    return _attribute(module, name, ref)


def _from_entry_point(ref: str) -> Callable:
    found = [ep for ep in entry_points(group=ENTRY_POINT_GROUP) if ep.name == ref]
    if not found:
        known = sorted({ep.name for ep in entry_points(group=ENTRY_POINT_GROUP)})
        raise InputError(f"builder: no builder {ref!r} is registered in the entry-point group {ENTRY_POINT_GROUP!r} "
                         f"(registered: {', '.join(known) or 'none'}); give 'path/to/file.py:function' or "
                         "'package.module:function' instead")
    try:
        fn = found[0].load()
    except Exception as e:
        raise InputError(f"builder: loading the registered builder {ref!r} ({found[0].value}) raised "
                         f"{type(e).__name__}: {e}") from None
    if not callable(fn):
        raise InputError(f"builder: the registered builder {ref!r} ({found[0].value}) is not a function")
    return fn


def load_builder(ref: str) -> Callable:
    """The builder function ``ref`` names (see the module docstring for the three forms).

    Raises
    ------
    InputError
        For a name nothing is registered under, a missing file or function, a module
        that is only in the working directory, or an error while importing; the
        message names ``builder``.
    """
    check_builder(ref)
    target, sep, name = ref.rpartition(":")
    if not sep:
        return _from_entry_point(ref)
    if _is_file_ref(target):
        return _from_file(target, name, ref)
    return _from_module(target, name, ref)
