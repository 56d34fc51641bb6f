"""Shared fixtures: the reference scenes used across the test suite."""

import signal

import numpy as np
import pytest

import chainode as cn

# A suite started in the background (a shell starts `cmd &` with SIGINT ignored, and Python then installs
# no KeyboardInterrupt handler) still tests the interrupt handling: SIGINT acts as in a terminal, here and
# in the processes the tests start (an ignored signal would be inherited; a handler is not).
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

#: 2 program time units (the paper's T = 2), in s.
T2 = cn.PROGRAM_UNITS.to_si(2.0, "time")


# ------------------------------------------------------------------ distribution over xdist workers
# Most of the suite's time with an empty numba cache is compilation, and each process compiles every
# specialisation it needs that is not on disk yet: two workers that need the same loop at the same time
# both compile it. Under ``--dist loadgroup`` (pyproject's addopts) each test file is one work unit, so a
# file's tests, which share their scenes, compile on one worker, and files that compile the same long
# loops share a unit. xdist sends the units with the most tests first, so each study (a process of its
# own, one test per unit) runs near the end and loads what the tests before it wrote to the disk cache.

#: Test files run as one unit: they compile the same loop specialisations.
_SHARED_UNITS = (
    # the active-window DP5 loop of the precompressed chain (and its full-chain DP5 loop)
    ("tests/test_active.py", "tests/test_call_path.py"),
    # the DP5 loop of the general layout with recorded rows, and the viscoelastic, damped active-window loops
    ("tests/test_specialise.py", "tests/test_recording.py", "tests/test_background_damping.py"),
)
_UNIT_OF_FILE = {f: unit[0] for unit in _SHARED_UNITS for f in unit}


def pytest_collection_modifyitems(config, items):
    """Put every test in the work unit (``xdist_group``) of its file, or its own if it runs a study."""
    for item in items:
        path = item.nodeid.split("::", 1)[0]
        unit = item.nodeid if path == "tests/test_studies.py" else _UNIT_OF_FILE.get(path, path)
        item.add_marker(pytest.mark.xdist_group(unit))


@pytest.fixture(scope="session")
def container_scene():
    return cn.Scene(cn.Chain.container(), impact_velocity=0.2, t_end=T2, n_out=201)


def rel_max_error(a, b):
    """max |a − b| / max |b| over every entry."""
    return float(np.nanmax(np.abs(a - b)) / np.nanmax(np.abs(b)))
