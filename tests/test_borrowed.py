"""chainode._jit.borrowed: the compiled loops' arrays without reference counts, the same data."""

import numba
import numpy as np
import pytest

import chainode as cn
from chainode import kernel
from chainode._jit import borrowed


@numba.njit
def _write_through(a):
    b = borrowed(a)
    b[1] = 7.0
    return b.shape[0], b[0]


@numba.njit
def _rhs_borrowed(y, out, P):
    kernel.rhs(borrowed(y), borrowed(out), borrowed(P))


@numba.njit
def _swap_sum(a, b, n):
    x, y = borrowed(a), borrowed(b)
    total = 0.0
    for _ in range(n):
        x, y = y, x
        total += x[0]
    return total


def test_a_borrowed_array_is_the_same_memory():
    a = np.array([3.0, 0.0, 5.0])
    assert _write_through(a) == (3, 3.0)
    assert a[1] == 7.0


def test_a_borrowed_tuple_of_arrays_gives_the_same_rhs():
    scene = cn.Scene(cn.Chain.container(), impact_velocity=0.2, t_end=1e-4, n_out=3)
    P = scene.kernel_params()
    y = scene.initial_state()
    y[0::2] -= np.linspace(0.0, 1e-6, y.size // 2)      # every contact closed
    expected, out = np.empty_like(y), np.empty_like(y)
    kernel.rhs(y, expected, P)
    _rhs_borrowed(y, out, P)
    assert np.array_equal(out, expected)
    assert np.any(expected[1::2] != 0.0)


def test_borrowed_swaps_keep_their_arrays():
    assert _swap_sum(np.ones(2), np.full(2, 2.0), 5) == 2.0 + 1.0 + 2.0 + 1.0 + 2.0


def test_borrowed_refuses_what_holds_no_array():
    @numba.njit
    def f(x):
        return borrowed(x)

    with pytest.raises(numba.core.errors.TypingError):
        f(1.0)
