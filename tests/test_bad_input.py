"""Bad input found by probing the public API: each case must raise an InputError naming its argument.

Every case is a wrong type (a string, a list of strings, None, a bool), a value out of range, or a
value that used to slip through to numpy, scipy or matplotlib and fail there with an unrelated
message (or not at all). The errors are ValueErrors whose message starts with the argument's name.
"""

import math
import os

import numpy as np
import pytest

import chainode as cn

NAN, INF = math.nan, math.inf


def _small_scene():
    return cn.Scene(cn.Chain.uniform(4, radius=2e-3), impact_velocity=0.1, t_end=4e-5, n_out=9)


def _check(call, name):
    with pytest.raises(ValueError, match=rf"^{name}\b") as info:
        call()
    assert isinstance(info.value, cn.InputError), type(info.value)


# ----------------------------------------------------------------------------- solve options
@pytest.mark.parametrize("method", ["DOP853", "RK45", "LSODA", "Radau"])
def test_scipy_first_step_beyond_window(method):
    # scipy raised its own "`first_step` exceeds bounds." from inside solve_ivp's machinery
    scene = _small_scene()
    _check(lambda: cn.solve(scene, method=method, first_step=2.5), "first_step")


@pytest.mark.parametrize("method", ["cvode-adams", "cvode-bdf"])
def test_cvode_min_step_beyond_window(method):
    # used to start CVODE and come back as a failed, NaN-filled trajectory
    scene = _small_scene()
    _check(lambda: cn.solve(scene, method=method, min_step=1.0, raise_on_failure=False), "min_step")


@pytest.mark.parametrize("value", ["no", 1, None])
def test_solve_raise_on_failure_must_be_bool(value):
    _check(lambda: cn.solve(_small_scene(), method="dp5", raise_on_failure=value), "raise_on_failure")
