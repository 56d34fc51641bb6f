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


@pytest.fixture(scope="session")
def container_scene():
    return cn.Scene(cn.Chain.container(), impact_velocity=0.2, t_end=T2, n_out=201)


def rel_max_error(a, b):
    """max |a − b| / max |b| over every entry."""
    return float(np.nanmax(np.abs(a - b)) / np.nanmax(np.abs(b)))
